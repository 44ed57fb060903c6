#!/usr/bin/env python3
"""Fewer model steps per skill: one planning update toward a letter with a model of 8 steps per
skill against one with a model trained on skills of 4 steps (the same skills recorded at half the
frames, `dexwm collect --steps 4`), over several seeds, in one run.

A skill's joint targets and its motion in the simulator do not depend on its steps (the hand-speed
cap sets the substeps), so a 4-step model predicts the same skill in half the forwards. For each
setting it prints the update's wall-clock time, the best predicted cost (CD + EMD against the
letter) and the cost of the clay after the plan's first `execute` skills carried out in the
simulator at the setting's steps: the plans are only as good as what they do.

    .venv/bin/python benches/skill_steps.py --model4 out/s4/steps4.safetensors
        [--model8 models/reshaping_twist.safetensors] [--samples 100 --horizon 2 --iterations 5]
        [--letter T] [--seeds 0 1 2]
"""

from __future__ import annotations

import argparse

import dexwm_py
from timing import cpu, planned_update, update_cells
from tqdm import tqdm


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model8", default="models/reshaping_twist.safetensors", help="the model of 8 steps per skill")
    p.add_argument("--model4", required=True, help="the model of 4 steps per skill")
    p.add_argument("--samples", type=int, default=100)
    p.add_argument("--horizon", type=int, default=2)
    p.add_argument("--iterations", type=int, default=5)
    p.add_argument("--execute", type=int, default=1)
    p.add_argument("--keep", type=float, default=0.5)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--hand", default="ability")
    p.add_argument("--letter", default="T")
    args = p.parse_args()
    dexwm_py.set_num_threads(2)
    target = dexwm_py.letter_target(args.letter)
    settings = [("8 steps a skill", args.model8, 8), ("4 steps a skill", args.model4, 4)]
    rows: dict[str, list[tuple[float, float, float, float]]] = {name: [] for name, _, _ in settings}
    runs = [(seed, s) for seed in args.seeds for s in settings]
    for seed, (name, model, steps) in tqdm(runs, desc="updates"):
        config = {"samples": args.samples, "horizon": args.horizon, "iterations": args.iterations}
        config |= {"execute": args.execute, "keep": args.keep, "space": {"steps": steps}}
        rows[name].append(planned_update(args.hand, model, config, seed, target, args.execute, steps))
    print(
        f"{args.hand} toward {args.letter}, {args.samples} samples x horizon {args.horizon} x "
        f"{args.iterations} iterations, keep {args.keep}, execute {args.execute}, seeds {args.seeds}; "
        f"{cpu()}, 2 threads"
    )
    print("| setting | model | s per update | best predicted | after the executed skills |")
    print("|---|---|---|---|---|")
    for name, model, _ in settings:
        print(f"| {name} | `{model}` | {update_cells(rows[name])} |")
    print(f"doing nothing: {rows[settings[0][0]][0][3]:.4f}")


if __name__ == "__main__":
    main()
