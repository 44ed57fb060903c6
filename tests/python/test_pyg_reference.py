"""An independent reference for the world model: DPI-Net written as message
passing on PyTorch Geometric's `MessagePassing` (the framework of the
authors' code), with its own radius graph (scipy's `cKDTree.query_pairs`),
in float64, reading the weights straight from the safetensors file. The Rust
inference (`dexwm_py.WorldModel`) must match it within 1e-5 m per step, on
random networks and graphs and on simulator states with the embedded models.

What is shared with the Rust code is the specification only (docs/models.md,
the state_dict names): node features [type, action, offset from the group
centroid] × length scale; edges between particles closer than the inner
radius within a group and the outer radius across groups, both directions;
edge features [sender features, receiver features, displacement / radius,
its norm]; messages relu(W [edge code, receiver effect, sender effect] + b)
summed per receiver; effects relu(W [node code, messages] + b) (+ the
effect, with the residual); displacement from the object particles' effects.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import dexwm_py
import numpy as np
import pytest
import torch
from safetensors import safe_open
from scipy.spatial import cKDTree

with warnings.catch_warnings():
    # PyG's import decorates with torch.jit.script, which this torch deprecates.
    warnings.simplefilter("ignore", FutureWarning)
    from torch_geometric.nn import MessagePassing

ROOT = Path(__file__).resolve().parents[2]


def read_weights(path: Path) -> tuple[dict[str, torch.Tensor], dict]:
    with safe_open(str(path), "pt") as f:
        config = json.loads(f.metadata()["dexwm_config"])
        return {k: f.get_tensor(k).double() for k in f.keys()}, config


def mlp(w: dict[str, torch.Tensor], name: str, x: torch.Tensor, final_relu: bool) -> torch.Tensor:
    layers = sorted({int(k.split(".")[2]) for k in w if k.startswith(f"{name}.layers.")})
    for i, index in enumerate(layers):
        x = x @ w[f"{name}.layers.{index}.weight"].T + w[f"{name}.layers.{index}.bias"]
        if i < len(layers) - 1 or final_relu:
            x = torch.relu(x)
    return x


class Propagation(MessagePassing):
    """One propagation step: messages from senders j to receivers i, summed."""

    def __init__(self, w: dict[str, torch.Tensor]) -> None:
        super().__init__(aggr="add", flow="source_to_target")
        self.w = w

    def forward(self, effect: torch.Tensor, edge_index: torch.Tensor, edge_code: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.propagate(edge_index, effect=effect, edge_code=edge_code)
        return out

    def message(self, effect_i: torch.Tensor, effect_j: torch.Tensor, edge_code: torch.Tensor) -> torch.Tensor:
        x = torch.cat([edge_code, effect_i, effect_j], dim=1)
        return torch.relu(x @ self.w["edge_propagator.weight"].T + self.w["edge_propagator.bias"])


def radius_edges(pos: np.ndarray, is_hand: np.ndarray, inner: float, outer: float) -> tuple[np.ndarray, np.ndarray]:
    """Edges (sender, receiver) and each one's radius, both directions."""
    pairs = cKDTree(pos).query_pairs(max(inner, outer), output_type="ndarray")
    a, b = pairs[:, 0], pairs[:, 1]
    r = np.where(is_hand[a] == is_hand[b], inner, outer)
    keep = np.linalg.norm(pos[a] - pos[b], axis=1) < r
    a, b, r = a[keep], b[keep], r[keep]
    return np.stack([np.concatenate([a, b]), np.concatenate([b, a])]), np.concatenate([r, r])


def reference_step(path: Path, obj: np.ndarray, hand: np.ndarray, action: np.ndarray) -> np.ndarray:
    w, c = read_weights(path)
    s = c["length_scale"]
    o, h, a = (torch.from_numpy(np.asarray(v, dtype=np.float64)) for v in (obj, hand, action))
    pos = torch.cat([o, h])
    kind = torch.cat([torch.zeros(len(o), 1), torch.ones(len(h), 1)]).double()
    moved = torch.cat([torch.zeros_like(o), a]) * s
    offset = torch.cat([o - o.mean(0), h - h.mean(0)]) * s
    x = torch.cat([kind, moved, offset], dim=1)
    is_hand = np.array([False] * len(o) + [True] * len(h))
    edges, r = radius_edges(pos.numpy(), is_hand, c["radius_inner"], c["radius_outer"])
    edge_index = torch.from_numpy(edges).long()
    send, recv = edge_index
    d = (pos[recv] - pos[send]) / torch.from_numpy(r)[:, None]
    edge_code = mlp(w, "edge_encoder", torch.cat([x[send], x[recv], d, d.norm(dim=1, keepdim=True)], 1), True)
    node_code = mlp(w, "node_encoder", x, True)
    step = Propagation(w)
    effect = torch.zeros_like(node_code)
    for _ in range(c["propagation_steps"]):
        messages = step(effect, edge_index, edge_code)
        update = torch.cat([node_code, messages], 1) @ w["node_propagator.weight"].T + w["node_propagator.bias"]
        effect = torch.relu(update + effect) if c["residual"] else torch.relu(update)
    motion = mlp(w, "predictor", effect[: len(o)], False)
    return (o + motion / s).numpy()


