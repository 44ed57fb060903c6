#!/usr/bin/env python3
"""Successive halving in the planner (`keep` of `[planner]`): one planning update toward a letter
with every candidate predicted to the end (keep 1) against updates that drop the worst candidates
after each skill but the last, at the same samples and at the same number of predicted skills
(more samples), over several seeds, in one run.

For each setting it prints the update's wall-clock time, the skills it predicted, the best
predicted cost (CD + EMD against the letter, the mean of the ensemble members) and the cost of the
clay after the plan's first `execute` skills carried out in the simulator.

    .venv/bin/python benches/plan_halving.py [--samples 100 --horizon 4 --iterations 5]
        [--keep 0.5] [--seeds 0 1 2] [--model models/reshaping.safetensors]
"""

from __future__ import annotations

import argparse

import dexwm_py
from timing import cpu, planned_update, update_cells
from tqdm import tqdm


def predicted_skills(samples: int, horizon: int, iterations: int, keep: float) -> int:
    """Skills one member predicts in an update, as the planner counts them."""
    config = {"samples": samples, "horizon": horizon, "iterations": iterations, "keep": keep, "execute": 1}
    return dexwm_py.Planner(dynamics="simulator", config=config).predicted_skills


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--samples", type=int, default=100)
    p.add_argument("--horizon", type=int, default=4)
    p.add_argument("--iterations", type=int, default=5)
    p.add_argument("--execute", type=int, default=2)
    p.add_argument("--keep", type=float, default=0.5)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--hand", default="ability")
    p.add_argument("--letter", default="X")
    p.add_argument("--model", action="append", help="a model file (repeat for an ensemble); default: the embedded ones")
    args = p.parse_args()
    dexwm_py.set_num_threads(2)
    target = dexwm_py.letter_target(args.letter)
    base = predicted_skills(args.samples, args.horizon, args.iterations, 1.0)
    # Samples at which halving predicts as many skills as the baseline.
    matched = args.samples
    while predicted_skills(matched + 1, args.horizon, args.iterations, args.keep) <= base:
        matched += 1
    settings = [("every candidate", args.samples, 1.0), ("halving", args.samples, args.keep)]
    settings.append(("halving, same skills", matched, args.keep))
    model = args.model if args.model is None or len(args.model) > 1 else args.model[0]
    rows = {name: [] for name, _, _ in settings}
    runs = [(seed, s) for seed in args.seeds for s in settings]
    for seed, (name, samples, keep) in tqdm(runs, desc="updates"):
        config = {"samples": samples, "horizon": args.horizon, "iterations": args.iterations}
        config |= {"execute": args.execute, "keep": keep}
        rows[name].append(planned_update(args.hand, model, config, seed, target, args.execute))
    print(
        f"{args.hand} toward {args.letter}, horizon {args.horizon}, {args.iterations} iterations, "
        f"execute {args.execute}, seeds {args.seeds}; {cpu()}, 2 threads"
    )
    print("| setting | samples | keep | skills predicted | s per update | best predicted | after the executed skills |")
    print("|---|---|---|---|---|---|---|")
    for name, samples, keep in settings:
        skills = predicted_skills(samples, args.horizon, args.iterations, keep)
        print(f"| {name} | {samples} | {keep} | {skills} | {update_cells(rows[name])} |")
    print(f"doing nothing: {rows[settings[0][0]][0][3]:.4f}")


if __name__ == "__main__":
    main()
