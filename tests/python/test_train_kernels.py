"""dexwm's Rust training kernels (`dexwm_py.model.RustStep`) against PyTorch
autograd: float64 gradients by `torch.autograd.gradcheck` on a small graph,
and float32 outputs and gradients against the PyTorch twin at 1e-4."""

from __future__ import annotations

import json
from dataclasses import asdict

import numpy as np
import pytest
from dexwm_py._dexwm import dpi_forward, dpi_tensor_names

torch = pytest.importorskip("torch")
from dexwm_py import model as dm  # noqa: E402
from dexwm_py import train as tr  # noqa: E402


def scenes(rng: np.random.Generator, count: int, n_obj: int, n_hand: int) -> list[tuple[np.ndarray, ...]]:
    """Clay blocks with a hand just above each and a downward hand action."""
    out = []
    for _ in range(count):
        obj = (rng.random((n_obj, 3)) * [0.05, 0.05, 0.04] - [0.025, 0.025, 0.0]).astype(np.float32)
        hand = (rng.random((n_hand, 3)) * [0.06, 0.06, 0.02] + [-0.03, -0.03, 0.035]).astype(np.float32)
        action = (rng.standard_normal((n_hand, 3)) * 1e-3 - [0, 0, 1e-3]).astype(np.float32)
        out.append((obj, hand, action))
    return out


def test_gradients_pass_gradcheck_in_float64() -> None:
    torch.manual_seed(0)
    config = dm.DpiConfig(hidden=5, propagation_steps=3, length_scale=100.0)
    net = dm.DPINet(config).double()
    obj, hand, action = scenes(np.random.default_rng(0), 1, 10, 7)[0]
    o, h, a = (torch.from_numpy(x).double() for x in (obj, hand, action))
    node_in = dm.node_inputs(o, h, a, config.length_scale).requires_grad_(True)
    positions = torch.cat([o, h]).requires_grad_(True)
    src, tgt, r = net.edges(o, h)
    assert len(src) > 40, "a connected graph"
    rows = torch.arange(len(o))
    names = [name for name, _ in dpi_tensor_names(json.dumps(asdict(config)))]
    weights = [net.get_parameter(name) for name in names]
    cfg = json.dumps(asdict(config))

    def step(node_in: torch.Tensor, positions: torch.Tensor, *weights: torch.Tensor) -> torch.Tensor:
        out = dm.RustStep.apply(cfg, node_in, positions, src, tgt, r.double(), rows, *weights)
        assert isinstance(out, torch.Tensor)
        return out

    assert torch.autograd.gradcheck(step, (node_in, positions, *weights), eps=1e-6, atol=1e-7, rtol=1e-5)


@pytest.mark.parametrize("residual", [False, True])
def test_batched_steps_match_the_pytorch_twin_in_float32(residual: bool) -> None:
    torch.manual_seed(1)
    config = dm.DpiConfig(hidden=32, length_scale=100.0, residual=residual)
    net = dm.DPINet(config)
    batch = scenes(np.random.default_rng(2), 3, 120, 80)
    objs = [torch.from_numpy(s[0]).requires_grad_(True) for s in batch]
    hands = [torch.from_numpy(s[1]) for s in batch]
    actions = [torch.from_numpy(s[2]) for s in batch]
    seed = torch.Generator().manual_seed(3)
    weights = [torch.randn(o.shape, generator=seed) for o in objs]

    def run(kernels: str) -> tuple[list[torch.Tensor], list[torch.Tensor], list[torch.Tensor]]:
        net.kernels = kernels  # type: ignore[assignment]
        net.zero_grad()
        for o in objs:
            o.grad = None
        nexts = net.step_batch(objs, hands, actions)
        nexts = net.step_batch(nexts, [h + a for h, a in zip(hands, actions)], actions)  # a second step
        sum(((n - o.detach()) * w).sum() for n, o, w in zip(nexts, objs, weights)).backward()
        return [n.detach() for n in nexts], [p.grad.clone() for p in net.parameters()], [o.grad.clone() for o in objs]

    rust, torch_ = run("rust"), run("torch")
    moved = max((n - o).abs().max().item() for n, o in zip(torch_[0], objs))
    assert moved > 1e-4, "the model moves the clay"
    for a, b in zip(rust[0], torch_[0]):
        assert (a - b).abs().max().item() <= 1e-4 * moved
    names = [n for n, _ in net.named_parameters()] + [f"object {i}" for i in range(len(objs))]
    for name, a, b in zip(names, rust[1] + rust[2], torch_[1] + torch_[2]):
        scale = b.abs().max().item()
        assert scale > 0, f"{name} gets a gradient"
        assert (a - b).abs().max().item() <= 1e-4 * scale, f"{name}: {(a - b).abs().max().item()} of {scale}"


def test_batch_loss_is_the_mean_window_loss_with_either_kernels() -> None:
    torch.manual_seed(2)
    net = dm.DPINet(dm.DpiConfig(hidden=16, length_scale=100.0))
    rng = np.random.default_rng(4)
    windows = []
    for k in range(4):
        obj, hand, action = scenes(rng, 1, 60, 40)[0]
        steps = 3
        objs = np.stack([obj + 1e-4 * t * rng.standard_normal(obj.shape).astype(np.float32) for t in range(steps + 1)])
        hands = np.stack([hand + t * action for t in range(steps + 1)])
        windows.append(tr.Window(objs, hands, np.diff(hands, axis=0), correspondence=k != 3))
    one_by_one = torch.stack([tr.window_loss(net, w) for w in windows]).mean().item()
    for kernels in ("rust", "torch"):
        net.kernels = kernels  # type: ignore[assignment]
        assert tr.batch_loss(net, windows).item() == pytest.approx(one_by_one, rel=1e-5)


def test_bad_inputs_raise_value_errors() -> None:
    config = json.dumps(asdict(dm.DpiConfig(hidden=4)))
    names = dpi_tensor_names(config)
    weights = [np.zeros(shape, np.float32) for _, shape in names]
    node_in = np.zeros((5, 7), np.float32)
    positions = np.zeros((5, 3), np.float32)
    edges = np.array([0, 1], np.int64), np.array([1, 9], np.int64), np.full(2, 0.02, np.float32)
    rows = np.arange(2, dtype=np.int64)
    with pytest.raises(ValueError, match="edge 1 \\(1 → 9\\) names a particle beyond the 5 given"):
        dpi_forward(config, weights, node_in, positions, *edges, rows)
    with pytest.raises(ValueError, match="expected 22 tensors"):
        dpi_forward(config, weights[:3], node_in, positions, *edges, rows)
    with pytest.raises(TypeError, match="positions: expected a float32 numpy array"):
        dpi_forward(config, weights, node_in, positions.astype(np.float64), *edges, rows)
    ok = np.array([0, 1], np.int64), np.array([1, 0], np.int64), np.full(2, 0.02, np.float32)
    _, tape = dpi_forward(config, weights, node_in, positions, *ok, rows)
    with pytest.raises(ValueError, match="motion gradient: expected 2 × 3 values"):
        tape.backward(np.zeros((3, 3), np.float32))
