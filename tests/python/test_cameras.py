"""A rig of depth cameras (dexwm_py.cameras) writes frames and a cameras file
that dexwm_py.perceive reads: rendering cameras (the librealsense way, as in
test_perception) stand in for RealSense devices behind the same interface."""

from __future__ import annotations

import sys
from pathlib import Path

import dexwm_py
import numpy as np
import pytest
from dexwm_py.cameras import Intrinsics, Rig

# The sphere scene and its librealsense-convention renderer are test_perception's
# (pytest imports test files by path, so the folder is added for this import).
sys.path.insert(0, str(Path(__file__).parent))
from test_perception import R, camera, render  # noqa: E402


class RenderedCamera:
    """A DepthCamera that ray-casts the sphere on the table."""

    def __init__(self, spec: dict) -> None:
        self.name = spec["name"]
        self.spec = spec

    def intrinsics(self) -> Intrinsics:
        s = self.spec
        return Intrinsics(s["width"], s["height"], s["fx"], s["fy"], s["cx"], s["cy"], s["depth_scale"])

    def capture(self) -> np.ndarray:
        return render(self.spec)


def rig() -> Rig:
    specs = [camera(f"c{i}", np.array([0.3 * np.cos(2.1 * i), 0.3 * np.sin(2.1 * i), 0.2])) for i in range(3)]
    return Rig([(RenderedCamera(s), np.array(s["world_from_camera"])) for s in specs])


def test_a_captured_frame_is_perceived_as_the_scene(tmp_path: Path) -> None:
    r = rig()
    cams = r.write_cameras(tmp_path / "cams.json")
    frames = r.capture(tmp_path / "frame_0000")
    assert sorted(p.name for p in frames.iterdir()) == ["c0.png", "c1.png", "c2.png"]
    particles, report = dexwm_py.perceive(cams, frames, 200)
    dist = np.abs(np.linalg.norm(particles - [0.0, 0.0, R], axis=1) - R)
    assert dist.mean() < 5e-5 and dist.max() < 1e-3
    assert [c["camera"] for c in report["coverage"]] == ["c0", "c1", "c2"]


def test_bad_rigs_and_frames_are_refused() -> None:
    cam = rig().cameras[0][0]
    with pytest.raises(ValueError, match="names must differ"):
        Rig([(cam, np.eye(4)), (cam, np.eye(4))])
    with pytest.raises(ValueError, match="rigid"):
        Rig([(cam, np.diag([2.0, 1.0, 1.0, 1.0]))])

    class Wrong(RenderedCamera):
        def capture(self) -> np.ndarray:
            return np.zeros((3, 3), np.float32)

    with pytest.raises(ValueError, match="must be \\(96, 128\\) uint16"):
        Rig([(Wrong(camera("w", np.array([0.3, 0.0, 0.2]))), np.eye(4))]).capture(Path("/tmp/unused_frames"))
