#!/usr/bin/env python3
"""Exact EMD (300 x 300 assignment) and Chamfer (300 x 300) in dexwm against scipy, in one run.

Both sides are called from Python on the same inputs: dexwm_py.linear_sum_assignment vs
scipy.optimize.linear_sum_assignment on the same cost matrices, dexwm_py.emd vs scipy's cdist +
linear_sum_assignment on the same clouds, and dexwm_py.chamfer vs two scipy cKDTree queries.
Warm starts are timed in Rust (`cargo bench -p dexwm-benches --bench cost`): scipy has none.

    .venv/bin/python benches/cost_vs_scipy.py
"""

from __future__ import annotations

import time

import dexwm_py
import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist


def best(fn, repeats: int = 7, inner: int = 20) -> float:
    t_best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(inner):
            fn()
        t_best = min(t_best, (time.perf_counter() - t) / inner)
    return t_best


def main() -> None:
    rng = np.random.default_rng(0)
    pairs = [
        (rng.random((300, 3)).astype(np.float32) * 0.05, rng.random((300, 3)).astype(np.float32) * 0.05)
        for _ in range(8)
    ]
    costs = [cdist(a.astype(np.float64), b.astype(np.float64)) for a, b in pairs]
    for c in costs:
        r, col = linear_sum_assignment(c)
        r2, col2 = dexwm_py.linear_sum_assignment(c)
        assert abs(c[r, col].sum() - c[r2, col2].sum()) <= 1e-9 * c[r, col].sum()
    k = iter(range(10**9))
    t_scipy = best(lambda: linear_sum_assignment(costs[next(k) % 8]))
    t_ours = best(lambda: dexwm_py.linear_sum_assignment(costs[next(k) % 8]))
    t_emd_scipy = best(
        lambda: [linear_sum_assignment(cdist(a.astype(np.float64), b.astype(np.float64))) for a, b in pairs[:1]]
    )
    t_emd = best(lambda: [dexwm_py.emd(a, b) for a, b in pairs[:1]])
    t_kd = best(lambda: [cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean() for a, b in pairs[:1]])
    t_cd = best(lambda: [dexwm_py.chamfer(a, b) for a, b in pairs[:1]])
    print(f"{'benchmark':<36} {'dexwm':>10} {'scipy':>10}  ratio (scipy / dexwm)")
    print(f"{'assignment 300x300 (cold)':<36} {t_ours * 1e3:>8.3f}ms {t_scipy * 1e3:>8.3f}ms  {t_scipy / t_ours:.2f}x")
    print(
        f"{'EMD 300 vs 300 (cold, with costs)':<36} {t_emd * 1e3:>8.3f}ms {t_emd_scipy * 1e3:>8.3f}ms  {t_emd_scipy / t_emd:.2f}x  (cdist + linear_sum_assignment)"
    )
    print(
        f"{'Chamfer 300 vs 300':<36} {t_cd * 1e3:>8.3f}ms {t_kd * 1e3:>8.3f}ms  {t_kd / t_cd:.2f}x  (cKDTree build + 2 queries)"
    )


if __name__ == "__main__":
    main()
