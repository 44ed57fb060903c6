"""The arm that carries the hand (the paper's UFACTORY xArm), behind one
interface with a workspace box, speed caps and a safe stop.

Three parts:

- `Arm`, what the deployment loop needs of an arm: read the wrist pose,
  servo toward a nearby pose, stop.
- `SafeArm`, between the caller and any `Arm`: refuses targets that are not
  finite or lie outside the workspace box (nothing is sent), streams every
  move as steps no faster than the speed caps, and latches a stop until
  `resume`.
- `SimulatedArm`, the test double, and `XArm`, the real arm through
  UFACTORY's `xarm-python-sdk` (`pip install xarm-python-sdk`). The double
  enforces the same limits itself, so a test fails if anything outside them
  ever reaches it.

Poses are the wrist's position (m) and roll, pitch, yaw (rad; R = Rz(yaw)
Ry(pitch) Rx(roll), the xArm's convention) in the arm's base frame.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from dexwm_py._dexwm import HardwareError


class ArmLimitError(HardwareError):
    """A target outside the arm's limits (workspace, speed, a latched stop); nothing was sent."""


@dataclass(frozen=True)
class Pose:
    """A wrist pose: position (m) and roll, pitch, yaw (rad)."""

    position: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def finite(self) -> bool:
        return all(math.isfinite(v) for v in (*self.position, *self.rpy))


def rotation(rpy: tuple[float, float, float]) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def rpy_of(m: np.ndarray) -> tuple[float, float, float]:
    """The roll, pitch, yaw of a rotation matrix (the inverse of `rotation`)."""
    pitch = math.asin(max(-1.0, min(1.0, -float(m[2, 0]))))
    return (math.atan2(float(m[2, 1]), float(m[2, 2])), pitch, math.atan2(float(m[1, 0]), float(m[0, 0])))


def _axis_angle(m: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit axis and angle (rad, 0 to π) of a rotation matrix."""
    angle = math.acos(max(-1.0, min(1.0, (float(np.trace(m)) - 1.0) / 2.0)))
    w = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])
    if np.linalg.norm(w) < 1e-9:
        if angle < 1e-6:
            return np.array([1.0, 0.0, 0.0]), 0.0
        # Half a turn: the axis is the column of (R + I) / 2 with the largest norm.
        b = (m + np.eye(3)) / 2.0
        k = int(np.argmax(np.diag(b)))
        axis = b[:, k] / np.linalg.norm(b[:, k])
        return axis, angle
    return w / np.linalg.norm(w), angle


def _rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    out: np.ndarray = np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)
    return out


def distance(a: Pose, b: Pose) -> tuple[float, float]:
    """How far apart two poses are: metres between the positions, radians between the orientations."""
    metres = float(np.linalg.norm(np.subtract(b.position, a.position)))
    _, angle = _axis_angle(rotation(a.rpy).T @ rotation(b.rpy))
    return metres, angle


def interpolate(a: Pose, b: Pose, fraction: float) -> Pose:
    """The pose `fraction` of the way from `a` to `b`: straight in position, along the shortest rotation."""
    if fraction >= 1.0:
        return b
    pa, pb = np.array(a.position), np.array(b.position)
    p = pa + fraction * (pb - pa)
    ra = rotation(a.rpy)
    axis, angle = _axis_angle(ra.T @ rotation(b.rpy))
    r = ra @ _rodrigues(axis, fraction * angle)
    return Pose((float(p[0]), float(p[1]), float(p[2])), rpy_of(r))


@dataclass(frozen=True)
class ArmLimits:
    """Where the wrist may go and how fast.

    The defaults are a box above a table in front of an xArm's base and
    speeds well under the arm's own caps (the paper's skills move the wrist at
    centimetres per second)."""

    workspace_min: tuple[float, float, float] = (0.15, -0.35, 0.05)
    workspace_max: tuple[float, float, float] = (0.65, 0.35, 0.55)
    max_speed: float = 0.10
    """Fastest wrist motion, m/s."""
    max_angular_speed: float = 0.8
    """Fastest wrist rotation, rad/s."""
    max_step: float = 0.1
    """Longest time a step is credited, s: after a pause, motion still ramps."""

    def __post_init__(self) -> None:
        for name in ("max_speed", "max_angular_speed", "max_step"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"ArmLimits.{name} must be positive, got {value}")
        if any(not lo < hi for lo, hi in zip(self.workspace_min, self.workspace_max, strict=True)):
            raise ValueError(
                f"ArmLimits: workspace_min {self.workspace_min} must lie below workspace_max {self.workspace_max}"
            )

    def check(self, target: Pose) -> None:
        """Raises ArmLimitError if `target` is not finite or outside the workspace box."""
        if not target.finite():
            raise ArmLimitError(f"arm target {target}: not finite")
        for axis, v, lo, hi in zip("xyz", target.position, self.workspace_min, self.workspace_max, strict=True):
            if not lo <= v <= hi:
                raise ArmLimitError(
                    f"arm target {target.position}: {axis} = {v:.4f} m is outside the workspace [{lo}, {hi}]"
                )


class Arm(Protocol):
    """What the deployment loop needs of an arm."""

    def pose(self) -> Pose:
        """The wrist's measured pose."""
        ...

    def servo(self, target: Pose) -> None:
        """Moves toward `target`, a pose one control period away (streamed at the loop's rate)."""
        ...

    def stop(self) -> None:
        """Stops at once and holds."""
        ...


