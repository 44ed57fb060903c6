"""DPI-Net in PyTorch, with the same tensor names as the Rust inference
(`dexwm_py.WorldModel`, crate dexwm-graph), so weights trained here run there.

Graphs come from `dexwm_py.radius_graph`, the Rust function the inference uses,
so both sides connect exactly the same particles. Requires the `train` extra
(`pip install 'dexwm_py[train]'`).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from torch import nn

from dexwm_py._dexwm import DpiTape, dpi_forward, dpi_tensor_names, radius_graph


@dataclass
class DpiConfig:
    """Hyperparameters; the defaults are the authors' reshaping model."""

    hidden: int = 150
    mlp_layers: int = 3
    propagation_steps: int = 3
    radius_inner: float = 0.025
    radius_outer: float = 0.04
    max_neighbors: int | None = None
    residual: bool = False
    length_scale: float = 1.0  # network length units per metre (1: the authors' raw metres)
    rigid_planar: bool = False  # the object is one rigid body upright on the table: see `planar_rigid`

    @staticmethod
    def pushing() -> DpiConfig:
        return DpiConfig(radius_inner=0.04, rigid_planar=True)


class Mlp(nn.Module):
    """Linear layers with ReLU between them (and after the last if `final_relu`)."""

    def __init__(self, sizes: list[int], final_relu: bool) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        for i in range(len(sizes) - 1):
            layers.append(nn.Linear(sizes[i], sizes[i + 1]))
            if i < len(sizes) - 2 or final_relu:
                layers.append(nn.ReLU())
        self.layers = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.layers(x)
        return out


def node_inputs(obj: torch.Tensor, hand: torch.Tensor, action: torch.Tensor, scale: float) -> torch.Tensor:
    """The 7 node features: particle type (0 object, 1 hand), action (0 for the
    object), offset from the particle's group centroid; lengths times `scale`."""
    no, nh = obj.shape[0], hand.shape[0]
    types = torch.cat([obj.new_zeros(no, 1), obj.new_ones(nh, 1)])
    act = torch.cat([torch.zeros_like(obj), action]) * scale
    offset = torch.cat([obj - obj.mean(0, keepdim=True), hand - hand.mean(0, keepdim=True)]) * scale
    return torch.cat([types, act, offset], dim=1)


