#!/usr/bin/env python3
"""Closed pushing loops toward box poses drawn at random: `dexwm plan --task pushing`
toward each pose with each setting, and the markdown table of CD + EMD start -> end
(success below 0.0125) with the box's end pose beside the target's.

    python scripts/pushing_table.py --out runs/push_table --poses 5 --seed 1 \\
        --setting known="--dynamics simulator" --setting embedded="" \\
        --setting rigid="--model models/pushing.safetensors"

Poses: yaw uniform in ±--max-yaw, centre uniform in a square of ±--max-xy about
the start (the box starts at the origin, yaw 0), drawn with --seed; the same seed
draws the same poses. Trials already in --out (a summary.json) are kept, so an
interrupted table resumes.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

ROOT = Path(__file__).resolve().parent.parent


def draw_poses(n: int, seed: int, max_yaw: float, max_xy: float) -> list[tuple[float, float, float]]:
    """`n` target poses (yaw, x, y), rounded to what the command line carries."""
    rng = np.random.default_rng(seed)
    return [
        (
            round(float(rng.uniform(-max_yaw, max_yaw)), 3),
            round(float(rng.uniform(-max_xy, max_xy)), 3),
            round(float(rng.uniform(-max_xy, max_xy)), 3),
        )
        for _ in range(n)
    ]


def parse_setting(text: str) -> tuple[str, list[str]]:
    """`NAME=ARGS`: a column of the table and its extra `dexwm plan` arguments."""
    name, sep, args = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"--setting {text!r}: expected NAME=ARGS")
    return name, shlex.split(args)


def cell(summary: dict[str, Any]) -> str:
    start, end = summary["start"]["total"], summary["end"]["total"]
    pose = summary["end_pose"]
    mark = " **reached**" if summary["success"] else (" (worse)" if end > start else "")
    return (
        f"{end:.4f}{mark}; yaw {pose['yaw']:+.2f}, ({pose['xy'][0] * 100:+.1f}, {pose['xy'][1] * 100:+.1f}) cm, "
        f"{summary['skills']} pushes"
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("--out", type=Path, required=True, help="one folder per trial: SETTING_POSE")
    p.add_argument("--dexwm", default=str(ROOT / "target" / "release" / "dexwm"), help="the dexwm binary")
    p.add_argument("--hand", default="ability")
    p.add_argument("--poses", type=int, default=5)
    p.add_argument("--seed", type=int, default=1, help="draws the poses")
    p.add_argument("--max-yaw", type=float, default=0.7, help="rad")
    p.add_argument("--max-xy", type=float, default=0.06, help="m")
    p.add_argument(
        "--setting", type=parse_setting, action="append", required=True, help="NAME=ARGS (repeatable): a column"
    )
    a = p.parse_args(argv)
    poses = draw_poses(a.poses, a.seed, a.max_yaw, a.max_xy)
    names = [name for name, _ in a.setting]
    if len(set(names)) < len(names):
        p.error(f"two settings share a name: {names}")
    results: dict[tuple[str, int], dict[str, Any]] = {}
    trials = [(name, args, k) for name, args in a.setting for k in range(len(poses))]
    for name, args, k in tqdm(trials, desc="trials"):
        yaw, x, y = poses[k]
        run = a.out / f"{name}_{k}"
        if not (run / "summary.json").exists():
            cmd = [a.dexwm, "plan", "--task", "pushing", "--hand", a.hand, f"--target-yaw={yaw}"]
            cmd += [f"--target-xy={x},{y}", "--out", str(run), *args]
            done = subprocess.run(cmd, capture_output=True, text=True)
            if done.returncode != 0:
                print(f"{' '.join(cmd)} failed:\n{done.stderr}", file=sys.stderr)
                return 1
        results[(name, k)] = json.loads((run / "summary.json").read_text())
    print("| target (yaw, centre) | start | " + " | ".join(names) + " |")
    print("|---|---|" + "---|" * len(names))
    for k, (yaw, x, y) in enumerate(poses):
        start = results[(names[0], k)]["start"]["total"]
        cells = " | ".join(cell(results[(n, k)]) for n in names)
        print(f"| {yaw:+.2f} rad, ({x * 100:+.1f}, {y * 100:+.1f}) cm | {start:.4f} | {cells} |")
    reached = {n: sum(results[(n, k)]["success"] for k in range(len(poses))) for n in names}
    print("| reached | | " + " | ".join(f"{reached[n]}/{len(poses)}" for n in names) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
