"""The PyTorch DPI-Net and the Rust inference agree on the same weights, states and actions."""

from __future__ import annotations

import pickle
from pathlib import Path

import dexwm_py
import numpy as np
import pytest

torch = pytest.importorskip("torch")
from dexwm_py import model as dm  # noqa: E402


def clay_and_hand(rng: np.random.Generator, config: dm.DpiConfig) -> tuple[np.ndarray, np.ndarray]:
    """A 300-particle block and a 200-particle hand just above it, with no pair within 1e-6 m of a radius."""
    while True:
        obj = (rng.random((300, 3)) * [0.05, 0.05, 0.04] - [0.025, 0.025, 0.0]).astype(np.float32)
        hand = (rng.random((200, 3)) * [0.12, 0.08, 0.02] + [-0.06, -0.04, 0.042]).astype(np.float32)
        pts = np.concatenate([obj, hand]).astype(np.float64)
        d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
        if min(np.abs(d - r).min() for r in (config.radius_inner, config.radius_outer)) > 1e-6:
            return obj, hand


@pytest.mark.parametrize(
    "config",
    [
        dm.DpiConfig(),
        dm.DpiConfig.pushing(),
        dm.DpiConfig(hidden=64, length_scale=100.0),
        dm.DpiConfig(radius_inner=0.04, hidden=32, length_scale=100.0),
    ],
    ids=["reshaping", "pushing", "centimetres", "pushing_per_particle"],
)
def test_rust_matches_pytorch(tmp_path: Path, config: dm.DpiConfig) -> None:
    torch.manual_seed(0)
    net = dm.DPINet(config)
    # Random weights sum messages over ~100 neighbours into effects of order 1e2; a trained
    # head maps them to millimetre displacements. Scale the head likewise, so the comparison
    # is at the magnitude of real predictions.
    with torch.no_grad():
        net.predictor.layers[-1].weight.mul_(1e-4)
        net.predictor.layers[-1].bias.mul_(1e-4)
    path = tmp_path / "m.safetensors"
    dm.save(net, path)
    rust = dexwm_py.WorldModel.load(path)
    assert rust.config["radius_inner"] == pytest.approx(config.radius_inner)
    rng = np.random.default_rng(1)
    obj, hand = clay_and_hand(rng, config)
    actions = (rng.standard_normal((10, 200, 3)) * [0.001, 0.001, 0.002] - [0, 0, 0.001]).astype(np.float32)

    # Both sides build the same edges.
    src, tgt, _ = dexwm_py.radius_graph(
        np.concatenate([obj, hand]), [False] * 300 + [True] * 200, config.radius_inner, config.radius_outer
    )
    assert len(src) > 1000 and ((src < 300) & (tgt >= 300)).any(), "the scene has object and contact edges"

    with torch.no_grad():
        one = net(torch.from_numpy(obj), torch.from_numpy(hand), torch.from_numpy(actions[0])).numpy()
        roll = net.rollout(torch.from_numpy(obj), torch.from_numpy(hand), torch.from_numpy(actions)).numpy()
    np.testing.assert_allclose(rust.step(obj, hand, actions[0]), one, atol=1e-5, rtol=0)
    # The predicted displacements themselves agree to 0.1 % of their size (every input
    # and option, length_scale included, is applied the same way on both sides).
    moved = one - obj
    np.testing.assert_allclose(rust.step(obj, hand, actions[0]) - obj, moved, atol=1e-3 * np.abs(moved).max(), rtol=0)
    np.testing.assert_allclose(rust.rollout(obj, hand, actions), roll, atol=1e-4, rtol=0)
    short = actions[:3]
    batch = rust.rollout_batch(obj, hand, np.stack([short, short[::-1]]))
    np.testing.assert_array_equal(batch[0], rust.rollout(obj, hand, short))
    np.testing.assert_array_equal(batch[1], rust.rollout(obj, hand, short[::-1]))
    # And the model round-trips through safetensors on the PyTorch side.
    again = dm.load(path)
    with torch.no_grad():
        np.testing.assert_array_equal(
            again(torch.from_numpy(obj), torch.from_numpy(hand), torch.from_numpy(actions[0])).numpy(), one
        )