def random_model(path: Path, seed: int, **config: object) -> None:
    from dexwm_py.model import DpiConfig, DPINet, save

    torch.manual_seed(seed)
    net = DPINet(DpiConfig(**config))  # type: ignore[arg-type]
    with torch.no_grad():
        last = net.predictor.layers[-1]
        last.weight.mul_(100.0)  # undo the small initial head: motions of millimetres
    save(net, path)


@pytest.mark.parametrize(
    ("seed", "config"),
    [
        (0, {"hidden": 24, "mlp_layers": 3, "residual": False, "length_scale": 1.0}),
        (1, {"hidden": 16, "mlp_layers": 2, "residual": True, "length_scale": 100.0}),
        (2, {"hidden": 32, "mlp_layers": 3, "propagation_steps": 2, "radius_inner": 0.04, "length_scale": 100.0}),
    ],
)
def test_rust_inference_matches_message_passing_on_random_networks(tmp_path: Path, seed: int, config: dict) -> None:
    path = tmp_path / "net.safetensors"
    random_model(path, seed, **config)
    rng = np.random.default_rng(seed)
    obj = rng.uniform(-0.03, 0.03, (120, 3)).astype(np.float32)
    hand = (rng.uniform(-0.03, 0.03, (60, 3)) + [0.0, 0.0, 0.04]).astype(np.float32)
    action = rng.normal(0.0, 0.003, (60, 3)).astype(np.float32)
    expected = reference_step(path, obj, hand, action)
    got = dexwm_py.WorldModel(path).step(obj, hand, action)
    moved = np.abs(expected - obj).max()
    assert moved > 1e-4, f"the network must move the object to test anything: {moved}"
    err = np.abs(got - expected).max()
    assert err < 1e-5, f"max |rust - reference| = {err} m (motion up to {moved} m)"


def test_embedded_models_match_message_passing_on_simulator_states() -> None:
    # Reshaping: the clay and the hand at the start of a press, its first step.
    scene = dexwm_py.ReshapingScene("ability")
    hand_model = dexwm_py.Hand.builtin("ability")
    press = {"skill": "palm_press", "yaw0": 0.4, "yaw": 0.2, "close": 0.0, "depth": 0.014, "offset": [0.0, 0.0]}
    q0, targets = scene.place_skill({**press, "clearance": 0.002}, 8)
    particles = scene.hand_particle_set
    hand = hand_model.particles(particles, q0)
    action = hand_model.particle_action(particles, q0, targets[0] - q0)
    # Lower the hand onto the clay so that hand-object edges exist.
    top = scene.object_particles()[:, 2].max()
    hand = hand - [0.0, 0.0, hand[:, 2].min() - top - 0.01]
    path = ROOT / "models" / "reshaping.safetensors"
    obj = scene.object_particles()
    expected = reference_step(path, obj, hand, action)
    got = dexwm_py.WorldModel(path).step(obj, hand, action)
    assert np.abs(got - expected).max() < 1e-5

    # Pushing: the box and the hand beside it, the hand moving toward it.
    push = dexwm_py.PushingScene("ability")
    obj, hand = push.object_particles(), push.hand_particles()
    hand = hand - hand.mean(0) + obj.mean(0) + [-0.06, 0.0, 0.0]
    action = np.tile(np.float32([0.004, 0.0, 0.0]), (len(hand), 1))
    path = ROOT / "models" / "pushing.safetensors"
    expected = reference_step(path, obj, hand, action)
    got = dexwm_py.WorldModel(path).step(obj, hand, action)
    assert np.abs(expected - obj).max() > 1e-5, "the push must move the box"
    assert np.abs(got - expected).max() < 1e-5
