"""scripts/acceptance_review.py: the skills it reads from summaries and what it counts."""

from __future__ import annotations

import json
from pathlib import Path
from types import ModuleType


def update(current: float, members: list[float], after: float, executed: bool = True) -> dict[str, object]:
    return {
        "executed": [{}] if executed else [],
        "plan": {"current_cost": current, "executed_costs": members},
        "after": {"total": after},
    }


def test_the_review_counts_losses_and_what_a_spread_margin_would_keep(script: ModuleType, tmp_path: Path) -> None:
    runs = {
        # Predicted gain 0.0010 (least optimistic member 0.0190), spread 0.0020, got worse by 0.0005.
        "a_0": [update(0.0200, [0.0170, 0.0190], 0.0205), update(0.0205, [0.0100], 0.0205, executed=False)],
        # Predicted gain 0.0080, spread 0.0120: a big gain the spread margin gives up.
        "b_0": [update(0.0400, [0.0200, 0.0320], 0.0150)],
        # Predicted gain 0.0050, spread 0.0010, worse by 0.0020: a loss the spread margin keeps.
        "c_0": [update(0.0300, [0.0240, 0.0250], 0.0320)],
    }
    for name, updates in runs.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "summary.json").write_text(json.dumps({"updates": updates}))
    skills = script.skills_of([tmp_path])
    assert [s.run for s in skills] == ["a_0", "b_0", "c_0"], "the update that carried nothing out is skipped"
    lines = script.review(skills).splitlines()
    assert lines[0] == "3 skills carried out, 0.0225 of CD + EMD realised in all"
    assert lines[1] == (
        "2 made the clay worse, by 0.0005-0.0020; their predicted gains 0.0010-0.0050, spreads 0.0010-0.0020"
    )
    assert lines[2] == "the 1 that helped were predicted to gain from 0.0080"
    assert (
        lines[3]
        == "a margin of the spread keeps 1 of the 2 losses and gives up 1 of the 1 skills that gained more than 0.005"
    )
