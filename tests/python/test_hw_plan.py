"""The hardware and planning API from Python: a driver against an in-process
emulator (safety layer included), letter targets, and a closed loop."""

from __future__ import annotations

import json
import math
import subprocess
import time
from pathlib import Path

import dexwm_py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_driver_commands_an_emulated_leap_hand_through_the_safety_layer() -> None:
    with dexwm_py.Emulator("leap") as emu, dexwm_py.HandDriver("leap", emu.path, max_speed=4.0) as hand:
        assert hand.joint_names == [str(i) for i in range(16)]
        q = [0.0] * 16
        q[1], q[0] = 1.0, 3.0  # joint 0 beyond its 1.047 rad limit
        t0 = time.time()
        while time.time() - t0 < 1.0:
            state = hand.command(q)
        assert abs(state["position"][1] - 1.0) < 0.02 and abs(state["position"][0] - 1.047) < 0.02, state["position"]
        assert state["velocity"] is not None and len(state["velocity"]) == 16
        raw = emu.received()[-1]
        assert raw[1] == round((1.0 + math.pi) * 4096 / (2 * math.pi))
        faults = hand.faults()
        assert faults["clamped"] > 0 and faults["rate_limited"] > 0
        with pytest.raises(ValueError, match="joint target 2"):
            hand.command([0.0, 0.0, float("nan")] + [0.0] * 13)
        with pytest.raises(ValueError, match="16"):
            hand.command([0.0] * 3)
        hand.stop()
    with pytest.raises(dexwm_py.HardwareError):
        dexwm_py.HandDriver("leap", "/dev/does-not-exist")
    with pytest.raises(dexwm_py.KinematicsError):
        dexwm_py.HandDriver("allegro", "/dev/null")


def test_silent_device_is_a_hardware_error_not_a_hang() -> None:
    with dexwm_py.Emulator("ability", silent=True) as emu:
        t0 = time.time()
        with pytest.raises(dexwm_py.HardwareError, match="no reply"):
            dexwm_py.HandDriver("ability", emu.path, timeout_ms=20)
        assert time.time() - t0 < 2.0


def test_letter_targets_and_a_closed_loop_summary() -> None:
    x = dexwm_py.letter_target("X")
    assert x.shape == (300, 3) and x.dtype == np.float32
    with pytest.raises(ValueError, match="known letters"):
        dexwm_py.letter_target("7")
    # Clay of exactly the letter's shape scores about the success threshold; denser clouds score less.
    floor = dexwm_py.letter_floor("X")
    assert len(floor) == 3 and all(0.010 < f < 0.015 for f in floor)
    assert max(dexwm_py.letter_floor("X", points=1000)) < min(floor)
    with pytest.raises(ValueError, match="known letters"):
        dexwm_py.letter_floor("7")
    with pytest.raises(ValueError, match=r"\(300, 3\)"):
        dexwm_py.plan_reshaping(x[:10])
    # The embedded model plans one update with few samples; the result is a summary dict.
    out = dexwm_py.plan_reshaping(x, max_skills=1, samples=4, iterations=1)
    assert set(out) >= {"start", "end", "success", "ending", "skills", "steps", "final", "updates"}
    assert out["final"].shape == (300, 3)
    assert out["start"]["total"] == pytest.approx(out["start"]["cd"] + out["start"]["emd"])
    with pytest.raises(ValueError, match="preset"):
        dexwm_py.plan_reshaping(x, preset="huge")  # type: ignore[arg-type]
    # A dense target scores the whole clay too, at its own number of points.
    dense = dexwm_py.letter_target("X", points=1000)
    out = dexwm_py.plan_reshaping(x, max_skills=0, dense_target=dense)
    assert out["dense"]["points"] == 1000
    assert out["dense"]["start"]["total"] < out["start"]["total"]
    assert out["dense"]["end"] == out["dense"]["start"], "no skill was carried out"
    assert "dense" not in dexwm_py.plan_reshaping(x, max_skills=0)
    with pytest.raises(ValueError, match="dense target"):
        dexwm_py.plan_reshaping(x, max_skills=0, dense_target=np.zeros((20000, 3), np.float32))


def test_the_cli_and_python_summarise_the_same_run_alike(tmp_path: Path, dexwm_exe: str) -> None:
    """`dexwm plan` and `dexwm_py.plan_reshaping` share the library's run summary:
    the same run gives the same keys, distances, skill count and ending."""
    target = ROOT / "examples" / "targets" / "press.ply"
    budget = ["--max-skills", "2", "--samples", "4", "--iterations", "1", "--seed", "3"]
    out = tmp_path / "run"
    cmd = [dexwm_exe, "plan", "--target", str(target), *budget, "--threads", "1", "--quiet", "--out", str(out)]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    cli = json.loads((out / "summary.json").read_text())
    dexwm_py.set_num_threads(1)
    py = dexwm_py.plan_reshaping(dexwm_py.read_ply(target)[0], max_skills=2, samples=4, iterations=1, seed=3)
    assert set(cli) == set(py) - {"final"}
    assert cli["skills"] == py["skills"] and cli["steps"] == py["steps"] and cli["ending"] == py["ending"]
    assert cli["skills"] == sum(e["done"] for u in cli["updates"] for e in u["executed"])

    def numbers(v: object) -> list[float]:
        if isinstance(v, dict):
            return [x for k in sorted(v) for x in numbers(v[k])]
        if isinstance(v, list):
            return [x for e in v for x in numbers(e)]
        return [float(v)] if isinstance(v, (int, float)) else []

    for key in ("start", "end", "start_pose", "end_pose", "target_pose"):
        assert numbers(cli[key]) == pytest.approx(numbers(py[key]), rel=1e-9), key
    assert len(cli["updates"]) == len(py["updates"])
