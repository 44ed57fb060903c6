"""Widens a trained DPI-Net without changing what it computes: every hidden
layer gets new units whose outgoing weights are zero (so the old units see
exactly what they saw), and whose incoming weights are a fresh layer's
initialisation (so training moves them). Fine-tuning widened copies of one
model for the same steps compares widths from the same start, at a fraction
of the cost of training each from scratch.

    python scripts/widen_model.py models/reshaping_chain.safetensors --hidden 150 --out w150_init.safetensors
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import torch
from dexwm_py.model import DPINet, load, save


def widen(model: DPINet, hidden: int, seed: int) -> DPINet:
    """A copy of `model` with `hidden` units per hidden layer that computes the same function."""
    old_h = model.config.hidden
    if hidden < old_h:
        raise ValueError(f"cannot narrow a model: width {old_h} to {hidden}")
    torch.manual_seed(seed)
    wide = DPINet(replace(model.config, hidden=hidden))
    old = model.state_dict()
    new = wide.state_dict()
    for name, w in old.items():
        target = new[name]
        if w.shape == target.shape:
            target.copy_(w)
            continue
        rows = w.shape[0]  # old outputs: the first rows (hidden layers) or all (the 3-vector head)
        if w.dim() == 1:
            target[:rows] = w
            continue
        cols = w.shape[1]
        # Inputs in blocks of the hidden width (propagators: [code, receiver, sender]) map block by block.
        blocks = cols // old_h if cols % old_h == 0 and target.shape[1] == cols // old_h * hidden else 0
        target[:rows] = 0.0
        if blocks:
            for b in range(blocks):
                target[:rows, b * hidden : b * hidden + old_h] = w[:, b * old_h : (b + 1) * old_h]
        else:
            target[:rows, :cols] = w
    wide.load_state_dict(new)
    return wide


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("model", type=Path)
    p.add_argument("--hidden", type=int, required=True)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    model = load(a.model)
    if not isinstance(model, DPINet):
        p.error(f"{a.model} is not a DPI-Net")
    save(widen(model, a.hidden, a.seed), a.out, extra={"widened_from": str(a.model)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
