"""scripts/pushing_table.py: the poses it draws, the commands it runs and the table it writes."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import pytest


def test_poses_are_seeded_and_within_their_ranges(script: ModuleType) -> None:
    poses = script.draw_poses(20, 3, 0.7, 0.06)
    assert poses == script.draw_poses(20, 3, 0.7, 0.06)
    assert poses != script.draw_poses(20, 4, 0.7, 0.06)
    assert all(abs(y) <= 0.7 and abs(x) <= 0.06 and abs(z) <= 0.06 for y, x, z in poses)
    assert max(abs(y) for y, _, _ in poses) > 0.5, "the yaws spread over the range"


def test_each_setting_plans_toward_every_pose_and_the_table_counts_successes(
    script: ModuleType, tmp_path: Path, capsys: pytest.CaptureFixture[str], stand_in: Callable[[Path, str], Path]
) -> None:
    # A stand-in for the dexwm binary: records its arguments; reaches the target only with --dynamics.
    fake = stand_in(
        tmp_path,
        "(out / 'args.txt').write_text(' '.join(a[1:]))\n"
        "ok = '--dynamics' in a\n"
        "s = {'start': {'total': 0.05}, 'end': {'total': 0.01 if ok else 0.06}, 'success': ok, 'skills': 2,\n"
        "     'end_pose': {'yaw': 0.25, 'xy': [0.01, -0.02]}}\n"
        "(out / 'summary.json').write_text(json.dumps(s))\n",
    )
    runs = tmp_path / "runs"
    argv = ["--out", str(runs), "--dexwm", str(fake), "--poses", "2", "--seed", "5"]
    settings = ["--setting", "known=--dynamics simulator", "--setting", "mine=--model m.safetensors"]
    assert script.main([*argv, *settings]) == 0
    yaw, x, y = script.draw_poses(2, 5, 0.7, 0.06)[1]
    args = (runs / "mine_1" / "args.txt").read_text()
    assert f"--target-yaw={yaw} --target-xy={x},{y}" in args and args.endswith("--model m.safetensors")
    printed = capsys.readouterr().out
    assert "| target (yaw, centre) | start | known | mine |" in printed
    assert "0.0100 **reached**; yaw +0.25, (+1.0, -2.0) cm, 2 pushes" in printed
    assert "0.0600 (worse)" in printed
    assert "| reached | | 2/2 | 0/2 |" in printed
