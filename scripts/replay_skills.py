#!/usr/bin/env python3
"""Replays the skills closed loops carried out through world models: how well
each model predicts what a planned skill does to the cost.

For every run folder (a `dexwm plan --out` folder: summary.json,
trajectory.mcap, target.ply) under the given roots, each executed skill's
episode is rolled out by each model from its recorded start with its
recorded particle actions, and the predicted CD + EMD to the run's target
after the skill is compared with the cost the simulator gave. Prints, per
model, the correlation of predicted and realised gains, their sums and the
mean absolute error of the predicted cost.

    .venv/bin/python scripts/replay_skills.py runs/letters \\
        --model models/reshaping.safetensors models/reshaping_capped.safetensors
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import dexwm_py
import numpy as np


def replay(roots: list[Path], models: list[Path]) -> tuple[np.ndarray, np.ndarray]:
    """Realised gains (skills,) and each model's predicted gains (models, skills)."""
    nets = [dexwm_py.WorldModel.load(m) for m in models]
    realised: list[float] = []
    predicted: list[list[float]] = [[] for _ in nets]
    runs = sorted(p.parent for root in roots for p in root.glob("*/summary.json"))
    for run in runs:
        summary = json.loads((run / "summary.json").read_text())
        if summary.get("task") != "reshaping" or not any(u["executed"] for u in summary["updates"]):
            continue
        target = dexwm_py.read_target(run / "target.ply", 300)
        data = dexwm_py.Dataset(run / "trajectory.mcap")
        for i in range(len(data)):
            e = data.episode(i)
            start, hand, actions = e["object"][0], e["hand"][0], e["particle_action"][:-1]
            before = dexwm_py.cd_emd(start, target)
            realised.append(before - dexwm_py.cd_emd(e["object"][-1], target))
            for k, net in enumerate(nets):
                predicted[k].append(before - dexwm_py.cd_emd(net.rollout(start, hand, actions)[-1], target))
    return np.array(realised), np.array(predicted)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("roots", type=Path, nargs="+", help="folders of run folders")
    p.add_argument("--model", type=Path, nargs="+", required=True)
    a = p.parse_args()
    realised, predicted = replay(a.roots, a.model)
    if realised.size < 2:
        raise SystemExit(f"{', '.join(map(str, a.roots))}: fewer than two executed skills to replay")
    print(f"{realised.size} skills; realised gain summed {realised.sum():.4f}")
    print("| model | correlation | summed predicted gain | mean error |")
    print("|---|---|---|---|")
    for m, gains in zip(a.model, predicted):
        corr = float(np.corrcoef(gains, realised)[0, 1])
        print(f"| `{m.stem}` | {corr:.2f} | {gains.sum():.4f} | {np.abs(gains - realised).mean():.4f} |")


if __name__ == "__main__":
    main()
