#!/usr/bin/env python3
"""Optimiser steps of `dexwm_py.train` with dexwm's Rust training kernels
against the same steps in PyTorch (`--kernels torch`), in one run, on the
reshaping configuration: 300 clay + 200 hand particles, 3-step rollout
windows, batch 8, widths 64 and 150, length scale 100, Adam 1e-3, the same
seed, windows and order for both. Prints steps per second, the ratio, and how
far the per-step losses of the two drift apart (relative).

    .venv/bin/python benches/train_vs_torch.py [--data A.mcap ...] [--steps 100] [--wide-steps 10]

Without --data it collects 6 random reshaping episodes of the Ability Hand
(seed 3) into a temporary folder first (about a minute). The two paths
alternate in blocks of steps, so a shared machine's drifting speed falls on
both alike.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import dexwm_py
import numpy as np
import torch
from dexwm_py import model as dm
from dexwm_py import train as tr
from timing import cpu


class Run:
    """One backend's model, optimiser, losses and time, stepped a block at a time."""

    def __init__(self, kernels: str, hidden: int, windows: list[tr.Window], order: list[int], batch: int) -> None:
        torch.manual_seed(0)
        self.net = dm.DPINet(dm.DpiConfig(hidden=hidden, length_scale=100.0), kernels=kernels)  # type: ignore[arg-type]
        if windows[0].obj.dtype == np.float64:
            self.net.double()
        self.opt = torch.optim.Adam(self.net.parameters(), lr=1e-3)
        self.windows, self.order, self.batch = windows, order, batch
        self.losses: list[float] = []
        self.seconds = 0.0

    def steps(self, n: int) -> None:
        t = time.perf_counter()
        for _ in range(n):
            i = len(self.losses) * self.batch % len(self.order)
            batch = [self.windows[j] for j in self.order[i : i + self.batch]]
            self.opt.zero_grad()
            loss = tr.batch_loss(self.net, batch)
            loss.backward()  # type: ignore[no-untyped-call]
            self.opt.step()
            self.losses.append(loss.item())
        self.seconds += time.perf_counter() - t


def drift(a: np.ndarray, b: np.ndarray) -> str:
    rel = np.abs(a - b) / np.abs(a)
    return f"largest relative difference {rel.max():.2e} (step {int(rel.argmax())})"


def floor(hidden: int, steps: int, windows: list[tr.Window], order: list[int], threads: int) -> None:
    """How far PyTorch's own per-step losses drift between two thread counts (summation orders)."""
    runs = []
    for n in (threads, 1):
        torch.set_num_threads(n)
        run = Run("torch", hidden, windows, order, 8)
        run.steps(steps)
        runs.append(np.array(run.losses))
    torch.set_num_threads(threads)
    print(f"width {hidden:3}, float32: PyTorch on {threads} threads vs 1 thread, {steps} steps: {drift(*runs)}")


def compare(hidden: int, steps: int, windows: list[tr.Window], order: list[int], block: int) -> None:
    """Times `steps` optimiser steps of both paths and compares their losses."""
    if steps <= 0:
        return
    torch_run = Run("torch", hidden, windows, order, 8)
    rust_run = Run("rust", hidden, windows, order, 8)
    rust_run.steps(1)  # warm the kernels' buffers
    rust_run = Run("rust", hidden, windows, order, 8)
    done = 0
    while done < steps:
        n = min(block, steps - done)
        torch_run.steps(n)
        rust_run.steps(n)
        done += n
    a, b = np.array(torch_run.losses), np.array(rust_run.losses)
    rate_t, rate_r = steps / torch_run.seconds, steps / rust_run.seconds
    precision = "float64" if windows[0].obj.dtype == np.float64 else "float32"
    print(
        f"width {hidden:3}, {precision}: {steps} steps: PyTorch {rate_t:6.3f} steps/s ({1 / rate_t:6.3f} s/step), "
        f"Rust kernels {rate_r:6.3f} steps/s ({1 / rate_r:6.3f} s/step): {rate_r / rate_t:4.2f}x"
    )
    print(
        f"           per-step loss, Rust vs PyTorch: {drift(a, b)}; first loss {a[0]:.6e} vs {b[0]:.6e}, last {a[-1]:.6e} vs {b[-1]:.6e}"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("--data", nargs="*", type=Path, help="reshaping datasets (default: collect 6 episodes)")
    p.add_argument("--steps", type=int, default=100, help="optimiser steps at width 64")
    p.add_argument("--wide-steps", type=int, default=10, help="optimiser steps at width 150")
    p.add_argument("--f64-steps", type=int, default=10, help="optimiser steps at width 64 in float64")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument(
        "--floor", action="store_true", help="also run PyTorch on one thread: its own drift between summation orders"
    )
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    dexwm_py.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data
        if not data:
            data = [Path(tmp) / "ability_reshape.mcap"]
            print("collecting 6 reshaping episodes of the Ability Hand (seed 3) ...", flush=True)
            dexwm_py.collect("ability", "reshaping", 6, data[0], seed=3)
        windows, _, _ = tr.load_windows(list(data), "reshaping", 3, 0.0, 0)
    rng = np.random.default_rng(0)
    order = [int(i) for i in rng.permutation(len(windows))]
    print(f"{cpu()}; {args.threads} threads; {len(windows)} windows of 3 steps, batch 8")
    compare(64, args.steps, windows, order, block=10)
    if args.floor:
        floor(64, args.steps, windows, order, args.threads)
    compare(150, args.wide_steps, windows, order, block=2)
    # In float64 the two paths compute the same function to rounding: their curves coincide.
    wide = [
        tr.Window(w.obj.astype(np.float64), w.hand.astype(np.float64), w.action.astype(np.float64), w.correspondence)
        for w in windows
    ]
    compare(64, args.f64_steps, wide, order, block=5)


if __name__ == "__main__":
    main()
