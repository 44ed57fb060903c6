#!/usr/bin/env python3
"""How well a pushing model predicts the box's turn: over held-out episodes, the box's true
turn over the first --steps steps (a 2-D rigid fit of the recorded particles to the start)
against the turn of the model's rollout (the same fit of the predicted particles), and the
mean position error of the predicted particles at the last step. Then the same for single
steps from the recorded state (teacher forcing): the slope of the predicted turns regressed
on the true ones (1 for an exact model; a model that predicts the mean turn given what it
sees has a slope near the squared correlation), and how strongly one step's true turn
predicts the next one's in the data.

    .venv/bin/python scripts/pushing_turns.py --model models/pushing.safetensors \\
        --data out/push/test_ability.mcap out/push/test_leap.mcap

(the held-out files of the README's pushing-model commands).
"""

from __future__ import annotations

import argparse

import dexwm_py
import numpy as np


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
    true1, predicted1, consecutive = [], [], []
    t = args.steps
    for path in args.data:
        ds = dexwm_py.Dataset(path)
        for e in range(len(ds)):
            ep = ds.episode(e)
            obj, hand, act = ep["object"], ep["hand"], ep["particle_action"]
            if len(act) < t:
                raise SystemExit(f"{path} episode {e}: {len(act)} steps, fewer than --steps {t}")
            roll = model.rollout(obj[0], hand[0], act[:t])
            true.append(fitted_turn(obj[0], obj[t]))
            predicted.append(fitted_turn(obj[0], roll[-1]))
            errors.append(np.linalg.norm(roll[-1] - obj[t], axis=-1).mean())
            steps = [fitted_turn(obj[k], obj[k + 1]) for k in range(t)]
            true1 += steps
            consecutive += list(zip(steps[:-1], steps[1:], strict=True))
            predicted1 += [fitted_turn(obj[k], model.rollout(obj[k], hand[k], act[k : k + 1])[-1]) for k in range(t)]
    tr, pr = np.array(true), np.array(predicted)
    big = np.abs(tr) > args.min_turn
    print(f"{args.model}: {len(tr)} episodes, {t}-step mean position error {np.mean(errors) * 1e3:.1f} mm")
    print(
        f"  true turn: mean |turn| {np.abs(tr).mean():.3f} rad; {big.sum()} episodes turn more than {args.min_turn} rad"
    )
    if big.any():
        print(f"  on those, predicted / true turn: {np.mean(pr[big] / tr[big]):.2f}")
    print(f"  correlation of predicted and true turns over all episodes: {np.corrcoef(tr, pr)[0, 1]:.2f}")
    t1, p1, c = np.array(true1), np.array(predicted1), np.array(consecutive)
    print(
        f"  single steps: predicted turn = {np.polyfit(t1, p1, 1)[0]:.2f} x true, correlation "
        f"{np.corrcoef(t1, p1)[0, 1]:.2f}; in the data one step's turn and the next one's correlate "
        f"{np.corrcoef(c[:, 0], c[:, 1])[0, 1]:.2f}"
    )


if __name__ == "__main__":
    main()
