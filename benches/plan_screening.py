#!/usr/bin/env python3
"""Ensemble screening in the planner (`screen` of `[planner]`): one planning update with the
default ensemble where every member predicts every candidate (screen 1) against updates where
the members after the first predict only the first member's best share of the candidates, over
several targets and seeds, in one run.

For each setting it prints the update's mean wall-clock time, the mean best predicted cost (CD +
EMD, the mean of the members), how many updates found a plan that every member predicts to gain
(what the closed loop needs to act), and the mean cost of the clay after the plan's first skill
carried out in the simulator.

    .venv/bin/python benches/plan_screening.py [--preset quick] [--screens 1 0.5 0.25]
        [--targets X R T A press pinch] [--seeds 0 1 2] [--hand ability]
"""

from __future__ import annotations

import argparse
import statistics

import dexwm_py
from timing import SETTING_HEAD, PlannedUpdate, cpu, planned_update, setting_cells, target_cloud
from tqdm import tqdm


def main() -> None:
    p = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("--preset", default="quick")
    p.add_argument("--screens", type=float, nargs="+", default=[1.0, 0.5, 0.25])
    p.add_argument("--targets", nargs="+", default=["X", "R", "T", "A", "press", "pinch", "press_pinch"])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--hand", default="ability")
    args = p.parse_args()
    dexwm_py.set_num_threads(2)
    targets = {name: target_cloud(name) for name in args.targets}
    runs = [(s, t, seed) for t in args.targets for seed in args.seeds for s in args.screens]
    rows: dict[float, list[PlannedUpdate]] = {s: [] for s in args.screens}
    per_target: dict[tuple[float, str], list[float]] = {}
    for screen, name, seed in tqdm(runs, desc="updates"):
        r = planned_update(args.hand, None, {"screen": screen}, seed, targets[name], 1, preset=args.preset)
        rows[screen].append(r)
        per_target.setdefault((screen, name), []).append(r.cost)
    print(
        f"{args.hand}, preset {args.preset}, the default ensemble, targets {' '.join(args.targets)}, "
        f"seeds {args.seeds}; {cpu()}, 2 threads"
    )
    head, rule = SETTING_HEAD.split("\n")
    print(f"| screen {head}\n|---{rule}")
    for s in args.screens:
        print(f"| {s} | {setting_cells(rows[s])} |")
    print("\nmean best predicted per target:")
    print("| screen | " + " | ".join(args.targets) + " |")
    print("|---|" + "---|" * len(args.targets))
    for s in args.screens:
        cells = " | ".join(f"{statistics.fmean(per_target[(s, t)]):.4f}" for t in args.targets)
        print(f"| {s} | {cells} |")


if __name__ == "__main__":
    main()
