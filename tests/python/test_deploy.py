"""The deployment loop on stand-ins (dexwm_py.deploy): the hand's emulator on a
pseudo-terminal behind the real driver, the simulated arm behind SafeArm,
rendering cameras that see the simulator. A dry run writes what `dexwm plan`
writes and records each skill as a real-domain episode; faults (dropped
replies, a stuck arm) are handled or stop the devices."""

from __future__ import annotations

from pathlib import Path

import dexwm_py
import numpy as np
import pytest
from dexwm_py import deploy
from dexwm_py.arm import SafeArm, SimulatedArm

PRESS = {
    "skill": "palm_press",
    "yaw0": 0.4,
    "yaw": 0.2,
    "close": 0.0,
    "depth": 0.014,
    "offset": [0.0, 0.0],
    "clearance": 0.002,
}

# One small update, its plan carried out whatever it predicts: these tests are about the devices.
CONFIG = {
    "max_skills": 1,
    "min_improvement": 0.0,
    "margin_from_model_error": False,
    "success_threshold": 0.0,
    "planner": {"samples": 8, "iterations": 1},
}
CONFIG_TOML = """max_skills = 1
min_improvement = 0.0
margin_from_model_error = false
success_threshold = 0.0

[planner]
samples = 8
iterations = 1
"""


def pressed_clay() -> np.ndarray:
    """A reachable target: the clay after a press in the simulator."""
    scene = dexwm_py.ReshapingScene("ability")
    assert scene.execute_skill(PRESS) is not None
    return scene.object_particles()


def hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    d = np.linalg.norm(a[:, None] - b[None], axis=2)
    return float(max(d.min(0).max(), d.min(1).max()))


def still_clay_difference(tmp_path: Path) -> float:
    """How far apart two observations of the untouched clay are (noise and resampling), m."""
    stand_ins = deploy.dry_run_devices("ability", tmp_path / "still")
    try:
        hand = stand_ins.world.scene.hand_particles()
        a, b = (stand_ins.devices.observe(hand, 300) for _ in range(2))
    finally:
        stand_ins.close()
    return hausdorff(a, b)


def test_a_dry_run_writes_what_dexwm_plan_writes_and_records_real_episodes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "pressed.ply"
    dexwm_py.write_ply(target, pressed_clay())
    (tmp_path / "loop.toml").write_text(CONFIG_TOML)
    out = tmp_path / "run"
    args = ["--dry-run", "--target", str(target), "--config", str(tmp_path / "loop.toml"), "--out", str(out)]
    assert deploy.main(args) == 0
    printed = capsys.readouterr().out
    assert "CD+EMD" in printed and "touched the clay" in printed, printed
    files = {p.name for p in out.iterdir()}
    plan_files = {"trajectory.mcap", "target.ply", "final.ply", "final.png", "final_particles.png", "summary.json"}
    assert files == plan_files | {"frames"}
    import json

    summary = json.loads((out / "summary.json").read_text())
    assert summary["skills"] == 1 and summary["dynamics"] == "model"
    skill = summary["updates"][0]["executed"][0]
    # The hand touched the clay and moved it farther than two observations of a still clay differ.
    assert skill["closest_approach"] < 0.004 and skill["touched"], skill
    floor = still_clay_difference(tmp_path)
    assert 0.002 < floor < 0.008
    assert skill["clay_moved"] > floor + 0.003, (skill, floor)
    data = dexwm_py.Dataset(out / "trajectory.mcap")
    assert len(data) == 1
    header = data.episodes[0]
    assert header["domain"] == "real" and header["object_correspondence"] is False
    episode = data.episode(0)
    steps = summary["steps"] + 1
    assert episode["object"].shape == (steps, 300, 3) and episode["q"].shape[0] == steps
    assert "target.ply" in data.attachments and any("urdf" in name for name in data.attachments)
    # One frame folder per observation: the start, each step, after rising, and the cameras file.
    observations = sorted(p.name for p in (out / "frames").iterdir())
    assert observations[-1] == "cameras.json" and len(observations) - 1 == 1 + summary["steps"] + 1


class CountingDriver:
    """A driver that counts the stops it is sent."""

    def __init__(self, inner: dexwm_py.HandDriver) -> None:
        self.inner = inner
        self.stops = 0
        self.joint_names = inner.joint_names

    def read_state(self):  # noqa: ANN201
        return self.inner.read_state()

    def command(self, q: list[float]):  # noqa: ANN201
        return self.inner.command(q)

    def last_target(self) -> list[float] | None:
        return self.inner.last_target()

    def stop(self) -> None:
        self.stops += 1
        self.inner.stop()


def test_every_arm_command_is_within_the_limits_and_dropped_replies_are_retried(tmp_path: Path) -> None:
    # Every seventh request gets no reply: the driver retries, the run goes on.
    stand_ins = deploy.dry_run_devices("ability", tmp_path / "frames", faults={"drop_every": 7})
    try:
        summary = dexwm_py.deploy_reshaping(stand_ins.devices, pressed_clay(), tmp_path / "run", config=CONFIG)
        faults = stand_ins.driver.faults()
        received = stand_ins.emulator.received()
    finally:
        stand_ins.close()
    assert summary["skills"] == 1
    assert faults["timeouts"] > 0 and faults["retries"] > 0, faults
    # The hand got the skill's finger targets; the arm got every wrist step, each
    # within the workspace and the speed caps (the simulated arm refuses any other).
    assert len(received) > 10
    commands = stand_ins.arm.commands
    assert len(commands) > 10
    limits = deploy.DRY_RUN_LIMITS
    for pose in commands:
        assert all(lo <= v <= hi for v, lo, hi in zip(pose.position, limits.workspace_min, limits.workspace_max))


