#!/usr/bin/env python3
"""One pinch from the untouched block, carried out in the simulator three ways,
scored by CD + EMD against a letter: whether another way of closing the
fingers would give the planner a better first step.

- `as planned`: the skill as `dexwm plan` places it (`ReshapingScene.place_skill`):
  the fingers flex about the wrist, which stays where it was placed.
- `symmetric`: the arm carries the wrist so that the midpoint of the index and
  thumb tips stays over the contact point all through the skill: the two tips
  close on each other about a fixed point, as a person pinches clay.
- `symmetric, tips at H`: the same, with the hand's lowest point lowered to H
  above the table over the first three steps and held there, so that the
  tips close level through the clay.

Prints one row per start yaw (the direction the fingers close in goes round
with it), and the cost of the block as it is.

    .venv/bin/python scripts/pinch_variants.py --hand ability --letter X --offset 0.016 0.016 --close 0.9
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence

import dexwm_py
import numpy as np
from tqdm import tqdm

LEVEL_STEPS = 3


class Pinches:
    """The variants of one hand's pinches on a fresh block."""

    def __init__(self, hand: str) -> None:
        self.hand = dexwm_py.Hand(hand)
        names = list(self.hand.joint_names)
        links = list(self.hand.link_names)
        self.ix, self.iy, self.iz = (names.index(n) for n in ("mount_x", "mount_y", "mount_z"))
        self.tips = (links.index("index_tip"), links.index("thumb_tip"))
        self.block = dexwm_py.ReshapingScene(hand)
        self.particles = self.block.hand_particle_set

    def lowest(self, q: np.ndarray) -> float:
        return float(np.asarray(self.hand.particles(self.particles, q))[:, 2].min())

    def midpoint(self, q: np.ndarray) -> np.ndarray:
        poses = np.asarray(self.hand.link_poses(q))
        return (poses[self.tips[0], :2, 3] + poses[self.tips[1], :2, 3]) / 2

    def planned(self, placement: dict[str, object]) -> tuple[np.ndarray, np.ndarray]:
        q0, targets = self.block.place_skill(placement)
        return np.asarray(q0), np.asarray(targets)

    def symmetric(self, placement: dict[str, object], height: float | None) -> tuple[np.ndarray, np.ndarray]:
        """The planned skill with the wrist carried so that the tips' midpoint stays where
        the planned skill's tips meet, and (with `height`) the lowest point led there."""
        q0, targets = self.planned(placement)
        meet = self.midpoint(targets[-1])
        q0 = q0.copy()
        q0[[self.ix, self.iy]] += meet - self.midpoint(q0)
        start = self.lowest(q0)
        out = []
        for j, t in enumerate(targets):
            t = t.copy()
            t[[self.ix, self.iy]] += meet - self.midpoint(t)
            if height is not None:
                want = start + (height - start) * min(1.0, (j + 1) / LEVEL_STEPS)
                t[self.iz] += want - self.lowest(t)
            out.append(t)
        return q0, np.asarray(out)

    def clay_after(self, q0: np.ndarray, targets: np.ndarray) -> np.ndarray | None:
        """The clay after stepping through `targets` from `q0`; None where the hand
        cannot start there (it would be inside the clay)."""
        scene = self.block.copy()
        try:
            scene.place_hand(q0)
        except dexwm_py.SimulationError:
            return None
        for t in targets:
            scene.step(t)
        return np.asarray(scene.object_particles())


def rows(
    hand: str,
    letter: str,
    skill: str,
    offset: Sequence[float],
    close: float,
    yaws: int,
    heights: Sequence[float],
) -> tuple[float, list[tuple[float, list[float]]]]:
    """The block's cost and, per start yaw, the cost after each variant (NaN: could not start)."""
    pinches = Pinches(hand)
    target = np.asarray(dexwm_py.letter_target(letter, 300))
    start = dexwm_py.cd_emd(np.asarray(pinches.block.object_particles()), target)
    out = []
    for yaw0 in tqdm(np.linspace(-math.pi, math.pi, yaws, endpoint=False), desc="start yaws"):
        placement = {
            "skill": skill,
            "yaw0": float(yaw0),
            "yaw": 0.0,
            "close": close,
            "depth": 0.0,
            "offset": [float(offset[0]), float(offset[1])],
            "clearance": 0.002,
        }
        plans = [pinches.planned(placement), pinches.symmetric(placement, None)]
        plans += [pinches.symmetric(placement, h) for h in heights]
        clays = [pinches.clay_after(*p) for p in plans]
        out.append((float(yaw0), [math.nan if c is None else dexwm_py.cd_emd(c, target) for c in clays]))
    return start, out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--hand", default="ability")
    p.add_argument("--letter", default="X")
    p.add_argument("--skill", default="fingers_pinch", choices=["fingers_pinch", "thumb_pinch"])
    p.add_argument("--offset", type=float, nargs=2, default=[0.016, 0.016], help="contact point from the centre (m)")
    p.add_argument("--close", type=float, default=0.9)
    p.add_argument("--yaws", type=int, default=12)
    p.add_argument("--heights", type=float, nargs="*", default=[0.005, 0.012, 0.02], help="tip heights H (m)")
    args = p.parse_args()
    start, table = rows(args.hand, args.letter, args.skill, args.offset, args.close, args.yaws, args.heights)
    heads = ["as planned", "symmetric"] + [f"symmetric, tips at {h * 100:.1f} cm" for h in args.heights]
    print(
        f"{args.hand} {args.skill}, close {args.close}, contact {args.offset} m from the centre, "
        f"toward {args.letter}; the block as it is: {start:.4f}"
    )
    print("| start yaw | " + " | ".join(heads) + " |")
    print("|---" * (len(heads) + 1) + "|")
    for yaw0, costs in table:
        print(f"| {math.degrees(yaw0):.0f}° | " + " | ".join(f"{c:.4f}" for c in costs) + " |")
    best = [np.nanmin([r[1][k] for r in table]) for k in range(len(heads))]
    print("| best | " + " | ".join(f"{b:.4f}" for b in best) + " |")


if __name__ == "__main__":
    main()
