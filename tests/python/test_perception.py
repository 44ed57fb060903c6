"""dexwm_py.perceive on depth frames written from Python (a sphere on the table
seen by three cameras), against the geometry the frames were made from."""

from __future__ import annotations

import json
from pathlib import Path

import dexwm_py
import numpy as np
import pytest

R = 0.03  # sphere radius; it rests on the table at the origin


def camera(name: str, eye: np.ndarray, w: int = 128, h: int = 96, f: float = 120.0) -> dict:
    z = np.array([0.0, 0.0, 0.02]) - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, eye
    return {
        "name": name,
        "width": w,
        "height": h,
        "fx": f,
        "fy": f,
        "cx": (w - 1) / 2,
        "cy": (h - 1) / 2,
        "depth_scale": 0.0001,
        "world_from_camera": m.tolist(),
    }


def render(cam: dict) -> np.ndarray:
    """Depth along the optical axis per pixel, each pixel's ray as librealsense's
    `rs2_deproject_pixel_to_point` gives it (pixel centres at whole numbers)."""
    m = np.array(cam["world_from_camera"])
    u, v = np.meshgrid(np.arange(cam["width"], dtype=float), np.arange(cam["height"], dtype=float))
    d_cam = np.stack([(u - cam["cx"]) / cam["fx"], (v - cam["cy"]) / cam["fy"], np.ones_like(u)], -1)
    d = d_cam @ m[:3, :3].T
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    o = m[:3, 3]
    oc = o - [0.0, 0.0, R]
    b = d @ oc
    disc = b**2 - (oc @ oc - R**2)
    t_sphere = np.where(disc >= 0, -b - np.sqrt(np.maximum(disc, 0)), np.inf)
    t_table = np.where(d[..., 2] < 0, -o[2] / np.minimum(d[..., 2], -1e-12), np.inf)
    t = np.minimum(t_sphere, t_table)
    z = t * (d @ m[:3, 2])
    return np.where(np.isfinite(z), np.round(z / cam["depth_scale"]), 0).astype(np.uint16)


def write_png16(path: Path, depth: np.ndarray) -> None:
    from PIL import Image

    Image.fromarray(depth.astype(np.uint16)).save(path)  # uint16 gives a 16-bit grayscale PNG


@pytest.fixture
def rig(tmp_path: Path) -> tuple[Path, Path]:
    cams = [camera(f"c{i}", np.array([0.3 * np.cos(2.1 * i), 0.3 * np.sin(2.1 * i), 0.2])) for i in range(3)]
    (tmp_path / "cams.json").write_text(json.dumps(cams))
    for c in cams:
        write_png16(tmp_path / f"{c['name']}.png", render(c))
    return tmp_path / "cams.json", tmp_path


def test_perceived_particles_lie_on_the_sphere_and_the_report_names_each_camera(
    rig: tuple[Path, Path], tmp_path: Path
) -> None:
    cams, frames = rig
    dump = tmp_path / "stages"
    dump.mkdir()
    particles, report = dexwm_py.perceive(cams, frames, 200, dump=dump)
    assert particles.shape == (200, 3) and particles.dtype == np.float32
    r = np.linalg.norm(particles - [0.0, 0.0, R], axis=1)
    assert np.abs(r - R).max() < 1e-3
    # Read in another pixel convention (centres at u + 0.5) the same frames land about
    # 0.3 mm off the sphere; in the vendors' convention they lie on it.
    assert np.abs(r - R).mean() < 5e-5, f"mean distance from the sphere {np.abs(r - R).mean() * 1e3:.3f} mm"
    assert [c["camera"] for c in report["coverage"]] == ["c0", "c1", "c2"]
    assert report["stages"][0][0] == "back-projected"
    assert (dump / "4_particles.ply").exists()
    # Points near `exclude` (a hand) are masked: excluding the sphere's top leaves none there.
    top = np.array([[0.0, 0.0, 2 * R]], np.float32)
    masked, _ = dexwm_py.perceive(cams, frames, 200, exclude=top, config={"exclude_radius": 0.015})
    assert np.linalg.norm(masked - top, axis=1).min() >= 0.015


def test_perception_errors_name_the_file_and_field(rig: tuple[Path, Path], tmp_path: Path) -> None:
    cams, frames = rig
    with pytest.raises(ValueError, match="unknown field"):
        dexwm_py.perceive(cams, frames, config={"voxels": 1})
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps([{"name": "c0"}]))
    with pytest.raises(dexwm_py.DataError, match="bad.json.*missing field"):
        dexwm_py.perceive(bad, frames)
    with pytest.raises(FileNotFoundError):
        dexwm_py.perceive(tmp_path / "none.json", frames)
    with pytest.raises(dexwm_py.DataError, match="asked for"):
        dexwm_py.perceive(cams, frames, 100000)