class HeldDriver(CountingDriver):
    """A driver whose first joint stops short of its target, as a finger the clay holds."""

    def read_state(self):  # noqa: ANN201
        state = dict(self.inner.read_state())
        target = self.inner.last_target()
        if target is not None:
            state["position"] = [target[0] - 0.2, *state["position"][1:]]
        return state


def test_a_move_ends_with_the_fingers_at_their_targets_or_where_they_stopped(tmp_path: Path) -> None:
    stand_ins = deploy.dry_run_devices("ability", tmp_path / "frames")
    devices = stand_ins.devices
    try:
        q = list(devices.q())
        m = devices.hand.mount_dof
        lower, upper = devices.hand.lower, devices.hand.upper
        # Close every finger halfway at once: the servos lag their commands (a 50 ms time constant).
        q[m:] = [lo + 0.5 * (hi - lo) for lo, hi in zip(lower[m:], upper[m:], strict=True)]
        measured = devices.move_to(q)
        sent = stand_ins.driver.last_target()
        position = stand_ins.driver.read_state()["position"]
        assert max(abs(a - b) for a, b in zip(position, sent, strict=True)) <= devices.finger_arrival
        assert max(abs(a - b) for a, b in zip(measured[m:], q[m:], strict=True)) <= devices.finger_arrival
        # A finger held short of its target: the move ends once it stops, without an error.
        devices.driver = HeldDriver(stand_ins.driver)
        q[m:] = [lo + 0.3 * (hi - lo) for lo, hi in zip(lower[m:], upper[m:], strict=True)]
        measured = devices.move_to(q)
        held = m + devices.hand.joint_names[m:].index(stand_ins.driver.joint_names[0])
        assert abs(measured[held] - q[held]) > 0.1
    finally:
        stand_ins.close()


class StuckArm(SimulatedArm):
    """An arm that accepts commands and does not move."""

    def pose(self):  # noqa: ANN201
        return self.start


def test_a_stuck_arm_stops_the_arm_and_the_hand_and_is_raised(tmp_path: Path) -> None:
    stand_ins = deploy.dry_run_devices("ability", tmp_path / "frames")
    devices = stand_ins.devices
    stuck = StuckArm(deploy.DRY_RUN_LIMITS, stand_ins.arm.start)
    devices.arm = SafeArm(stuck, deploy.DRY_RUN_LIMITS)
    devices.driver = driver = CountingDriver(stand_ins.driver)
    devices.timeout = 1.0
    try:
        with pytest.raises(dexwm_py.HardwareError, match="stuck or blocked"):
            dexwm_py.deploy_reshaping(devices, pressed_clay(), tmp_path / "run", config=CONFIG)
    finally:
        stand_ins.close()
    # The loop stopped the devices: the arm is latched, the hand was sent to its safe state.
    assert devices.arm.stopped and stuck.stopped
    assert driver.stops == 1


def test_devices_refuse_a_driver_of_another_hand_and_a_calibration_that_is_not_rigid(tmp_path: Path) -> None:
    stand_ins = deploy.dry_run_devices("ability", tmp_path / "frames")
    d = stand_ins.devices
    try:
        with pytest.raises(ValueError, match="driver's joints"):
            deploy.Devices(dexwm_py.Hand.builtin("leap"), d.driver, d.arm, d.rig, d.calibration, tmp_path)
        with pytest.raises(ValueError, match="rigid"):
            deploy.Calibration(np.diag([2.0, 1.0, 1.0, 1.0]))
        with pytest.raises(ValueError, match="finite"):
            d.move_to([float("nan")] * d.hand.dof)
    finally:
        stand_ins.close()


def test_a_deployment_file_without_its_devices_is_refused_with_what_it_lacks(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    devices = tmp_path / "deploy.json"
    devices.write_text('{"hand": "ability"}')
    target = tmp_path / "t.ply"
    dexwm_py.write_ply(target, pressed_clay())
    assert deploy.main(["--devices", str(devices), "--target", str(target), "--out", str(tmp_path / "run")]) == 1
    err = capsys.readouterr().err
    assert "deploy.json: the deployment file needs port, arm_ip, arm_from_table, cameras" in err, err


def test_a_target_is_read_as_dexwm_plan_reads_it(tmp_path: Path) -> None:
    many, few = tmp_path / "many.ply", tmp_path / "few.ply"
    clay = pressed_clay()
    pool = np.concatenate([clay, clay + 0.001])
    dexwm_py.write_ply(many, pool)
    dexwm_py.write_ply(few, clay[:10])
    target = dexwm_py.read_target(many, 300)
    assert target.shape == (300, 3)
    # Sampled from the file's own points.
    assert (target[:, None] == pool[None]).all(axis=2).any(axis=1).all()
    with pytest.raises(ValueError, match="the target has 10 points; the object has 300 particles"):
        dexwm_py.read_target(few, 300)
