"""Deployment: the closed loop of `dexwm plan` with a hand on an arm as its
plant. The clay is perceived from a rig of depth cameras, the world model
plans skills, each skill's joint and wrist trajectory is streamed to the hand
driver and the arm under their safety limits one model step at a time, the
clay is observed after every step, and every skill is recorded as a
real-domain episode in the run's `trajectory.mcap`. The outputs are those of
`dexwm plan`: `trajectory.mcap`, `target.ply`, `final.ply`, `final.png`,
`final_particles.png`, `summary.json`.

    python -m dexwm_py.deploy --dry-run --target examples/targets/X.ply --out runs/deploy_X
    python -m dexwm_py.deploy --devices deploy.json --target examples/targets/X.ply --out runs/X

`--dry-run` runs the whole loop against stand-ins: the hand's device
emulator on a pseudo-terminal behind the real driver, `SimulatedArm` behind
`SafeArm`, and rendering cameras that see the simulator, which plays the
world the hand acts in. A live run reads a deployment file (see
docs/deployment.md) naming the hand's port, the arm's address, the
calibration and the cameras.

The loop itself is `dexwm_plan`'s (`dexwm_py.deploy_reshaping`); this module
is the devices: `Devices` maps the hand model's configuration (mount
coordinates, then joints) to an arm pose and driver joints and back.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol, cast

import numpy as np

from dexwm_py._dexwm import (
    DexwmError,
    Emulator,
    Hand,
    HandDriver,
    HardwareError,
    ReshapingScene,
    default_cameras,
    deploy_reshaping,
    perceive,
    read_target,
    render_depth,
)
from dexwm_py.arm import ArmLimits, Pose, SafeArm, SimulatedArm, distance, rotation, rpy_of
from dexwm_py.cameras import Intrinsics, Rig

# Perception of clay resting on the table with the hand in view: the hand's
# particles are masked out with a margin, the clay's hidden underside is closed.
PERCEPTION = {"exclude_radius": 0.01, "table_margin": 0.004, "close_resting": True}

MOUNT_AXES = ("mount_x", "mount_y", "mount_z", "mount_roll", "mount_pitch", "mount_yaw")


def _rigid(m: Any, what: str) -> np.ndarray:
    a = np.asarray(m, dtype=float)
    ok = (
        a.shape == (4, 4)
        and np.all(np.isfinite(a))
        and np.allclose(a[3], [0, 0, 0, 1])
        and np.allclose(a[:3, :3] @ a[:3, :3].T, np.eye(3), atol=1e-6)
    )
    if not ok:
        raise ValueError(f"{what}: expected a rigid 4 x 4 transform, got {a.tolist()}")
    return a


def _matrix(pose: Pose) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rotation(pose.rpy)
    m[:3, 3] = pose.position
    return m


def _pose(m: np.ndarray) -> Pose:
    return Pose((float(m[0, 3]), float(m[1, 3]), float(m[2, 3])), rpy_of(m[:3, :3]))


@dataclass(frozen=True)
class Calibration:
    """Where the table frame (the frame of the clay, the cameras and the hand
    model's mount) is for the arm.

    `arm_from_table` is the table frame in the arm's base frame;
    `flange_from_wrist` is the hand model's wrist frame (the mount frame of
    the hand spec) in the arm's tool frame, the pose the hand is bolted on at."""

    arm_from_table: np.ndarray
    flange_from_wrist: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self) -> None:
        object.__setattr__(self, "arm_from_table", _rigid(self.arm_from_table, "arm_from_table"))
        object.__setattr__(self, "flange_from_wrist", _rigid(self.flange_from_wrist, "flange_from_wrist"))

    def arm_pose(self, table_from_wrist: np.ndarray) -> Pose:
        """The arm's tool pose that puts the wrist at `table_from_wrist`."""
        return _pose(self.arm_from_table @ table_from_wrist @ np.linalg.inv(self.flange_from_wrist))

    def wrist(self, arm_pose: Pose) -> np.ndarray:
        """The wrist in the table frame when the arm's tool is at `arm_pose`."""
        wrist: np.ndarray = np.linalg.inv(self.arm_from_table) @ _matrix(arm_pose) @ self.flange_from_wrist
        return wrist


