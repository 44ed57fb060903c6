"""dexwm's MLS-MPM against the same step in Taichi (`benches/taichi_mpm.py`,
float64): a block of clay on the glued table under gravity, a rigid ball
pressed into its top or dragged across it, particle by particle after
hundreds of substeps."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import dexwm_py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SOLVER = {
    "grid": 64,
    "dt": 1e-4,
    "gravity": 30.0,
    "bound": 3,
    "floor": "glued",
    "floor_friction": 1.5,
    "scatter_blocks": 8,
}
MATERIAL = {"youngs_modulus": 5e3, "poisson_ratio": 0.2, "yield_stress": 50.0, "density": 1.0}


def taichi_mpm() -> ModuleType:
    pytest.importorskip("taichi", reason="taichi has no wheel for this Python; the MPM reference is skipped")
    spec = importlib.util.spec_from_file_location("taichi_mpm", ROOT / "benches" / "taichi_mpm.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["taichi_mpm"] = module
    spec.loader.exec_module(module)
    return module


def block(lo: list[float], hi: list[float], spacing: float, seed: int = 0) -> np.ndarray:
    """A jittered lattice filling the box, as `Clay::block` lays it out."""
    axes = [np.arange(a + spacing / 2, b, spacing) for a, b in zip(lo, hi)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    jitter = (np.random.default_rng(seed).random(grid.shape) - 0.5) * 0.5 * spacing
    return (grid + jitter).astype(np.float32)


# A ball of 3 cm in the 0.3 m scene: pressed straight down into the top at
# 0.3 m/s, or dragged across it at 0.3 m/s while sinking in.
PRESS = {"centre": [0.5, 0.5, 0.05], "velocity": [0.0, 0.0, -1.0]}
DRAG = {"centre": [0.44, 0.5, 0.045], "velocity": [1.0, 0.0, -0.25]}


@pytest.mark.parametrize("motion", [PRESS, DRAG], ids=["press", "drag"])
def test_the_mpm_step_matches_taichis_particle_by_particle(motion: dict[str, list[float]]) -> None:
    reference = taichi_mpm()
    dx = 1.0 / SOLVER["grid"]
    floor = SOLVER["bound"] * dx
    spacing = dx / 2
    top = floor + 0.1
    x0 = block([0.42, 0.42, floor], [0.58, 0.58, top], spacing)
    volume = spacing**3
    radius = 0.05
    centre = [motion["centre"][0], motion["centre"][1], top + radius + motion["centre"][2] - 0.05 + 0.5 * dx]
    sphere = {"centre": centre, "radius": radius, "velocity": motion["velocity"], "friction": 0.8}
    substeps = 400
    ours = dexwm_py.mpm_substeps(x0, substeps, particle_volume=volume, solver=SOLVER, material=MATERIAL, sphere=sphere)
    # Taichi in float64: dexwm's float32 step against a reference free of float32 rounding.
    sim = reference.TaichiMpm(x0, SOLVER, MATERIAL, volume, sphere=sphere, f64=True)
    for _ in range(substeps):
        sim.substep()
    theirs = sim.positions()
    moved = np.linalg.norm(theirs - x0, axis=1)
    gap = np.linalg.norm(ours - theirs, axis=1)
    print(f"{len(x0)} particles, {substeps} substeps: moved up to {moved.max():.2e}, apart up to {gap.max():.2e}")
    # The ball works the top by more than a cell.
    assert moved.max() > dx
    # Float32 sums in another order and another SVD: within a few thousandths of a cell.
    assert gap.max() < 3e-3 * dx, f"dexwm and Taichi part by {gap.max():.2e} (a cell is {dx:.2e})"


def test_the_mpm_entry_point_refuses_bad_input() -> None:
    x = np.full((4, 3), 0.5, np.float32)
    with pytest.raises(ValueError, match="unit cube"):
        dexwm_py.mpm_substeps(x + 1.0, 1, particle_volume=1e-6)
    with pytest.raises(ValueError, match="particle_volume"):
        dexwm_py.mpm_substeps(x, 1, particle_volume=0.0)
    with pytest.raises(ValueError, match="sphere"):
        dexwm_py.mpm_substeps(x, 1, particle_volume=1e-6, sphere={"radius": 1.0})
    with pytest.raises(Exception, match="dt"):
        dexwm_py.mpm_substeps(x, 1, particle_volume=1e-6, solver={"dt": 1.0})
    assert dexwm_py.mpm_substeps(x, 0, particle_volume=1e-6).shape == (4, 3)
