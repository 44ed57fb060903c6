"""The paper's Table I layout for `dexwm plan`: closed loops toward the letters
X, R, T and A, five seeds each, on the Ability Hand and the XHand, and the
markdown table of docs/planning.md (start -> mean end, range, trials that end
farther from the letter than they started, successes below 0.0125), and beside
it how far each letter's trials got toward its same-shape floor (what clay of
exactly the letter's shape scores, `dexwm_py.letter_floor`): the share of the
gap from the start to the floor closed, and the trials that end within
NEAR of the floor.

    python scripts/letters_table.py --out runs/letters                 # the embedded defaults
    python scripts/letters_table.py --out runs/known -- --dynamics simulator \\
        --config examples/configs/known_dynamics_ceiling.toml          # extra dexwm plan arguments
    python scripts/letters_table.py --out runs/reach --targets press pinch press_pinch my/target.ply

`--targets` takes other targets than letters: names of examples/targets/NAME.ply or
paths of .ply files. Only letters have a same-shape floor table: a reachable target
made by the simulator shares the clay's particles, and its floor is 0.

Runs already in --out (a summary.json) are kept, so an interrupted table resumes.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

ROOT = Path(__file__).resolve().parent.parent
SUCCESS = 0.0125
# Success at the floor plus a margin: twice the floor's spread between samplings of one letter (about 0.001).
NEAR = 0.002


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("--out", type=Path, required=True, help="one folder per trial: HAND_LETTER_SEED")
    p.add_argument("--dexwm", default=str(ROOT / "target" / "release" / "dexwm"), help="the dexwm binary")
    p.add_argument("--hands", nargs="+", default=["ability", "xhand"])
    p.add_argument("--letters", default="XRTA")
    p.add_argument("--targets", nargs="+", help="other targets: names in examples/targets or .ply paths")
    p.add_argument("--seeds", type=int, default=5, help="seeds FIRST to SEEDS - 1")
    p.add_argument("--first-seed", type=int, default=0, help="the first seed (to extend a table run before)")
    p.add_argument("plan_args", nargs=argparse.REMAINDER, help="after --: more dexwm plan arguments")
    a = p.parse_args(argv)
    extra = [x for x in a.plan_args if x != "--"]
    targets = a.targets or list(a.letters)
    paths = {target_name(t): target_path(t) for t in targets}
    if len(paths) < len(targets):
        p.error(f"two targets share a name (their runs would be filed together): {targets}")
    names = list(paths)
    seeds = range(a.first_seed, a.seeds)
    if not seeds:
        p.error(f"no seeds: --first-seed {a.first_seed} is not below --seeds {a.seeds}")
    trials = [(h, name, s) for h in a.hands for name in names for s in seeds]
    for h, name, s in tqdm(trials, desc="trials"):
        run = a.out / f"{h}_{name}_{s}"
        if (run / "summary.json").exists():
            continue
        target = paths[name]
        cmd = [a.dexwm, "plan", "--hand", h, "--target", str(target), "--seed", str(s), "--out", str(run), *extra]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            print(f"{' '.join(cmd)} failed:\n{done.stderr}", file=sys.stderr)
            return 1
    print(table(a.out, a.hands, names, seeds))
    letters = [n for n in names if is_letter(n)]
    if letters:
        print()
        print(floor_table(a.out, a.hands, letters, seeds))
    return 0


def target_name(target: str) -> str:
    """The name a target's runs are filed under: its file's stem."""
    return Path(target).stem if target.endswith(".ply") else target


def target_path(target: str) -> Path:
    """A .ply path as given, or a name's file in examples/targets."""
    return Path(target) if target.endswith(".ply") else ROOT / "examples" / "targets" / f"{target}.ply"


def is_letter(name: str) -> bool:
    """Whether `name` is one of `dexwm target letter`'s letters (A to Z), which have a floor."""
    return len(name) == 1 and "A" <= name <= "Z"


NAMES = {"ability": "Ability", "xhand": "XHand"}


def runs_of(out: Path, hand: str, letter: str, seeds: range) -> list[dict[str, Any]]:
    """The summaries of a cell's trials."""
    return [json.loads((out / f"{hand}_{letter}_{s}" / "summary.json").read_text()) for s in seeds]


def table(out: Path, hands: list[str], letters: Sequence[str], seeds: range) -> str:
    """The markdown table of the runs in `out`, a column per target (letters or other names)."""
    lines = [f"| hand | {' | '.join(letters)} | all {len(letters) * len(seeds)} |", "|---" * (len(letters) + 2) + "|"]
    for h in hands:
        cells, reached, worse_all = [], 0, 0
        for letter in letters:
            runs = runs_of(out, h, letter, seeds)
            end = [r["end"]["total"] for r in runs]
            # Farther than the start at the precision the summary line prints.
            worse = sum(round(r["end"]["total"], 4) > round(r["start"]["total"], 4) for r in runs)
            ok = sum(e < SUCCESS for e in end)
            reached, worse_all = reached + ok, worse_all + worse
            cells.append(
                f"{runs[0]['start']['total']:.4f} → {statistics.mean(end):.4f} ({min(end):.4f}–{max(end):.4f}); "
                f"{worse} worse, {ok}/{len(seeds)}"
            )
        cells.append(f"{reached}/{len(letters) * len(seeds)} reached, {worse_all} worse")
        lines.append(f"| {NAMES.get(h, h)} | {' | '.join(cells)} |")
    return "\n".join(lines)


def floor_table(out: Path, hands: list[str], letters: Sequence[str], seeds: range) -> str:
    """Per letter: its same-shape floor, the mean share of the gap from the start
    to the floor that the trials closed, and the trials within NEAR of the floor."""
    import dexwm_py  # only here: the table of successes needs nothing but the summaries

    floors = {letter: statistics.mean(dexwm_py.letter_floor(letter)) for letter in letters}
    head = " | ".join(f"{letter} (floor {floors[letter]:.4f})" for letter in letters)
    lines = [f"| hand | {head} | all {len(letters) * len(seeds)} |", "|---" * (len(letters) + 2) + "|"]
    for h in hands:
        cells, near_all = [], 0
        for letter in letters:
            runs = runs_of(out, h, letter, seeds)
            floor = floors[letter]
            closed = [(r["start"]["total"] - r["end"]["total"]) / (r["start"]["total"] - floor) for r in runs]
            near = sum(r["end"]["total"] < floor + NEAR for r in runs)
            near_all += near
            cells.append(f"{100 * statistics.mean(closed):.0f} % of the gap; {near}/{len(seeds)} within {NEAR}")
        cells.append(f"{near_all}/{len(letters) * len(seeds)} within {NEAR} of the floor")
        lines.append(f"| {NAMES.get(h, h)} | {' | '.join(cells)} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
