"""scripts/clay_motion.py --by-skill: episodes grouped by the skill their header records."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

import dexwm_py
import numpy as np


def test_largest_displacement_is_the_particle_that_moved_most(script: ModuleType) -> None:
    obj = np.zeros((3, 4, 3), np.float32)
    obj[2, 1] = [0.003, 0.004, 0.0]  # 5 mm
    obj[2, 3] = [0.0, 0.0, -0.002]
    assert abs(script.largest_displacement(obj) - 0.005) < 1e-7


def test_episodes_are_grouped_by_their_recorded_skill(script: ModuleType, tmp_path: Path) -> None:
    out = tmp_path / "d.mcap"
    skills = ["fingers_pinch", "palm_press", "thumb_pinch", "finger_stroke"]
    dexwm_py.collect("ability", "reshaping", 4, out, seed=5, steps=3, config={"reshape_sampler": {"skills": skills}})
    ds = dexwm_py.Dataset(out)
    recorded = [info["params"]["episode"]["skill"] for info in ds.episodes]
    groups = script.by_skill(str(out))
    assert {k: len(v) for k, v in groups.items()} == {s: recorded.count(s) for s in set(recorded)}
    first = recorded[0]
    assert groups[first][0] == script.largest_displacement(np.asarray(ds.episode(0)["object"]))
