#!/usr/bin/env python3
"""Batched world-model rollouts in Rust (dexwm_py.WorldModel.rollout_batch) against the same
weights and graphs in PyTorch on CPU (radius graphs, index_add scatter), in one run.

The scene is the reshaping configuration: a 300-particle clay block (FPS of a simulated block)
and the 200-particle LEAP hand resting on it. Prints edges, seconds, the ratio, multiply-adds per
forward and the achieved rate.

    .venv/bin/python benches/model_vs_torch.py [--batch 500] [--steps 4]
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


def scene() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    # A 5.5 x 5.5 x 4 cm block sampled on a lattice, 300 by FPS, and the LEAP hand just above it.
    g = np.stack(
        np.meshgrid(np.linspace(-0.0275, 0.0275, 12), np.linspace(-0.0275, 0.0275, 12), np.linspace(0, 0.04, 9)), -1
    ).reshape(-1, 3)
    g = g + rng.normal(0, 5e-4, g.shape)
    obj = g[dexwm_py.farthest_point_sampling(g.astype(np.float32), 300)].astype(np.float32)
    hand = dexwm_py.Hand.builtin("leap")
    q = hand.rest_q()
    q[hand.joint_names.index("mount_x")] = -0.05
    ps = hand.sample_particles(200)
    x = hand.particles(ps, q)
    x[:, 2] += 0.042 - x[:, 2].min()
    return obj, x.astype(np.float32)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--batch", type=int, default=500)
    p.add_argument("--steps", type=int, default=4)
    p.add_argument("--torch-batch", type=int, default=20, help="rollouts timed in PyTorch (scaled to --batch)")
    args = p.parse_args()
    obj, hand = scene()
    torch.manual_seed(0)
    net = dm.DPINet().eval()
    path = Path(tempfile.mkdtemp()) / "m.safetensors"
    dm.save(net, path)
    rust = dexwm_py.WorldModel.load(path)
    rng = np.random.default_rng(1)
    actions = (rng.normal(0, 1e-3, (args.batch, args.steps, 1, 3)) * np.ones((1, 1, 200, 1))).astype(np.float32)
    src, dst, _ = dexwm_py.radius_graph(np.concatenate([obj, hand]), [False] * 300 + [True] * 200, 0.025, 0.04)
    edges = len(src)
    macs = rust.multiply_adds(300, 200, edges)
    # Rust encodes the start's object-object edges once for the batch (dexwm_graph::ObjectCache).
    shared_edges = int(np.sum((src < 300) & (dst < 300)))
    shared = rust.multiply_adds(0, 0, shared_edges)

    t = time.perf_counter()
    out = rust.rollout_batch(obj, hand, actions)
    t_rust = time.perf_counter() - t
    torch.set_num_threads(2)
    t = time.perf_counter()
    with torch.no_grad():
        for b in range(args.torch_batch):
            roll = net.rollout(torch.from_numpy(obj), torch.from_numpy(hand), torch.from_numpy(actions[b]))
    t_torch = (time.perf_counter() - t) * args.batch / args.torch_batch
    np.testing.assert_allclose(out[args.torch_batch - 1], roll.numpy(), atol=1e-4)
    # Multiply-adds of every forward that ran, from each step's own graph (edges change as
    # the hand moves), less the shared object-edge work of the first steps.
    total = 0
    for b in range(args.batch):
        obj_t, hand_t = obj, hand
        for s in range(args.steps):
            e = len(
                dexwm_py.radius_graph(np.concatenate([obj_t, hand_t]), [False] * 300 + [True] * 200, 0.025, 0.04)[0]
            )
            total += rust.multiply_adds(300, 200, e)
            obj_t, hand_t = out[b, s], hand_t + actions[b, s]
    done = total - (args.batch - 1) * shared
    print(f"{args.batch} rollouts x {args.steps} steps, 300 object + 200 hand particles, {edges} edges at the start")
    print(
        f"  multiply-adds per forward: {macs / 1e9:.2f} G at the start, {total / args.batch / args.steps / 1e9:.2f} G on average (dense layers)"
    )
    print(f"  {shared_edges} object-object edges at the start, encoded once for the batch in Rust")
    print(f"  Rust (2 threads, rollouts in parallel): {t_rust:8.1f} s  {2 * done / t_rust / 1e9:6.1f} GFLOP/s")
    print(
        f"  PyTorch CPU (2 threads, {args.torch_batch} rollouts timed): {t_torch:8.1f} s  {2 * total / t_torch / 1e9:6.1f} GFLOP/s"
    )
    print(f"  ratio: {t_torch / t_rust:.2f}x")


if __name__ == "__main__":
    main()