def test_bad_weight_files_are_named(tmp_path: Path) -> None:
    from safetensors.torch import save_file

    net = dm.DPINet()
    good = {k: v.contiguous() for k, v in net.state_dict().items()}
    meta = {"dexwm_config": '{"hidden": 150}'}
    cases = {
        "missing": (
            {k: v for k, v in good.items() if k != "predictor.layers.4.bias"},
            meta,
            'missing tensor "predictor.layers.4.bias"',
        ),
        "extra": (
            {**good, "rigid_predictor.weight": torch.zeros(3)},
            meta,
            'unexpected tensor "rigid_predictor.weight"',
        ),
        "shape": (
            {**good, "edge_propagator.weight": torch.zeros(150, 300)},
            meta,
            r'"edge_propagator.weight" has shape \[150, 300\]',
        ),
        "config": (good, {}, "no `dexwm_config` metadata"),
    }
    for name, (tensors, metadata, message) in cases.items():
        path = tmp_path / f"{name}.safetensors"
        save_file(tensors, str(path), metadata=metadata)
        with pytest.raises(dexwm_py.ModelError, match=message):
            dexwm_py.WorldModel.load(path)
    with pytest.raises(FileNotFoundError):
        dexwm_py.WorldModel.load(tmp_path / "none.safetensors")
    (tmp_path / "junk.safetensors").write_bytes(b"\x00" * 20)
    with pytest.raises(dexwm_py.ModelError, match="junk.safetensors: not a safetensors file"):
        dexwm_py.WorldModel.load(tmp_path / "junk.safetensors")
    path = tmp_path / "ok.safetensors"
    dm.save(net, path)
    rust = dexwm_py.WorldModel.load(path)
    with pytest.raises(ValueError, match=r"hand_action: expected shape \(5, 3\)"):
        rust.step(np.zeros((3, 3)), np.zeros((5, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="not finite"):
        rust.step(np.full((3, 3), np.nan), np.zeros((5, 3)), np.zeros((5, 3)))


def test_point_transformer_is_translation_invariant_round_trips_and_is_refused_by_the_rust_side(tmp_path: Path) -> None:
    from dexwm_py.point_transformer import PointTransformer, PtConfig

    torch.manual_seed(0)
    net = PointTransformer(PtConfig(hidden=32, k=8, length_scale=100.0))
    with torch.no_grad():  # a head that moves particles, so invariance is tested on real outputs
        net.predictor.layers[-1].weight.normal_(0, 0.1)
    rng = np.random.default_rng(1)
    obj = torch.from_numpy(rng.normal(0, 0.02, (40, 3)).astype(np.float32))
    hand = torch.from_numpy(rng.normal(0, 0.02, (20, 3)).astype(np.float32) + 0.03)
    act = torch.from_numpy(rng.normal(0, 0.002, (20, 3)).astype(np.float32))
    with torch.no_grad():
        out = net(obj, hand, act)
        shift = torch.tensor([0.3, -0.2, 0.1])
        moved = net(obj + shift, hand + shift, act)
        assert torch.allclose(moved - shift, out, atol=1e-5)
        assert (out - obj).abs().max() > 1e-5
        rollout = net.rollout(obj, hand, act[None].repeat(3, 1, 1))
        assert rollout.shape == (3, 40, 3)
    path = tmp_path / "pt.safetensors"
    dm.save(net, path)
    again = dm.load(path)
    assert isinstance(again, PointTransformer)
    with torch.no_grad():
        assert torch.equal(again(obj, hand, act), out)
    with pytest.raises(dexwm_py.ModelError, match="runs DPI-Net only"):
        dexwm_py.WorldModel(path)


def test_bf16_predictions_follow_pytorch_f32_within_a_percent_of_the_motion() -> None:
    path = Path(__file__).resolve().parents[2] / "models" / "reshaping.safetensors"
    f32 = dexwm_py.WorldModel(path)
    assert f32.precision == "f32"
    with pytest.raises(ValueError, match="bf16"):
        f32.with_precision("fp16")
    try:
        bf16 = f32.with_precision("bf16")
    except dexwm_py.ModelError as e:
        assert "AVX512_BF16" in str(e)
        pytest.skip("this CPU has no AVX512_BF16")
    assert bf16.precision == "bf16" and f32.precision == "f32", "a new model; the first stays as it was"
    net = dm.load(path).eval()
    rng = np.random.default_rng(3)
    obj, hand = clay_and_hand(rng, net.config)
    # The hand pressing down 2 mm a step, for 8 steps: PyTorch in f32 is the reference.
    actions = np.tile(np.array([0.0, 0.0, -0.002], np.float32), (8, 200, 1))
    with torch.no_grad():
        want = net.rollout(torch.from_numpy(obj), torch.from_numpy(hand), torch.from_numpy(actions)).numpy()
    got = bf16.rollout(obj, hand, actions)
    for step in range(8):
        motion = np.linalg.norm(want[step] - obj)
        error = np.linalg.norm(got[step] - want[step])
        assert motion > 1e-3 and error < 0.01 * motion, f"step {step + 1}: {error} of {motion}"
    # A pickled bf16 model is a bf16 model.
    again = pickle.loads(pickle.dumps(bf16))
    assert again.precision == "bf16"
    np.testing.assert_array_equal(again.rollout(obj, hand, actions), got)


def test_a_gated_rollout_holds_the_clay_no_hand_particle_is_near() -> None:
    path = Path(__file__).resolve().parents[2] / "models" / "reshaping.safetensors"
    model = dexwm_py.WorldModel(path)
    rng = np.random.default_rng(4)
    obj, hand = clay_and_hand(rng, dm.load(path).config)
    actions = np.tile(np.array([0.001, 0.0, -0.002], np.float32), (6, 200, 1))
    gate = 0.02
    # The reference: one step at a time, each step's displacement dropped where the particle
    # was farther than the gate from every hand particle at the step's start.
    x, h = obj.copy(), hand.copy()
    want, never_near = [], np.ones(len(obj), bool)
    for a in actions:
        step = np.asarray(model.step(x, h, a)) - x
        far = np.linalg.norm(x[:, None, :] - h[None, :, :], axis=2).min(axis=1) > gate
        step[far] = 0.0
        never_near &= far
        x, h = x + step, h + a
        want.append(x)
    got = model.rollout(obj, hand, actions, motion_gate=gate)
    np.testing.assert_allclose(got, np.stack(want), atol=1e-6, rtol=0)
    assert 0 < never_near.sum() < len(obj), "some clay is near the hand and some never is"
    np.testing.assert_array_equal(got[-1][never_near], obj[never_near], "clay never near the hand stays put")
    np.testing.assert_array_equal(
        model.rollout(obj, hand, actions, motion_gate=10.0), model.rollout(obj, hand, actions)
    )
    for bad in (0.0, -0.01, float("nan")):
        with pytest.raises(ValueError, match="motion gate"):
            model.rollout(obj, hand, actions, motion_gate=bad)