def planar_rigid(prev: torch.Tensor, pred: torch.Tensor) -> torch.Tensor:
    """The motion of `prev` `(No, 3)` as one rigid body upright on the table that fits the
    predicted `pred` best in least squares: a turn about the vertical through the centroid
    (the 2-D Kabsch angle), the centroid's move, the mean vertical move. Differentiable
    (no SVD: a box's isotropic moments would make a 3-D Kabsch's gradient blow up); the
    same function as the Rust `dexwm_graph::project_planar_rigid`."""
    a = prev[:, :2] - prev[:, :2].mean(0)
    b = pred[:, :2] - pred[:, :2].mean(0)
    turn = torch.atan2((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum(), (a * b).sum())
    c, s = torch.cos(turn), torch.sin(turn)
    xy = torch.stack([c * a[:, 0] - s * a[:, 1], s * a[:, 0] + c * a[:, 1]], dim=1) + pred[:, :2].mean(0)
    z = prev[:, 2:] + (pred[:, 2:] - prev[:, 2:]).mean(0)
    return torch.cat([xy, z], dim=1)


def rollout(step: nn.Module, obj: torch.Tensor, hand: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """Object positions after each of `actions` `(H, Nh, 3)` under the one-step model
    `step(obj, hand, action)`: `(H, No, 3)`; the hand moves by each action."""
    out = []
    for a in actions:
        obj = step(obj, hand, a)
        hand = hand + a
        out.append(obj)
    return torch.stack(out)


class RustStep(torch.autograd.Function):
    """One DPI-Net step in dexwm-graph's training kernels (forward with its
    activations kept, and the backward pass), over a batch of graphs as one:
    the motion of `object_rows` from node features and positions, with
    gradients for both and for every weight. float32 or float64."""

    @staticmethod
    def forward(
        ctx: Any,
        config_json: str,
        node_in: torch.Tensor,
        positions: torch.Tensor,
        source: torch.Tensor,
        target: torch.Tensor,
        radius: torch.Tensor,
        object_rows: torch.Tensor,
        *weights: torch.Tensor,
    ) -> torch.Tensor:
        motion, tape = dpi_forward(
            config_json,
            [w.detach().contiguous().numpy() for w in weights],
            node_in.detach().contiguous().numpy(),
            positions.detach().contiguous().numpy(),
            source.numpy(),
            target.numpy(),
            radius.to(node_in.dtype).numpy(),
            object_rows.numpy(),
        )
        ctx.tape = tape
        return torch.from_numpy(motion)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx: Any, *grads: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        tape: DpiTape = ctx.tape  # freed with the graph
        g_node, g_pos, g_weights = tape.backward(grads[0].detach().contiguous().numpy())
        return (
            None,
            torch.from_numpy(g_node),
            torch.from_numpy(g_pos),
            None,
            None,
            None,
            None,
            *(torch.from_numpy(g) for g in g_weights),
        )


class DPINet(nn.Module):
    """f(X_t, a_t) -> X_{t+1} for the object particles; hand particles move by the action.

    `forward` is the PyTorch twin of the Rust inference; `step_batch` steps many
    scenes at once, with the Rust training kernels (`kernels = "rust"`, the
    default) or with `forward` (`"torch"`)."""

    def __init__(self, config: DpiConfig | None = None, kernels: Literal["rust", "torch"] = "rust") -> None:
        super().__init__()
        self.config = config or DpiConfig()
        self.kernels: Literal["rust", "torch"] = kernels
        c = self.config
        h, mid = c.hidden, [c.hidden] * (c.mlp_layers - 1)
        self.node_encoder = Mlp([7, *mid, h], final_relu=True)
        self.edge_encoder = Mlp([18, *mid, h], final_relu=True)
        self.edge_propagator = nn.Linear(3 * h, h)
        self.node_propagator = nn.Linear(2 * h, h)
        self.predictor = Mlp([h, *mid, 3], final_relu=False)
        # Start close to "nothing moves": a small displacement head, so early
        # rollouts stay near the data instead of flinging particles away.
        with torch.no_grad():
            last = self.predictor.layers[-1]
            assert isinstance(last, nn.Linear)
            last.weight.mul_(0.01)
            last.bias.zero_()

    def edges(self, obj: torch.Tensor, hand: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        pos = torch.cat([obj, hand]).detach().cpu().numpy().astype(np.float32)
        is_hand = [False] * len(obj) + [True] * len(hand)
        c = self.config
        src, tgt, r = radius_graph(pos, is_hand, c.radius_inner, c.radius_outer, c.max_neighbors)
        return torch.from_numpy(src), torch.from_numpy(tgt), torch.from_numpy(r)

    def forward(self, obj: torch.Tensor, hand: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Next object positions `(No, 3)` from object `(No, 3)`, hand `(Nh, 3)`, hand displacement `(Nh, 3)`."""
        no = obj.shape[0]
        pos = torch.cat([obj, hand])
        s = self.config.length_scale
        node_in = node_inputs(obj, hand, action, s)
        src, tgt, r = self.edges(obj, hand)
        d = (pos[tgt] - pos[src]) / r[:, None]
        edge_in = torch.cat([node_in[src], node_in[tgt], d, d.norm(dim=1, keepdim=True)], dim=1)
        node_code = self.node_encoder(node_in)
        edge_code = self.edge_encoder(edge_in)
        effect = torch.zeros_like(node_code)
        # edge_propagator on [edge code, receiver effect, sender effect], split by blocks of its
        # weight: the edge-code product is computed once, the effect products per node and
        # gathered per edge (the same function, far fewer multiplications than per edge).
        h = self.config.hidden
        w, b = self.edge_propagator.weight, self.edge_propagator.bias
        edge_part = edge_code @ w[:, :h].T + b
        w_recv, w_send = w[:, h : 2 * h], w[:, 2 * h :]
        for _ in range(self.config.propagation_steps):
            message = torch.relu(edge_part + (effect @ w_recv.T)[tgt] + (effect @ w_send.T)[src])
            agg = torch.zeros_like(effect).index_add_(0, tgt, message)
            update = self.node_propagator(torch.cat([node_code, agg], dim=1))
            effect = torch.relu(update + effect) if self.config.residual else torch.relu(update)
        motion: torch.Tensor = self.predictor(effect[:no])
        return self.finish(obj, obj + motion / s)

    def finish(self, obj: torch.Tensor, pred: torch.Tensor) -> torch.Tensor:
        """The step's output from the per-particle prediction: projected onto a planar
        rigid motion of `obj` with `rigid_planar` (the Rust kernels return the motion
        before it, as the Rust inference computes it before its projection)."""
        return planar_rigid(obj, pred) if self.config.rigid_planar else pred

    def rollout(self, obj: torch.Tensor, hand: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Object positions after each of `actions` `(H, Nh, 3)`: `(H, No, 3)`; edges rebuilt every step."""
        return rollout(self, obj, hand, actions)

    def step_batch(
        self, objs: list[torch.Tensor], hands: list[torch.Tensor], actions: list[torch.Tensor]
    ) -> list[torch.Tensor]:
        """Next object positions of each scene `(objs[i], hands[i], actions[i])`, as
        `forward` gives them; with the Rust kernels all scenes run as one graph."""
        if self.kernels == "torch":
            return [self(o, h, a) for o, h, a in zip(objs, hands, actions, strict=True)]
        s = self.config.length_scale
        node_in, positions, source, target, radius, rows = [], [], [], [], [], []
        first = 0
        for o, h, a in zip(objs, hands, actions, strict=True):
            node_in.append(node_inputs(o, h, a, s))
            positions.append(torch.cat([o, h]))
            src, tgt, r = self.edges(o, h)
            source.append(src + first)
            target.append(tgt + first)
            radius.append(r)
            rows.append(torch.arange(first, first + len(o)))
            first += len(o) + len(h)
        config = json.dumps(asdict(self.config))
        weights = [self.get_parameter(name) for name, _ in dpi_tensor_names(config)]
        motion = RustStep.apply(
            config,
            torch.cat(node_in),
            torch.cat(positions),
            torch.cat(source),
            torch.cat(target),
            torch.cat(radius),
            torch.cat(rows),
            *weights,
        )
        assert isinstance(motion, torch.Tensor)
        moved = torch.split(motion, [len(o) for o in objs])
        return [self.finish(o, o + m / s) for o, m in zip(objs, moved, strict=True)]


def save(model: nn.Module, path: str | Path, extra: dict[str, Any] | None = None) -> None:
    """Writes the weights as safetensors with the config in the `dexwm_config`
    metadata and the architecture in `dexwm_arch` (`dpi` or `pt`)."""
    from safetensors.torch import save_file

    from dexwm_py.point_transformer import PointTransformer

    arch = "pt" if isinstance(model, PointTransformer) else "dpi"
    metadata = {"dexwm_config": json.dumps(asdict(model.config)), "dexwm_arch": arch}  # type: ignore[call-overload]
    if extra:
        metadata.update({k: json.dumps(v) for k, v in extra.items()})
    save_file({k: v.detach().contiguous().float() for k, v in model.state_dict().items()}, str(path), metadata=metadata)


def load(path: str | Path) -> nn.Module:
    """Reads a model written by `save`: a `DPINet` or a `PointTransformer`."""
    from safetensors import safe_open
    from safetensors.torch import load_file

    from dexwm_py.point_transformer import PointTransformer, PtConfig

    with safe_open(str(path), framework="pt") as f:
        meta = f.metadata() or {}
    config = json.loads(meta["dexwm_config"])
    model: nn.Module = (
        PointTransformer(PtConfig(**config)) if meta.get("dexwm_arch") == "pt" else DPINet(DpiConfig(**config))
    )
    model.load_state_dict(load_file(str(path)))
    return model
