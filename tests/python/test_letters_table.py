"""scripts/letters_table.py: the Table I cells it writes from the runs' summaries."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[2]


def writes_summary(start: str, end: str) -> str:
    """Stand-in code that writes a run's summary.json with these start and end expressions."""
    return (
        f"(out / 'summary.json').write_text(json.dumps({{'start': {{'total': {start}}}, 'end': {{'total': {end}}}}}))\n"
    )


def write_runs(out: Path, ends: dict[tuple[str, str], list[float]]) -> None:
    """A summary.json per trial with the given ends (X starts at 0.0224, the others at 0.0215)."""
    for (hand, letter), values in ends.items():
        for seed, end in enumerate(values):
            run = out / f"{hand}_{letter}_{seed}"
            run.mkdir()
            start = 0.0224 if letter == "X" else 0.0215
            (run / "summary.json").write_text(json.dumps({"start": {"total": start}, "end": {"total": end}}))


def test_the_table_counts_worse_trials_at_four_decimals_and_successes(script: ModuleType, tmp_path: Path) -> None:
    ends = {
        ("ability", "X"): [0.0223, 0.02244],  # the second rounds to the start: not worse
        ("ability", "R"): [0.0120, 0.0190],
        ("xhand", "X"): [0.0250, 0.0224],
        ("xhand", "R"): [0.0200, 0.0124],
    }
    write_runs(tmp_path, ends)
    table = script.table(tmp_path, ["ability", "xhand"], "XR", range(2)).splitlines()
    assert table[0] == "| hand | X | R | all 4 |"
    assert table[2] == (
        "| Ability | 0.0224 → 0.0224 (0.0223–0.0224); 0 worse, 0/2 | 0.0215 → 0.0155 (0.0120–0.0190); 0 worse, 1/2 "
        "| 1/4 reached, 0 worse |"
    )
    assert table[3].endswith("| 1/4 reached, 1 worse |") and "0.0224 → 0.0237 (0.0224–0.0250); 1 worse, 0/2" in table[3]


def test_the_floor_table_measures_progress_toward_each_letters_own_floor(script: ModuleType, tmp_path: Path) -> None:
    import statistics

    import dexwm_py

    ends = {("ability", "R"): [0.0120, 0.0190], ("ability", "X"): [0.0224, 0.0150]}
    write_runs(tmp_path, ends)
    table = script.floor_table(tmp_path, ["ability"], "RX", range(2)).splitlines()
    floor_r, floor_x = (statistics.mean(dexwm_py.letter_floor(c)) for c in "RX")
    assert table[0] == f"| hand | R (floor {floor_r:.4f}) | X (floor {floor_x:.4f}) | all 4 |"
    closed_r = 100 * ((0.0215 - 0.0120) + (0.0215 - 0.0190)) / 2 / (0.0215 - floor_r)
    closed_x = 100 * (0.0224 - 0.0150) / 2 / (0.0224 - floor_x)
    # R's first trial ends within 0.002 of its floor, X's second does not (0.0150 > 0.0125 + 0.002).
    assert table[2] == (
        f"| Ability | {closed_r:.0f} % of the gap; 1/2 within 0.002 | {closed_x:.0f} % of the gap; 0/2 within 0.002 "
        "| 1/4 within 0.002 of the floor |"
    )


def test_other_targets_run_under_their_names_and_have_no_floor_table(
    script: ModuleType, tmp_path: Path, capsys: pytest.CaptureFixture[str], stand_in: Callable[[Path, str], Path]
) -> None:
    # A stand-in for the dexwm binary: records the target it was given and writes a summary.
    body = "(out / 'target.txt').write_text(a[a.index('--target') + 1])\n" + writes_summary("0.03", "0.01")
    fake = stand_in(tmp_path, body)
    own = tmp_path / "mine" / "blob.ply"
    runs = tmp_path / "runs"
    argv = ["--out", str(runs), "--dexwm", str(fake), "--hands", "ability", "--seeds", "1"]
    assert script.main([*argv, "--targets", "press", str(own)]) == 0
    assert (runs / "ability_press_0" / "target.txt").read_text() == str(ROOT / "examples" / "targets" / "press.ply")
    assert (runs / "ability_blob_0" / "target.txt").read_text() == str(own)
    printed = capsys.readouterr().out
    assert "| hand | press | blob | all 2 |" in printed
    assert "0.0300 → 0.0100 (0.0100–0.0100); 0 worse, 1/1" in printed and "floor" not in printed


def test_targets_that_share_a_name_are_refused(script: ModuleType, tmp_path: Path) -> None:
    argv = ["--out", str(tmp_path), "--targets", "a/blob.ply", "b/blob.ply"]
    with pytest.raises(SystemExit):
        script.main(argv)
    assert not any(tmp_path.iterdir()), "nothing was run"


def test_a_first_seed_runs_and_tables_only_the_later_seeds(
    script: ModuleType, tmp_path: Path, capsys: pytest.CaptureFixture[str], stand_in: Callable[[Path, str], Path]
) -> None:
    # The stand-in ends each trial at 0.01 * (seed + 1): the table's range shows which seeds it read.
    body = "seed = int(a[a.index('--seed') + 1])\n" + writes_summary("0.05", "0.01 * (seed + 1)")
    fake = stand_in(tmp_path, body)
    runs = tmp_path / "runs"
    argv = ["--out", str(runs), "--dexwm", str(fake), "--hands", "ability", "--targets", "press"]
    assert script.main([*argv, "--seeds", "4", "--first-seed", "2"]) == 0
    assert sorted(p.name for p in runs.iterdir()) == ["ability_press_2", "ability_press_3"]
    assert "0.0500 → 0.0350 (0.0300–0.0400); 0 worse, 0/2" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        script.main([*argv, "--seeds", "2", "--first-seed", "2"])
