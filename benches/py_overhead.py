#!/usr/bin/env python3
"""The cost of calling dexwm through Python, in one run: FK of one configuration of
the 24-DoF Shadow hand from Python (`Hand.link_poses`, which also builds the numpy
result) and one particle placement (`Hand.particles`), against the same Rust call
timed by the criterion benchmark `kin`; plus the floor of any call (a property read).

    .venv/bin/python benches/py_overhead.py      (needs: pip install ./crates/dexwm-py)
"""

from __future__ import annotations

import subprocess

import numpy as np
from timing import ROOT, best_per_call, criterion


def main() -> None:
    subprocess.run(
        ["cargo", "bench", "-p", "dexwm-benches", "--bench", "kin", "--", "--noplot", "fk_shadow_24dof"],
        cwd=ROOT,
        check=True,
    )
    import dexwm_py

    hand = dexwm_py.Hand("shadow")
    ps = hand.sample_particles(200)
    rng = np.random.default_rng(0)
    lo, hi = np.nan_to_num(hand.lower, neginf=-1.0), np.nan_to_num(hand.upper, posinf=1.0)
    qs = [rng.uniform(lo, hi) for _ in range(64)]

    def property_read(n: int) -> None:
        for _ in range(n):
            _ = hand.dof

    def fk(n: int) -> None:
        for i in range(n):
            hand.link_poses(qs[i & 63])

    def particles(n: int) -> None:
        for i in range(n):
            hand.particles(ps, qs[i & 63])

    rust = criterion("fk_shadow_24dof")
    floor = best_per_call(property_read, 200_000)
    py_fk = best_per_call(fk, 20_000)
    py_particles = best_per_call(particles, 20_000)
    print()
    print(f"{'call':<52} {'time':>10}  {'overhead':>10}")
    print(f"{'Rust: FK, Shadow 24 DoF (criterion fk_shadow_24dof)':<52} {rust * 1e6:>8.2f}us")
    print(f"{'Python: Hand.dof (the floor of any call)':<52} {floor * 1e6:>8.2f}us")
    print(
        f"{'Python: Hand.link_poses(q), (L, 4, 4) float64':<52} {py_fk * 1e6:>8.2f}us  {(py_fk - rust) * 1e6:>8.2f}us  ({py_fk / rust:.1f}x the Rust call)"
    )
    print(f"{'Python: Hand.particles(set, q), 200 particles':<52} {py_particles * 1e6:>8.2f}us")


if __name__ == "__main__":
    main()
