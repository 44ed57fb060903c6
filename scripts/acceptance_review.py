"""What the closed loop's carried-out skills predicted and realised, over the
runs of one or more `letters_table.py --out` folders (each trial's
summary.json), and how a margin of the ensemble members' spread would have
judged them: for each skill, the gain its least optimistic member predicted,
the spread of the members' predictions, and the gain it realised.

    python scripts/acceptance_review.py runs/reach runs/random

A skill is counted where an update carried one out: its plan's
`executed_costs` (one per member) against the cost before (`current_cost`)
and after (`after.total`).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

# A gain worth keeping: ten times the metric's resolution between samplings (0.0005).
BIG_GAIN = 0.005


@dataclass(frozen=True)
class Skill:
    run: str
    predicted: float  # gain predicted by the least optimistic member
    spread: float  # largest minus smallest member prediction
    realised: float  # gain observed (negative: the clay got worse)


def skills_of(folders: list[Path]) -> list[Skill]:
    """Every carried-out skill of every trial under `folders`, in order."""
    out = []
    for folder in folders:
        for summary in sorted(folder.glob("*/summary.json")):
            run = json.loads(summary.read_text())
            for u in run["updates"]:
                if not u["executed"]:
                    continue
                plan, costs = u["plan"], u["plan"]["executed_costs"]
                current = plan["current_cost"]
                out.append(
                    Skill(
                        summary.parent.name,
                        current - max(costs),
                        max(costs) - min(costs),
                        current - u["after"]["total"],
                    )
                )
    return out


def review(skills: list[Skill]) -> str:
    """The lines this script prints."""
    if not skills:
        return "no skill was carried out"
    losses = [s for s in skills if s.realised < 0]
    helped = [s for s in skills if s.realised > 0]
    big = [s for s in skills if s.realised > BIG_GAIN]
    # A margin of the spread: carry a skill out only where its predicted gain exceeds the spread.
    kept = [s for s in skills if s.predicted > s.spread]
    lines = [f"{len(skills)} skills carried out, {sum(s.realised for s in skills):.4f} of CD + EMD realised in all"]
    if losses:
        lines.append(
            f"{len(losses)} made the clay worse, by {min(-s.realised for s in losses):.4f}-"
            f"{max(-s.realised for s in losses):.4f}; their predicted gains "
            f"{min(s.predicted for s in losses):.4f}-{max(s.predicted for s in losses):.4f}, spreads "
            f"{min(s.spread for s in losses):.4f}-{max(s.spread for s in losses):.4f}"
        )
    if helped:
        lines.append(
            f"the {len(helped)} that helped were predicted to gain from {min(s.predicted for s in helped):.4f}"
        )
    lines.append(
        f"a margin of the spread keeps {sum(s.realised < 0 for s in kept)} of the {len(losses)} losses and gives up "
        f"{sum(s.predicted <= s.spread for s in big)} of the {len(big)} skills that gained more than {BIG_GAIN}"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("folders", nargs="+", type=Path, help="letters_table.py --out folders")
    a = p.parse_args(argv)
    print(review(skills_of(a.folders)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
