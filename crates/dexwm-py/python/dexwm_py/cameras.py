"""Depth cameras for deployment: a rig that captures one frame of every
camera into the folder layout `dexwm perceive` (and `dexwm_py.perceive`)
reads, a 16-bit depth PNG `<name>.png` per camera, and writes the cameras
file with each camera's intrinsics, depth scale and pose.

`DepthCamera` is what a rig needs of a camera. `RealSenseCamera` is an Intel
RealSense through the vendor's `pyrealsense2` (`pip install pyrealsense2`),
its intrinsics as the SDK reports them: librealsense's pixel convention
(centres at whole numbers) and depth along the optical axis are perception's
own (docs/perception.md), so nothing is converted. Tests use any other
`DepthCamera`, such as a renderer.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from dexwm_py._dexwm import write_depth_png


@dataclass(frozen=True)
class Intrinsics:
    """A depth stream's pinhole intrinsics (pixels) and metres per depth unit."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    depth_scale: float


class DepthCamera(Protocol):
    """What a rig needs of a depth camera."""

    name: str

    def intrinsics(self) -> Intrinsics:
        """The depth stream's intrinsics."""
        ...

    def capture(self) -> np.ndarray:
        """One depth frame: `(height, width)` uint16 in `depth_scale` units, 0 where there is no reading."""
        ...


class RealSenseCamera:
    """An Intel RealSense depth camera through `pyrealsense2`."""

    def __init__(
        self, serial: str, name: str | None = None, width: int = 640, height: int = 480, fps: int = 30
    ) -> None:
        try:
            import pyrealsense2 as rs  # type: ignore[import-not-found]
        except ImportError as e:
            raise ImportError("RealSenseCamera needs Intel's SDK: pip install pyrealsense2") from e
        self.name = name or f"rs_{serial}"
        self._pipeline: Any = rs.pipeline()
        config = rs.config()
        config.enable_device(serial)
        config.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
        profile = self._pipeline.start(config)
        scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
        k = profile.get_stream(rs.stream.depth).as_video_stream_profile().get_intrinsics()
        self._intrinsics = Intrinsics(int(k.width), int(k.height), k.fx, k.fy, k.ppx, k.ppy, scale)

    def intrinsics(self) -> Intrinsics:
        return self._intrinsics

    def capture(self) -> np.ndarray:
        frames = self._pipeline.wait_for_frames()
        depth: np.ndarray = np.asanyarray(frames.get_depth_frame().get_data()).astype(np.uint16, copy=True)
        return depth

    def close(self) -> None:
        self._pipeline.stop()


class Rig:
    """Calibrated depth cameras: each with its `world_from_camera` pose (4 × 4, the table frame)."""

    def __init__(self, cameras: Sequence[tuple[DepthCamera, np.ndarray]]) -> None:
        names = [c.name for c, _ in cameras]
        if len(set(names)) != len(names):
            raise ValueError(f"Rig: camera names must differ, got {names}")
        for camera, pose in cameras:
            m = np.asarray(pose, dtype=float)
            rigid = (
                m.shape == (4, 4)
                and np.allclose(m[3], [0, 0, 0, 1])
                and np.allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-6)
            )
            if not rigid:
                raise ValueError(f"Rig: camera {camera.name!r}: world_from_camera must be a rigid 4 x 4 transform")
        self.cameras = [(c, np.asarray(p, dtype=float)) for c, p in cameras]

    def cameras_json(self) -> list[dict[str, Any]]:
        """The cameras file's contents (what `dexwm perceive --cameras` reads)."""
        out = []
        for camera, pose in self.cameras:
            k = camera.intrinsics()
            out.append(
                {
                    "name": camera.name,
                    "width": k.width,
                    "height": k.height,
                    "fx": k.fx,
                    "fy": k.fy,
                    "cx": k.cx,
                    "cy": k.cy,
                    "depth_scale": k.depth_scale,
                    "world_from_camera": pose.tolist(),
                }
            )
        return out

    def write_cameras(self, path: str | Path) -> Path:
        """Writes the cameras file."""
        path = Path(path)
        path.write_text(json.dumps(self.cameras_json(), indent=2))
        return path

    def capture(self, folder: str | Path) -> Path:
        """Captures one frame of every camera into `folder` (`<name>.png`, 16-bit); returns the folder."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        for camera, _ in self.cameras:
            k = camera.intrinsics()
            depth = np.asarray(camera.capture())
            if depth.shape != (k.height, k.width) or depth.dtype != np.uint16:
                raise ValueError(
                    f"camera {camera.name!r}: a frame must be ({k.height}, {k.width}) uint16, "
                    f"got {depth.shape} {depth.dtype}"
                )
            write_depth_png(folder / f"{camera.name}.png", depth)
        return folder
