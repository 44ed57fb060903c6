"""scripts/letters_table.py: the Table I cells it writes from the runs' summaries."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[2]


def load_script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("letters_table", ROOT / "scripts" / "letters_table.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_table_counts_worse_trials_at_four_decimals_and_successes(tmp_path: Path) -> None:
    ends = {
        ("ability", "X"): [0.0223, 0.02244],  # the second rounds to the start: not worse
        ("ability", "R"): [0.0120, 0.0190],
        ("xhand", "X"): [0.0250, 0.0224],
        ("xhand", "R"): [0.0200, 0.0124],
    }
    for (hand, letter), values in ends.items():
        for seed, end in enumerate(values):
            run = tmp_path / f"{hand}_{letter}_{seed}"
            run.mkdir()
            start = 0.0224 if letter == "X" else 0.0215
            (run / "summary.json").write_text(json.dumps({"start": {"total": start}, "end": {"total": end}}))
    table = load_script().table(tmp_path, ["ability", "xhand"], "XR", 2).splitlines()
    assert table[0] == "| hand | X | R | all 4 |"
    assert table[2] == (
        "| Ability | 0.0224 → 0.0224 (0.0223–0.0224); 0 worse, 0/2 | 0.0215 → 0.0155 (0.0120–0.0190); 0 worse, 1/2 "
        "| 1/4 reached, 0 worse |"
    )
    assert table[3].endswith("| 1/4 reached, 1 worse |") and "0.0224 → 0.0237 (0.0224–0.0250); 1 worse, 0/2" in table[3]
