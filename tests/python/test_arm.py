"""The arm's limits (dexwm_py.arm): no target outside the workspace or above
the speed caps ever reaches the arm, and a stop holds until resumed. The
simulated arm enforces the same limits itself, on the same fake clock."""

from __future__ import annotations

import math

import pytest
from dexwm_py.arm import ArmLimitError, ArmLimits, Pose, SafeArm, SimulatedArm, distance, interpolate, rotation, rpy_of


class Clock:
    """A clock that moves only when told to."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


LIMITS = ArmLimits(max_speed=0.1, max_angular_speed=0.5)
START = Pose((0.4, 0.0, 0.3), (math.pi, 0.0, 0.0))


def rig() -> tuple[Clock, SimulatedArm, SafeArm]:
    clock = Clock()
    arm = SimulatedArm(LIMITS, START, clock)
    return clock, arm, SafeArm(arm, LIMITS, clock)


def test_targets_outside_the_workspace_or_not_finite_never_reach_the_arm() -> None:
    _, arm, safe = rig()
    for bad in [
        Pose((0.4, 0.0, 0.01), START.rpy),  # below the box (into the table)
        Pose((0.9, 0.0, 0.3), START.rpy),
        Pose((0.4, math.nan, 0.3), START.rpy),
        Pose((0.4, 0.0, 0.3), (math.inf, 0.0, 0.0)),
    ]:
        with pytest.raises(ArmLimitError):
            safe.step_toward(bad)
        with pytest.raises(ArmLimitError):
            safe.move_to(bad, sleep=lambda _: None)
    assert arm.commands == []
    with pytest.raises(ArmLimitError, match="z = 0.0100 m is outside the workspace"):
        safe.step_toward(Pose((0.4, 0.0, 0.01)))


def test_moves_are_streamed_within_the_speed_caps() -> None:
    clock, arm, safe = rig()
    target = Pose((0.5, 0.05, 0.25), (math.pi - 0.3, 0.1, 0.4))
    metres, angle = distance(START, target)
    steps = safe.move_to(target, rate_hz=100, sleep=lambda dt: setattr(clock, "t", clock.t + dt))
    assert arm.pose() == target
    # The slower of the two caps sets the time: 0.01 s a step.
    needed = max(metres / LIMITS.max_speed, angle / LIMITS.max_angular_speed) / 0.01
    assert math.ceil(needed) <= steps <= math.ceil(needed) + 2
    for a, b in zip(arm.commands, arm.commands[1:]):
        m, r = distance(a, b)
        assert m <= LIMITS.max_speed * 0.01 + 1e-9 and r <= LIMITS.max_angular_speed * 0.01 + 1e-9


def test_a_pause_is_credited_at_most_max_step() -> None:
    clock, arm, safe = rig()
    safe.step_toward(START)
    clock.t += 5.0  # a long pause: the next step still moves at most 0.1 s worth
    sent = safe.step_toward(Pose((0.6, 0.0, 0.3), START.rpy))
    assert distance(START, sent)[0] == pytest.approx(LIMITS.max_speed * LIMITS.max_step)
    assert sent == arm.pose()


def test_a_stop_holds_until_resume() -> None:
    clock, arm, safe = rig()
    safe.step_toward(START)
    safe.stop()
    assert arm.stopped
    clock.t += 0.05
    with pytest.raises(ArmLimitError, match="stopped"):
        safe.step_toward(Pose((0.45, 0.0, 0.3), START.rpy))
    assert len(arm.commands) == 1
    arm.stopped = False  # the arm is re-enabled by hand
    safe.resume()
    clock.t += 0.05
    safe.step_toward(Pose((0.45, 0.0, 0.3), START.rpy))
    assert len(arm.commands) == 2


def test_the_simulated_arm_refuses_what_breaks_its_limits() -> None:
    clock, arm, _ = rig()
    arm.servo(START)
    clock.t += 0.01
    with pytest.raises(ArmLimitError, match="exceed the caps"):
        arm.servo(Pose((0.41, 0.0, 0.3), START.rpy))  # 10 mm in 10 ms: 1 m/s
    with pytest.raises(ArmLimitError, match="outside the workspace"):
        arm.servo(Pose((0.4, 0.0, 0.9), START.rpy))
    arm.stop()
    with pytest.raises(ArmLimitError, match="after a stop"):
        arm.servo(START)


def test_rotations_round_trip_and_interpolate_along_the_shortest_turn() -> None:
    for rpy in [(0.1, -0.2, 0.3), (math.pi - 0.01, 0.4, -2.5), (0.0, 1.2, 0.0)]:
        back = rpy_of(rotation(rpy))
        assert abs(rotation(back) - rotation(rpy)).max() < 1e-12
    a, b = Pose((0.4, 0.0, 0.3), (0.0, 0.0, 3.0)), Pose((0.4, 0.0, 0.3), (0.0, 0.0, -3.0))
    mid = interpolate(a, b, 0.5)
    assert distance(a, b)[1] == pytest.approx(2 * math.pi - 6.0)
    assert distance(a, mid)[1] == pytest.approx(math.pi - 3.0)
    with pytest.raises(ValueError, match="max_speed must be positive"):
        ArmLimits(max_speed=0.0)
