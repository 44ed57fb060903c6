#!/usr/bin/env python3
"""How well a pushing model predicts the box's turn: over held-out episodes, the box's true
turn over the first --steps steps (from its recorded pose) against the turn of the model's
rollout (a 2-D rigid fit of the predicted particles to the start), and the mean position
error of the predicted particles at the last step.

    .venv/bin/python scripts/pushing_turns.py --model models/pushing.safetensors \\
        --data out/push/test_ability.mcap out/push/test_leap.mcap

(the held-out files of the README's pushing-model commands).
"""

from __future__ import annotations

import argparse

import dexwm_py
import numpy as np


def yaw_of(pose: np.ndarray) -> float:
    """Yaw of an upright box pose `[x, y, z, qx, qy, qz, qw]`."""
    return float(2.0 * np.arctan2(pose[5], pose[6]))


def fitted_turn(start: np.ndarray, end: np.ndarray) -> float:
    """The rotation about z that best maps `start` onto `end` (both centred), in the table plane."""
    a = start[:, :2] - start[:, :2].mean(0)
    b = end[:, :2] - end[:, :2].mean(0)
    return float(np.arctan2((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum(), (a * b).sum()))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", required=True)
    p.add_argument("--data", nargs="+", required=True)
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--min-turn", type=float, default=0.1, help="episodes turning more than this (rad) give the ratio")
    args = p.parse_args()
    model = dexwm_py.WorldModel(args.model)
    true, predicted, errors = [], [], []
    for path in args.data:
        ds = dexwm_py.Dataset(path)
        for e in range(len(ds)):
            ep = ds.episode(e)
            t = args.steps
            roll = model.rollout(ep["object"][0], ep["hand"][0], ep["particle_action"][:t])
            true.append(yaw_of(ep["object_pose"][t]) - yaw_of(ep["object_pose"][0]))
            predicted.append(fitted_turn(ep["object"][0], roll[-1]))
            errors.append(np.linalg.norm(roll[-1] - ep["object"][t], axis=-1).mean())
    tr, pr = np.array(true), np.array(predicted)
    big = np.abs(tr) > args.min_turn
    print(f"{args.model}: {len(tr)} episodes, {t}-step mean position error {np.mean(errors) * 1e3:.1f} mm")
    print(
        f"  true turn: mean |turn| {np.abs(tr).mean():.3f} rad; {big.sum()} episodes turn more than {args.min_turn} rad"
    )
    if big.any():
        print(f"  on those, predicted / true turn: {np.mean(pr[big] / tr[big]):.2f}")
    print(f"  correlation of predicted and true turns over all episodes: {np.corrcoef(tr, pr)[0, 1]:.2f}")


if __name__ == "__main__":
    main()