class Driver(Protocol):
    """What the devices need of a hand driver (`HandDriver` is one)."""

    @property
    def joint_names(self) -> list[str]: ...
    def read_state(self) -> Any: ...
    def command(self, q: list[float]) -> Any: ...
    def last_target(self) -> list[float] | None: ...
    def stop(self) -> None: ...


class World(Protocol):
    """A world that follows the devices (a dry run's simulator)."""

    def follow(self, q: Sequence[float]) -> None: ...


class Devices:
    """A hand driver, an arm and a camera rig as the plant of the closed loop.

    The hand model's configuration q is its mount coordinates (`mount_x`…, the
    wrist pose in the table frame, R = Rz(yaw) Ry(pitch) Rx(roll)) then its
    actuated joints, which must be the driver's joints (any order). A move
    streams at `rate_hz`: the arm steps toward the wrist's target within
    `SafeArm`'s caps, the fingers follow in proportion (the driver's safety
    layer ramps them), until both arrive; the measured wrist must follow the
    commands within `max_lag` (m, rad) and end within `arrival` of its
    target; the fingers must then come within `finger_arrival` (rad) of
    theirs or stop where the object holds them. A move that takes longer
    than `timeout` seconds raises HardwareError (the loop then stops the
    devices). Each observation captures every camera into `frames/<k>/` and
    perceives the clay with the hand's particles masked out."""

    def __init__(
        self,
        hand: Hand,
        driver: Driver,
        arm: SafeArm,
        rig: Rig,
        calibration: Calibration,
        frames: str | Path,
        *,
        n_object: int = 300,
        perception: dict[str, Any] | None = None,
        rate_hz: float = 100.0,
        timeout: float = 30.0,
        arrival: tuple[float, float] = (0.002, 0.02),
        max_lag: tuple[float, float] = (0.02, 0.2),
        finger_arrival: float = 0.01,
        world: World | None = None,
        sleep: Callable[[float], None] = time.sleep,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        names = hand.joint_names
        m = hand.mount_dof
        self.mount = names[:m]
        unknown = [n for n in self.mount if n not in MOUNT_AXES]
        if unknown or not {"mount_x", "mount_y", "mount_z"} <= set(self.mount):
            raise ValueError(f"hand {hand.name}: the arm needs mount_x, mount_y and mount_z in q, got {self.mount}")
        fingers = names[m:]
        if sorted(driver.joint_names) != sorted(fingers):
            raise ValueError(
                f"hand {hand.name}: the driver's joints {driver.joint_names} are not the model's {fingers}"
            )
        # Model order -> driver order.
        self._to_driver = [fingers.index(n) for n in driver.joint_names]
        self.hand, self.driver, self.arm, self.rig, self.calibration = hand, driver, arm, rig, calibration
        self.frames = Path(frames)
        self.n_object = n_object
        self.perception = dict(PERCEPTION if perception is None else perception)
        self.rate_hz, self.timeout, self.arrival, self.max_lag = rate_hz, timeout, arrival, max_lag
        self.finger_arrival = finger_arrival
        self.world, self.sleep, self.clock = world, sleep, clock
        self._observations = itertools.count()
        self._cameras: Path | None = None

    def _wrist(self, q: Sequence[float]) -> np.ndarray:
        c = dict.fromkeys(MOUNT_AXES, 0.0)
        c.update(zip(self.mount, q[: len(self.mount)], strict=True))
        return _matrix(
            Pose((c["mount_x"], c["mount_y"], c["mount_z"]), (c["mount_roll"], c["mount_pitch"], c["mount_yaw"]))
        )

    def _fingers_measured(self) -> list[float]:
        position = self.driver.read_state()["position"]
        model = [0.0] * len(self._to_driver)
        for d, i in enumerate(self._to_driver):
            model[i] = float(position[d])
        return model

    def q(self) -> list[float]:
        """The configuration measured now: the arm's pose as mount coordinates, the driver's joints."""
        w = self.calibration.wrist(self.arm.arm.pose())
        roll, pitch, yaw = rpy_of(w[:3, :3])
        c = {"mount_x": w[0, 3], "mount_y": w[1, 3], "mount_z": w[2, 3]}
        c.update(mount_roll=roll, mount_pitch=pitch, mount_yaw=yaw)
        return [float(c[n]) for n in self.mount] + self._fingers_measured()

    def move_to(self, q: Sequence[float]) -> list[float]:
        """Streams a move to `q`; returns the configuration measured on arrival."""
        q = [float(v) for v in q]
        if len(q) != self.hand.dof or not all(math.isfinite(v) for v in q):
            raise ValueError(f"move_to: expected {self.hand.dof} finite values, got {q}")
        target = self.calibration.arm_pose(self._wrist(q))
        fingers = [q[len(self.mount) + i] for i in self._to_driver]
        start = self.arm.arm.pose()
        metres, angle = distance(start, target)
        first = self._fingers_measured()
        first = [first[i] for i in self._to_driver]
        deadline = self.clock() + self.timeout
        while True:
            sent = self.arm.step_toward(target)
            lag_m, lag_a = distance(self.arm.arm.pose(), sent)
            if lag_m > self.max_lag[0] or lag_a > self.max_lag[1]:
                raise HardwareError(
                    f"move_to: the arm lags its commands by {lag_m * 1e3:.1f} mm and {lag_a:.3f} rad "
                    f"(at most {self.max_lag[0] * 1e3:.0f} mm, {self.max_lag[1]} rad): stuck or blocked"
                )
            left_m, left_a = distance(sent, target)
            progress = min(1.0 - left_m / metres if metres > 0 else 1.0, 1.0 - left_a / angle if angle > 0 else 1.0)
            self.driver.command([a + progress * (b - a) for a, b in zip(first, fingers, strict=True)])
            let_through = self.driver.last_target() or []
            hand_done = (
                len(let_through) == len(fingers)
                and max(abs(a - b) for a, b in zip(let_through, fingers, strict=True)) < 1e-6
            )
            if left_m < 1e-9 and left_a < 1e-9 and hand_done:
                break
            if self.clock() > deadline:
                raise HardwareError(
                    f"move_to: not reached within {self.timeout} s "
                    f"({left_m * 1e3:.1f} mm and {left_a:.3f} rad of the wrist left, hand done: {hand_done})"
                )
            self.sleep(1.0 / self.rate_hz)
        # Every command is out; the arm must get there (a stuck or blocked arm does not).
        while True:
            metres, angle = distance(self.arm.arm.pose(), target)
            if metres <= self.arrival[0] and angle <= self.arrival[1]:
                break
            if self.clock() > deadline:
                raise HardwareError(
                    f"move_to: the arm did not reach its target within {self.timeout} s: "
                    f"{metres * 1e3:.1f} mm and {angle:.3f} rad away"
                )
            self.sleep(1.0 / self.rate_hz)
        self._settle_fingers(deadline)
        measured = self.q()
        if self.world is not None:
            self.world.follow(measured)
        return measured

    def _settle_fingers(self, deadline: float) -> None:
        """Waits until the fingers are within `finger_arrival` of the targets the driver let
        through last (its limits clamp them) or have stopped (moved less than a tenth of it in
        one period: held by the object), so that what the move ends at does not depend on how
        fast the host ran the loop."""
        target = [float(v) for v in self.driver.last_target() or []]
        previous: list[float] | None = None
        while target:
            now = [float(v) for v in self.driver.read_state()["position"]]
            off = max(abs(a - b) for a, b in zip(now, target, strict=True))
            stopped = previous is not None and max(abs(a - b) for a, b in zip(now, previous, strict=True)) <= (
                0.1 * self.finger_arrival
            )
            if off <= self.finger_arrival or stopped:
                return
            if self.clock() > deadline:
                raise HardwareError(
                    f"move_to: the fingers did not settle within {self.timeout} s: {off:.3f} rad from their targets"
                )
            previous = now
            self.sleep(1.0 / self.rate_hz)

    def observe(self, hand: np.ndarray, n: int) -> np.ndarray:
        """`n` clay particles perceived from one frame of every camera, `hand` masked out."""
        if self._cameras is None:
            self.frames.mkdir(parents=True, exist_ok=True)
            self._cameras = self.rig.write_cameras(self.frames / "cameras.json")
        folder = self.rig.capture(self.frames / f"{next(self._observations):04d}")
        particles, _ = perceive(self._cameras, folder, n, config=self.perception, exclude=hand)
        return particles

    def stop(self) -> None:
        """Stops the arm and puts the hand in its safe state."""
        try:
            self.arm.stop()
        finally:
            self.driver.stop()


class SimulatedWorld:
    """The simulator as the world of a dry run: the hand follows what the
    devices measured (`ReshapingScene.move_hand`: simulated where the move fits
    a model step, through the air otherwise), and `camera` renders what a
    depth camera there would see (the pseudo-real renderer, with noise)."""

    def __init__(self, hand: Hand, config: dict[str, Any] | None = None, seed: int = 0) -> None:
        self.scene = ReshapingScene(hand, config=config)
        self._frames = itertools.count(seed * 1_000_003)

    def follow(self, q: Sequence[float]) -> None:
        self.scene.move_hand(np.asarray(q, dtype=float))

    def camera(self, spec: dict[str, Any]) -> RenderedCamera:
        return RenderedCamera(self, spec)


class RenderedCamera:
    """A `DepthCamera` that renders the simulated world (`render_depth`)."""

    def __init__(self, world: SimulatedWorld, spec: dict[str, Any]) -> None:
        self.name = str(spec["name"])
        self.spec = spec
        self.world = world

    def intrinsics(self) -> Intrinsics:
        s = self.spec
        return Intrinsics(s["width"], s["height"], s["fx"], s["fy"], s["cx"], s["cy"], s["depth_scale"])

    def capture(self) -> np.ndarray:
        scene = self.world.scene
        frame: np.ndarray = render_depth(
            self.spec, scene.clay_particles(), scene.hand_particles(), seed=next(self.world._frames)
        )
        return frame


# The dry run's arm: its base 0.4 m behind the clay, on the table's plane, in a
# box around the clay (z from the table up), at twice the default speeds.
DRY_RUN_ARM_FROM_TABLE = np.array([[1.0, 0, 0, 0.4], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])
DRY_RUN_LIMITS = ArmLimits(
    workspace_min=(0.25, -0.15, 0.0), workspace_max=(0.55, 0.15, 0.45), max_speed=0.2, max_angular_speed=1.6
)


@dataclass
class DryRun:
    """The stand-ins of a dry run, to close when done."""

    devices: Devices
    world: SimulatedWorld
    emulator: Emulator
    driver: HandDriver
    arm: SimulatedArm

    def close(self) -> None:
        self.driver.close()
        self.emulator.close()


def dry_run_devices(
    hand: Literal["ability", "leap", "xhand"],
    frames: str | Path,
    *,
    limits: ArmLimits = DRY_RUN_LIMITS,
    hand_speed: float = 4.0,
    sim_config: dict[str, Any] | None = None,
    seed: int = 0,
    faults: dict[str, Any] | None = None,
) -> DryRun:
    """The devices of a dry run for a built-in hand with a driver (ability,
    leap, xhand); `faults` are the emulator's (`drop_every`, `corrupt_every`, …)."""
    model = Hand.builtin(hand)
    world = SimulatedWorld(model, sim_config, seed)
    emulator = Emulator(hand, **(faults or {}))
    # A pseudo-terminal on a loaded host answers late: twice the driver's default deadline.
    driver = HandDriver(hand, emulator.path, max_speed=hand_speed, timeout_ms=100)
    calibration = Calibration(DRY_RUN_ARM_FROM_TABLE)
    q0 = [float(v) for v in world.scene.q]
    wrist = dict(zip(model.joint_names[: model.mount_dof], q0, strict=False))
    start = calibration.arm_pose(
        _matrix(Pose((wrist["mount_x"], wrist["mount_y"], wrist["mount_z"]), (0.0, 0.0, wrist.get("mount_yaw", 0.0))))
    )
    sim_arm = SimulatedArm(limits, start)
    rig = Rig([(world.camera(spec), np.array(spec["world_from_camera"])) for spec in default_cameras()])
    devices = Devices(model, driver, SafeArm(sim_arm, limits), rig, calibration, frames, world=world)
    return DryRun(devices, world, emulator, driver, sim_arm)


def live_devices(config_file: str | Path, frames: str | Path) -> tuple[Devices, Callable[[], None]]:
    """The devices of a deployment file (docs/deployment.md), and how to close them."""
    from dexwm_py.arm import XArm
    from dexwm_py.cameras import RealSenseCamera

    c = json.loads(Path(config_file).read_text())
    missing = [k for k in ("hand", "port", "arm_ip", "arm_from_table", "cameras") if k not in c]
    if missing:
        raise ValueError(f"{config_file}: the deployment file needs {', '.join(missing)} (docs/deployment.md)")
    model = Hand.builtin(c["hand"])
    driver = HandDriver(c["hand"], c["port"], max_speed=float(c.get("hand_speed", 1.0)))
    limits = ArmLimits(**c.get("arm_limits", {}))
    calibration = Calibration(np.array(c["arm_from_table"]), np.array(c.get("flange_from_wrist", np.eye(4))))
    cameras = [
        (RealSenseCamera(cam["serial"], cam.get("name")), np.array(cam["world_from_camera"])) for cam in c["cameras"]
    ]
    devices = Devices(model, driver, SafeArm(XArm(c["arm_ip"]), limits), Rig(cameras), calibration, frames)

    def close() -> None:
        driver.close()
        for camera, _ in cameras:
            camera.close()

    return devices, close


def _closed_loop_config(path: Path | None) -> dict[str, Any] | None:
    """A closed-loop TOML (`dexwm plan --config`'s format) as a dict."""
    if path is None:
        return None
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # Python 3.10: the same parser as a package
        import tomli as tomllib
    config: dict[str, Any] = tomllib.loads(path.read_text())
    return config


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m dexwm_py.deploy", description=__doc__.split("\n\n")[0])
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--dry-run", action="store_true", help="emulated hand, simulated arm, rendered cameras")
    mode.add_argument("--devices", type=Path, help="deployment file (JSON): hand, port, arm, calibration, cameras")
    p.add_argument("--target", type=Path, required=True, help="target point cloud (PLY)")
    p.add_argument("--out", type=Path, help="output folder (default: runs/deploy_<target name>)")
    p.add_argument("--hand", default="ability", choices=["ability", "leap", "xhand"], help="dry run: the hand")
    p.add_argument("--model", type=Path, help="world model weights (default: the embedded model)")
    p.add_argument("--preset", default="quick", help="planner preset: quick, middle or paper")
    p.add_argument("--config", type=Path, help="closed-loop TOML, as dexwm plan --config; over the preset")
    p.add_argument("--max-skills", type=int)
    p.add_argument("--samples", type=int)
    p.add_argument("--iterations", type=int)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    out = args.out or Path("runs") / f"deploy_{args.target.stem}"
    frames = out / "frames"

    def close() -> None:  # replaced once the devices are open
        pass

    try:
        config = _closed_loop_config(args.config)
        if args.dry_run:
            stand_ins = dry_run_devices(cast(Literal["ability", "leap", "xhand"], args.hand), frames, seed=args.seed)
            devices, close = stand_ins.devices, stand_ins.close
        else:
            devices, close = live_devices(args.devices, frames)
        summary = deploy_reshaping(
            devices,
            read_target(args.target, devices.n_object),
            out,
            hand=devices.hand,
            model=args.model,
            preset=args.preset,
            config=config,
            max_skills=args.max_skills,
            samples=args.samples,
            iterations=args.iterations,
            seed=args.seed,
            target_file=args.target,
        )
    except (DexwmError, ValueError, OSError) as e:
        print(f"deploy: error: {e}", file=sys.stderr)
        return 1
    finally:
        close()
    first, *skills = summary["lines"]
    print(f"{out}: {first}")
    for line in skills:
        print(f"  {line}")
    print("  trajectory.mcap (real-domain episodes), final.ply, final.png, final_particles.png, summary.json, frames/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
