#!/usr/bin/env python3
"""dexwm-kin against its peers, in one run: pinocchio FK on the same Shadow URDF and
fpsample on the same 10,000 points, then the criterion benchmark `kin`, then the ratios.

    .venv/bin/python benches/kin_vs_peers.py        (needs: pip install pin fpsample dexwm_py)
"""

from __future__ import annotations

import subprocess

import numpy as np
from timing import ROOT, best_per_call, criterion


def main() -> None:
    subprocess.run(["cargo", "bench", "-p", "dexwm-benches", "--bench", "kin", "--", "--noplot"], cwd=ROOT, check=True)

    import dexwm_py
    import fpsample
    import pinocchio as pin

    hand = dexwm_py.Hand.builtin("shadow")
    model = pin.buildModelFromXML(hand.urdf)
    data = model.createData()
    rng = np.random.default_rng(1)
    qs = [pin.randomConfiguration(model) for _ in range(64)]

    def pin_fk(n: int) -> None:
        for i in range(n):
            pin.forwardKinematics(model, data, qs[i & 63])

    pin_s = best_per_call(pin_fk, 20000)

    points = np.fromfile(ROOT / "out" / "bench" / "points.f32", dtype="<f4").reshape(-1, 3)

    def fps_peer(n: int) -> None:
        for _ in range(n):
            fpsample.fps_sampling(points, 300, start_idx=0)

    fps_s = best_per_call(fps_peer, 20)
    rows = [
        (
            "FK, Shadow 24 DoF (one configuration)",
            criterion("fk_shadow_24dof"),
            "pinocchio.forwardKinematics (from Python)",
            pin_s,
        ),
        ("FPS 300 of 10,000", criterion("fps_300_of_10000"), "fpsample.fps_sampling", fps_s),
    ]
    print()
    print(f"{'benchmark':<40} {'dexwm':>12} {'peer':>12}  ratio (peer / dexwm)")
    for name, ours, peer_name, peer in rows:
        print(f"{name:<40} {ours * 1e6:>10.2f}us {peer * 1e6:>10.2f}us  {peer / ours:5.2f}x  ({peer_name})")
    batch = criterion("particles_batch_500x200_shadow")
    print(f"{'particles, 500 configs x 200 (Shadow)':<40} {batch * 1e3:>10.3f}ms")
    del rng


if __name__ == "__main__":
    main()
