"""scripts/pinch_variants.py: its replay of a planned pinch is the simulator's own
execution, and its symmetric pinch closes the tips about a fixed point."""

from __future__ import annotations

import math
from types import ModuleType

import dexwm_py
import numpy as np


def placement(yaw0: float) -> dict[str, object]:
    return {
        "skill": "fingers_pinch",
        "yaw0": yaw0,
        "yaw": 0.0,
        "close": 0.6,
        "depth": 0.0,
        "offset": [0.01, -0.005],
        "clearance": 0.002,
    }


def test_the_planned_variant_is_what_execute_skill_does(script: ModuleType) -> None:
    pinches = script.Pinches("ability")
    clay = pinches.clay_after(*pinches.planned(placement(0.4)))
    scene = dexwm_py.ReshapingScene("ability")
    assert scene.execute_skill(placement(0.4)) == 0.0
    np.testing.assert_array_equal(clay, np.asarray(scene.object_particles()))
    assert np.abs(clay - np.asarray(pinches.block.object_particles())).max() > 1e-3, "the pinch moved the clay"


def test_symmetric_pinches_keep_the_tips_midpoint_and_lead_the_lowest_point(script: ModuleType) -> None:
    pinches = script.Pinches("ability")
    q0, targets = pinches.symmetric(placement(-1.0), 0.01)
    meet = pinches.midpoint(pinches.planned(placement(-1.0))[1][-1])
    for q in [q0, *targets]:
        np.testing.assert_allclose(pinches.midpoint(q), meet, atol=1e-9)
    assert all(abs(pinches.lowest(t) - 0.01) < 1e-9 for t in targets[script.LEVEL_STEPS - 1 :])
    planned = pinches.planned(placement(-1.0))[1]
    assert np.abs(targets - planned).max() > 1e-3, "the wrist is carried"


def test_rows_score_every_variant_at_every_yaw(script: ModuleType) -> None:
    start, table = script.rows("ability", "X", "fingers_pinch", [0.0, 0.0], 0.5, 2, [0.01])
    target = np.asarray(dexwm_py.letter_target("X", 300))
    block = np.asarray(dexwm_py.ReshapingScene("ability").object_particles())
    assert math.isclose(start, dexwm_py.cd_emd(block, target))
    assert [len(c) for _, c in table] == [3, 3] and table[0][0] == -math.pi
    assert all(math.isfinite(c) and c > 0 for _, costs in table for c in costs)