class SafeArm:
    """The limits between a caller and an `Arm`: workspace box, speed caps, a latched stop.

    `clock` gives seconds (monotonic); tests pass a fake one."""

    def __init__(self, arm: Arm, limits: ArmLimits | None = None, clock: Callable[[], float] = time.monotonic) -> None:
        self.arm = arm
        self.limits = limits or ArmLimits()
        self.clock = clock
        self.stopped = False
        self._last: tuple[Pose, float] | None = None

    def _start(self) -> tuple[Pose, float]:
        if self._last is None:
            self._last = (self.arm.pose(), self.clock())
        return self._last

    def step_toward(self, target: Pose) -> Pose:
        """Sends one step toward `target`, as far as the speed caps allow since
        the last step (at most `max_step` seconds' worth); returns the pose sent."""
        if self.stopped:
            raise ArmLimitError("the arm is stopped: resume() first")
        self.limits.check(target)
        last, then = self._start()
        now = self.clock()
        dt = min(max(now - then, 0.0), self.limits.max_step)
        metres, angle = distance(last, target)
        fraction = 1.0
        if metres > 0:
            fraction = min(fraction, self.limits.max_speed * dt / metres)
        if angle > 0:
            fraction = min(fraction, self.limits.max_angular_speed * dt / angle)
        step = interpolate(last, target, fraction)
        # A step between two poses in the box is in the box; one from an arm
        # left outside it is not, and is refused too.
        self.limits.check(step)
        self.arm.servo(step)
        # The next step is credited from when this one was sent in full, so that
        # the arm never sees two commands closer in time than their credit.
        self._last = (step, self.clock())
        return step

    def move_to(self, target: Pose, rate_hz: float = 100.0, sleep: Callable[[float], None] = time.sleep) -> int:
        """Streams steps at `rate_hz` until the wrist's command reaches `target`; returns the steps sent."""
        self.limits.check(target)
        steps = 0
        while True:
            sent = self.step_toward(target)
            steps += 1
            metres, angle = distance(sent, target)
            if metres < 1e-9 and angle < 1e-9:
                return steps
            sleep(1.0 / rate_hz)

    def stop(self) -> None:
        """Stops the arm and refuses every move until `resume`."""
        self.stopped = True
        self.arm.stop()

    def resume(self) -> None:
        """Accepts moves again, ramping from the arm's measured pose."""
        self.stopped = False
        self._last = (self.arm.pose(), self.clock())


@dataclass
class SimulatedArm:
    """An arm that goes where it is sent and enforces `limits` itself: a
    command outside the workspace, faster than the caps (measured on `clock`
    against the previous command, with 1e-9 of slack), or sent after a stop
    raises ArmLimitError. `commands` keeps every pose it accepted."""

    limits: ArmLimits
    start: Pose
    clock: Callable[[], float] = time.monotonic
    commands: list[Pose] = field(default_factory=list)
    stopped: bool = False
    _last: tuple[Pose, float] | None = field(default=None, init=False, repr=False)

    def pose(self) -> Pose:
        return self.commands[-1] if self.commands else self.start

    def servo(self, target: Pose) -> None:
        if self.stopped:
            raise ArmLimitError("simulated arm: a command after a stop")
        self.limits.check(target)
        now = self.clock()
        last, then = self._last or (self.pose(), now - self.limits.max_step)
        dt = min(max(now - then, 0.0), self.limits.max_step)
        metres, angle = distance(last, target)
        if metres > self.limits.max_speed * dt + 1e-9 or angle > self.limits.max_angular_speed * dt + 1e-9:
            raise ArmLimitError(
                f"simulated arm: {metres * 1e3:.3f} mm and {angle:.4f} rad in {dt * 1e3:.1f} ms exceed the caps"
            )
        self.commands.append(target)
        self._last = (target, now)

    def stop(self) -> None:
        self.stopped = True


class XArm:
    """A UFACTORY xArm through `xarm-python-sdk` (`pip install xarm-python-sdk`),
    streamed in its servo-Cartesian mode (mode 1). Wrap it in `SafeArm`."""

    def __init__(self, ip: str) -> None:
        try:
            from xarm.wrapper import XArmAPI  # type: ignore[import-not-found]
        except ImportError as e:
            raise ImportError("XArm needs UFACTORY's SDK: pip install xarm-python-sdk") from e
        self._api: Any = XArmAPI(ip, is_radian=True)
        self._api.motion_enable(enable=True)
        self._api.set_mode(1)  # servo motion: each command is one small step
        self._api.set_state(0)

    def pose(self) -> Pose:
        code, p = self._api.get_position(is_radian=True)
        if code != 0:
            raise HardwareError(f"xArm: get_position failed with code {code}")
        return Pose((p[0] / 1e3, p[1] / 1e3, p[2] / 1e3), (p[3], p[4], p[5]))

    def servo(self, target: Pose) -> None:
        x, y, z = (v * 1e3 for v in target.position)
        code = self._api.set_servo_cartesian([x, y, z, *target.rpy], is_radian=True)
        if code != 0:
            raise HardwareError(f"xArm: set_servo_cartesian failed with code {code}")

    def stop(self) -> None:
        self._api.emergency_stop()
