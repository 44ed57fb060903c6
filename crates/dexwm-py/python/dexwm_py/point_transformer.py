"""The Point Transformer baseline (Zhao et al., 2021) with DPI-Net's inputs and
outputs: the same node features (particle type, action, offset from the
group's centroid), vector self-attention over each particle's k nearest
neighbours (both groups together) with a relative-position encoding, and a
head that moves object particles (hand particles move by the action). It has
no graph structure by material or radius: the inductive bias the paper's
comparison is about. PyTorch only; `dexwm eval` and the planners run DPI-Net.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from dexwm_py.model import Mlp, node_inputs, rollout


@dataclass
class PtConfig:
    """Hyperparameters of the Point Transformer."""

    hidden: int = 64
    blocks: int = 3
    k: int = 16
    length_scale: float = 1.0  # network length units per metre, as DpiConfig


class PointTransformerLayer(nn.Module):
    """y_i = sum_j softmax_j(gamma(phi(x_i) - psi(x_j) + delta_ij)) * (alpha(x_j) + delta_ij),
    delta_ij = theta(p_i - p_j), over j in the k nearest neighbours of i (per channel)."""

    def __init__(self, h: int) -> None:
        super().__init__()
        self.phi, self.psi, self.alpha = nn.Linear(h, h), nn.Linear(h, h), nn.Linear(h, h)
        self.theta = Mlp([3, h, h], final_relu=False)
        self.gamma = Mlp([h, h, h], final_relu=False)

    def forward(self, x: torch.Tensor, p: torch.Tensor, neighbours: torch.Tensor) -> torch.Tensor:
        delta: torch.Tensor = self.theta(p[:, None, :] - p[neighbours])
        logits: torch.Tensor = self.gamma(self.phi(x)[:, None, :] - self.psi(x)[neighbours] + delta)
        values: torch.Tensor = self.alpha(x)[neighbours]
        return (torch.softmax(logits, dim=1) * (values + delta)).sum(dim=1)


class PointTransformer(nn.Module):
    """f(X_t, a_t) -> X_{t+1} for the object particles; hand particles move by the action."""

    def __init__(self, config: PtConfig | None = None) -> None:
        super().__init__()
        self.config = config or PtConfig()
        h = self.config.hidden
        self.encoder = Mlp([7, h, h], final_relu=True)
        self.layers = nn.ModuleList(PointTransformerLayer(h) for _ in range(self.config.blocks))
        self.norms = nn.ModuleList(nn.LayerNorm(h) for _ in range(self.config.blocks))
        self.predictor = Mlp([h, h, 3], final_relu=False)
        with torch.no_grad():  # start close to "nothing moves", as DPINet
            last = self.predictor.layers[-1]
            assert isinstance(last, nn.Linear)
            last.weight.mul_(0.01)
            last.bias.zero_()

    def forward(self, obj: torch.Tensor, hand: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Next object positions `(No, 3)` from object `(No, 3)`, hand `(Nh, 3)`, hand displacement `(Nh, 3)`."""
        s = self.config.length_scale
        pos = torch.cat([obj, hand]) * s
        k = min(self.config.k, len(pos))
        # Neighbours by the current positions, the particle itself included.
        neighbours = torch.cdist(pos.detach(), pos.detach()).topk(k, largest=False).indices
        x = self.encoder(node_inputs(obj, hand, action, s))
        for layer, norm in zip(self.layers, self.norms):
            x = x + torch.relu(layer(norm(x), pos, neighbours))
        motion: torch.Tensor = self.predictor(x[: obj.shape[0]])
        return obj + motion / s

    def rollout(self, obj: torch.Tensor, hand: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Object positions after each of `actions` `(H, Nh, 3)`: `(H, No, 3)`."""
        return rollout(self, obj, hand, actions)
