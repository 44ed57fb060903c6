"""Hands from Python, with forward kinematics checked against pinocchio."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import dexwm_py
import numpy as np
import pinocchio as pin
import pytest

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared" / "hands"
VENDOR = [
    "ability_hand/psyonic_official/ability_hand_right_large_no_fsr.urdf",
    "allegro_hand/allegro_hand_right.urdf",
    "xhand/xhand_right.urdf",
    "leap_hand/leap_hand_right.urdf",
    "shadow_hand/shadow_hand_right.urdf",
]


def random_q(hand: dexwm_py.Hand, rng: np.random.Generator) -> np.ndarray:
    lo, hi = hand.lower, hand.upper
    q = hand.rest_q()
    finite = np.isfinite(lo) & np.isfinite(hi)
    q[finite] = rng.uniform(lo[finite], hi[finite])
    q[~finite] += rng.uniform(-0.2, 0.2, size=(~finite).sum())
    return q


def compare_with_pinocchio(hand: dexwm_py.Hand, urdf_text: str, configs: int = 100) -> float:
    """Largest link-origin disagreement (m) between dexwm and pinocchio, poses relative to the root."""
    model = pin.buildModelFromXML(urdf_text)
    data = model.createData()
    rng = np.random.default_rng(0)
    names = hand.joint_names
    link_names = hand.link_names
    root = next(
        i
        for i, n in enumerate(link_names)
        if model.frames[model.getFrameId(n, pin.FrameType.BODY)].parentJoint == 0
        and np.allclose(model.frames[model.getFrameId(n, pin.FrameType.BODY)].placement.homogeneous, np.eye(4))
    )
    worst = 0.0
    for _ in range(configs):
        q = random_q(hand, rng)
        poses = hand.link_poses(q)
        rel = np.linalg.inv(poses[root]) @ poses
        qp = pin.neutral(model)
        # Actuated joints by name, then every other joint (mimics, unactuated) from dexwm's own values:
        # read them back from the relative pose of their child link is not possible, so mimics are set
        # by their rule, read from the URDF through pinocchio's joint list.
        values = dict(zip(names, q))
        for jid in range(1, model.njoints):
            jname = model.names[jid]
            if jname in values:
                qp[model.joints[jid].idx_q] = values[jname]
        for mimic, (src, mult, off) in mimics(urdf_text).items():
            qp[model.joints[model.getJointId(mimic)].idx_q] = mult * values[src] + off
        pin.forwardKinematics(model, data, qp)
        pin.updateFramePlacements(model, data)
        for i, n in enumerate(link_names):
            fid = model.getFrameId(n, pin.FrameType.BODY)
            worst = max(worst, float(np.abs(data.oMf[fid].translation - rel[i, :3, 3]).max()))
    return worst


def mimics(urdf_text: str) -> dict[str, tuple[str, float, float]]:
    import xml.etree.ElementTree as ET

    out = {}
    for j in ET.fromstring(urdf_text).iter("joint"):
        m = j.find("mimic")
        if m is not None:
            out[j.get("name")] = (m.get("joint"), float(m.get("multiplier", 1)), float(m.get("offset", 0)))
    return out


@pytest.mark.parametrize("name", dexwm_py.builtin_hands())
def test_builtin_fk_matches_pinocchio(name: str) -> None:
    hand = dexwm_py.Hand.builtin(name)
    assert compare_with_pinocchio(hand, hand.urdf) < 1e-6


@pytest.mark.parametrize("rel", VENDOR)
def test_vendor_fk_matches_pinocchio(rel: str) -> None:
    if not SHARED.is_dir():
        pytest.skip("../shared/hands is absent")
    path = SHARED / rel
    hand = dexwm_py.Hand.from_urdf(path)
    assert compare_with_pinocchio(hand, path.read_text(), configs=30) < 1e-6


def test_particles_actions_and_batches() -> None:
    hand = dexwm_py.Hand.builtin("xhand")
    ps = hand.sample_particles()
    assert len(ps) == 200 and ps.links.dtype == np.int64 and ps.local_points.shape == (200, 3)
    q = hand.rest_q()
    x = hand.particles(ps, q)
    assert x.shape == (200, 3) and x.dtype == np.float32
    u = np.zeros(hand.dof)
    u[hand.joint_names.index("mount_z")] = -0.01
    a = hand.particle_action(ps, q, u)
    np.testing.assert_allclose(a, np.tile([0, 0, -0.01], (200, 1)), atol=1e-7)
    qs = np.stack([random_q(hand, np.random.default_rng(s)) for s in range(8)])
    batch = hand.particles(ps, qs)
    assert batch.shape == (8, 200, 3)
    np.testing.assert_array_equal(batch[3], hand.particles(ps, qs[3]))
    np.testing.assert_array_equal(
        hand.particles(ps, qs[3].astype(np.float32)), hand.particles(ps, qs[3].astype(np.float32).astype(np.float64))
    )
    poses = hand.link_poses(q)
    assert poses.shape == (len(hand.link_names), 4, 4)


def test_bad_inputs_raise_named_errors(tmp_path: Path) -> None:
    hand = dexwm_py.Hand.builtin("leap")
    ps = hand.sample_particles(50)
    with pytest.raises(ValueError, match=r"q: expected shape \(20,\) or \(B, 20\), got \[3\]"):
        hand.particles(ps, np.zeros(3))
    q = hand.rest_q()
    q[5] = np.nan
    with pytest.raises(dexwm_py.KinematicsError, match=r"q\[5\] \(joint 1\) is not finite"):
        hand.particles(ps, q)
    with pytest.raises(dexwm_py.KinematicsError, match="unknown hand 'robotiq'|unknown hand \"robotiq\""):
        dexwm_py.Hand.builtin("robotiq")
    with pytest.raises(FileNotFoundError, match="missing.urdf"):
        dexwm_py.Hand.from_urdf(tmp_path / "missing.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text(
        '<robot name="r"><link name="a"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint></robot>'
    )
    with pytest.raises(dexwm_py.KinematicsError, match='bad.urdf: joint "j": child link "b" does not exist'):
        dexwm_py.Hand.from_urdf(bad)


def test_fps_agrees_with_fpsample() -> None:
    import fpsample

    rng = np.random.default_rng(3)
    pts = rng.random((2000, 3)).astype(np.float32)
    ours = dexwm_py.farthest_point_sampling(pts, 100, start=0)
    theirs = fpsample.fps_sampling(pts, 100, start_idx=0)
    np.testing.assert_array_equal(np.sort(ours), np.sort(theirs))


def test_builtin_hand_files_are_what_generate_py_writes() -> None:
    """The committed URDFs and specs come from generate.py and measured.py, never edited by hand."""
    script = ROOT / "crates" / "dexwm-kin" / "hands" / "generate.py"
    done = subprocess.run([sys.executable, str(script), "--check"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
