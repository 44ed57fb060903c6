#!/usr/bin/env python3
"""bf16 dense layers in the planner (`WorldModel(precision="bf16")`, `dexwm plan --precision bf16`):
one planning update with the models in f32 against the same update with their per-edge products
in bf16, over several targets and seeds, in one run. bf16 needs a CPU with AVX512_BF16 (AMD Zen 4
and later, Intel Sapphire Rapids and later); elsewhere the script says so and stops.

For each precision it prints the update's mean wall-clock time, the mean best predicted cost (CD +
EMD, the mean of the members), how many updates found a plan that every member predicts to gain,
and the mean cost of the clay after the plan's skills carried out in the simulator.

    .venv/bin/python benches/plan_precision.py                       # quick preset, the default four
    .venv/bin/python benches/plan_precision.py --preset paper --models reshaping --keep 0.5 \\
        --targets X T --seeds 0                                     # the paper's budget, one model
"""

from __future__ import annotations

import argparse
import statistics

import dexwm_py
from timing import ROOT, SETTING_HEAD, PlannedUpdate, cpu, planned_update, setting_cells, target_cloud
from tqdm import tqdm

DEFAULT_FOUR = ["reshaping", "reshaping_capped", "reshaping_capped_finetuned", "reshaping_chain"]


def main() -> None:
    p = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("--preset", default="quick")
    p.add_argument("--models", nargs="+", default=DEFAULT_FOUR, help="names in models/ (the default four)")
    p.add_argument("--keep", type=float, help="successive halving's keep (the preset's if not given)")
    p.add_argument("--targets", nargs="+", default=["X", "R", "T", "A", "press", "pinch"])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--hand", default="ability")
    args = p.parse_args()
    dexwm_py.set_num_threads(2)
    paths = [ROOT / "models" / f"{m}.safetensors" for m in args.models]
    f32 = [dexwm_py.WorldModel(path) for path in paths]
    try:
        bf16 = [m.with_precision("bf16") for m in f32]
    except dexwm_py.ModelError as e:
        raise SystemExit(f"{cpu()}: {e}") from e
    models = {"f32": f32, "bf16": bf16}
    config: dict[str, object] = {} if args.keep is None else {"keep": args.keep}
    execute = dexwm_py.Planner(preset=args.preset).config["execute"]
    targets = {name: target_cloud(name) for name in args.targets}
    runs = [(prec, t, seed) for t in args.targets for seed in args.seeds for prec in models]
    rows: dict[str, list[PlannedUpdate]] = {prec: [] for prec in models}
    for prec, name, seed in tqdm(runs, desc="updates"):
        rows[prec].append(
            planned_update(args.hand, models[prec], config, seed, targets[name], execute, preset=args.preset)
        )
    print(
        f"{args.hand}, preset {args.preset}{'' if args.keep is None else f' keep {args.keep}'}, models "
        f"{' '.join(args.models)}, targets {' '.join(args.targets)}, seeds {args.seeds}; {cpu()}, 2 threads"
    )
    head, rule = SETTING_HEAD.split("\n")
    print(f"| precision {head}\n|---{rule}")
    base = statistics.fmean(x.seconds for x in rows["f32"])
    for prec, got in rows.items():
        print(f"| {prec} | {setting_cells(got, base)} |")
    print("per update (f32 -> bf16): best predicted, after the skills")
    for i, (_, name, seed) in enumerate(r for r in runs if r[0] == "f32"):
        a, b = rows["f32"][i], rows["bf16"][i]
        print(f"  {name} seed {seed}: {a.cost:.5f} -> {b.cost:.5f}, {a.done:.5f} -> {b.done:.5f}")


if __name__ == "__main__":
    main()
