#!/usr/bin/env python3
"""dexwm's MLS-MPM against Taichi's CPU backend on the same scene, in one run.

The Rust benchmark (`cargo bench --bench mpm`) writes the block it simulates to
out/bench/mpm.json; this script builds the same block (same particle count,
grid, dt and material: corotated elasticity, von Mises plasticity in log
strain, the glued or frictional table) in Taichi with 2 CPU threads
(`benches/taichi_mpm.py`, which `tests/python/test_mpm_taichi.py` checks
against dexwm's step particle by particle), times 100 substeps, and prints
particle-substeps per second for both and the ratio.

    .venv/bin/python benches/mpm_vs_taichi.py        (needs: pip install taichi)
"""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def rust() -> tuple[dict, float]:
    subprocess.run(["cargo", "bench", "-p", "dexwm-benches", "--bench", "mpm", "--", "--noplot"], cwd=ROOT, check=True)
    spec = json.loads((ROOT / "out" / "bench" / "mpm.json").read_text())
    est = json.loads(
        (ROOT / "target" / "criterion" / "mpm" / "block_100_substeps" / "new" / "estimates.json").read_text()
    )
    return spec, spec["particles"] * 100 / (est["median"]["point_estimate"] * 1e-9)


def taichi(spec: dict, threads: int = 2) -> float:
    from taichi_mpm import TaichiMpm

    n = spec["particles"]
    rng = np.random.default_rng(0)
    lo, hi = np.array(spec["lo"]), np.array(spec["hi"])
    x = (lo + rng.random((n, 3)) * (hi - lo)).astype(np.float32)
    sim = TaichiMpm(x, spec["solver"], spec["material"], spec["particle_volume"], threads=threads)
    for _ in range(20):  # compile and warm up
        sim.substep()
    sim.sync()
    best = float("inf")
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(100):
            sim.substep()
        sim.sync()
        best = min(best, time.perf_counter() - t)
    assert np.isfinite(sim.positions()).all()
    return n * 100 / best


def main() -> None:
    spec, ours = rust()
    peer = taichi(spec)
    print()
    print(
        f"MLS-MPM, {spec['particles']} particles, {spec['solver']['grid']}^3 grid, dt {spec['solver']['dt']}, 2 threads"
    )
    print(f"  dexwm:  {ours / 1e6:6.2f} M particle-substeps/s")
    print(f"  Taichi: {peer / 1e6:6.2f} M particle-substeps/s (CPU backend)")
    print(f"  ratio:  {ours / peer:6.2f}x")


if __name__ == "__main__":
    main()
