"""The noise floor of CD + EMD on perceived clay: how far apart two
perceptions of the same still clay are, in the pseudo-real rig that the
deployment's dry run uses (four rendered RealSense-like cameras, noise and
dropouts, perception with the resting closure). A model's error on
perceived clouds means nothing below this floor.

    python examples/perception_floor.py --frames 6
"""

from __future__ import annotations

import argparse
import tempfile

import dexwm_py
import numpy as np
from dexwm_py import deploy


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--frames", type=int, default=6, help="perceptions of the still clay")
    p.add_argument("--hand", default="ability", choices=["ability", "leap", "xhand"])
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        stand_ins = deploy.dry_run_devices(args.hand, tmp, seed=args.seed)
        try:
            hand = stand_ins.world.scene.hand_particles()
            seen = [stand_ins.devices.observe(hand, 300) for _ in range(args.frames)]
            truth = stand_ins.world.scene.object_particles()
        finally:
            stand_ins.close()

    def cd_emd(a: np.ndarray, b: np.ndarray) -> float:
        return dexwm_py.chamfer(a, b) + dexwm_py.emd(a, b)[0]

    floor = np.array([cd_emd(seen[0], s) for s in seen[1:]])
    print(
        f"two perceptions of the same still clay: CD+EMD {floor.mean():.4f} "
        f"(min {floor.min():.4f}, max {floor.max():.4f}, {len(floor)} pairs)"
    )
    print(f"a perception against the simulator's tracked particles: CD+EMD {cd_emd(truth, seen[0]):.4f}")


if __name__ == "__main__":
    main()
