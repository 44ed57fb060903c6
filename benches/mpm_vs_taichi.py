#!/usr/bin/env python3
"""dexwm's MLS-MPM against Taichi's CPU backend on the same scene, in one run.

The Rust benchmark (`cargo bench --bench mpm`) writes the block it simulates to
out/bench/mpm.json; this script builds the same block (same particle count,
positions, grid, dt and material: corotated elasticity, von Mises plasticity in
log strain, the glued or frictional table) in Taichi with 2 CPU threads, times 100 substeps,
and prints particle-substeps per second for both and the ratio.

    .venv/bin/python benches/mpm_vs_taichi.py        (needs: pip install taichi)
"""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def rust() -> tuple[dict, float]:
    subprocess.run(["cargo", "bench", "-p", "dexwm-benches", "--bench", "mpm", "--", "--noplot"], cwd=ROOT, check=True)
    spec = json.loads((ROOT / "out" / "bench" / "mpm.json").read_text())
    est = json.loads(
        (ROOT / "target" / "criterion" / "mpm" / "block_100_substeps" / "new" / "estimates.json").read_text()
    )
    return spec, spec["particles"] * 100 / (est["median"]["point_estimate"] * 1e-9)


def taichi(spec: dict, threads: int = 2) -> float:
    import taichi as ti

    ti.init(arch=ti.cpu, cpu_max_num_threads=threads, default_fp=ti.f32, log_level=ti.WARN)
    n = spec["particles"]
    sol, mat = spec["solver"], spec["material"]
    n_grid, dt, gravity, bound, floor_mu = sol["grid"], sol["dt"], sol["gravity"], sol["bound"], sol["floor_friction"]
    glued = sol["floor"] == "glued"
    dx, inv_dx = 1.0 / n_grid, float(n_grid)
    E, nu, yield_stress, rho = mat["youngs_modulus"], mat["poisson_ratio"], mat["yield_stress"], mat["density"]
    mu, la = E / (2 * (1 + nu)), E * nu / ((1 + nu) * (1 - 2 * nu))
    p_vol = spec["particle_volume"]
    p_mass = p_vol * rho

    x = ti.Vector.field(3, ti.f32, n)
    v = ti.Vector.field(3, ti.f32, n)
    C = ti.Matrix.field(3, 3, ti.f32, n)
    F = ti.Matrix.field(3, 3, ti.f32, n)
    grid_v = ti.Vector.field(3, ti.f32, (n_grid + 1,) * 3)
    grid_m = ti.field(ti.f32, (n_grid + 1,) * 3)

    rng = np.random.default_rng(0)
    lo, hi = np.array(spec["lo"]), np.array(spec["hi"])
    x.from_numpy((lo + rng.random((n, 3)) * (hi - lo)).astype(np.float32))
    F.from_numpy(np.tile(np.eye(3, dtype=np.float32), (n, 1, 1)))

    @ti.kernel
    def substep():
        for I in ti.grouped(grid_m):
            grid_v[I] = ti.Vector.zero(ti.f32, 3)
            grid_m[I] = 0.0
        for p in x:
            base = ti.cast(x[p] * inv_dx - 0.5, ti.i32)
            fx = x[p] * inv_dx - ti.cast(base, ti.f32)
            w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
            F[p] = (ti.Matrix.identity(ti.f32, 3) + dt * C[p]) @ F[p]
            U, sig, V = ti.svd(F[p])
            eps = ti.Vector([ti.log(ti.max(sig[i, i], 0.05)) for i in ti.static(range(3))])
            hat = eps - eps.sum() / 3.0
            norm = hat.norm() + 1e-8
            gamma = norm - yield_stress / (2.0 * mu)
            if gamma > 0.0:
                eps -= (gamma / norm) * hat
            s = ti.Matrix.zero(ti.f32, 3, 3)
            for i in ti.static(range(3)):
                s[i, i] = ti.exp(eps[i])
            F[p] = U @ s @ V.transpose()
            J = s[0, 0] * s[1, 1] * s[2, 2]
            stress = 2.0 * mu * (F[p] - U @ V.transpose()) @ F[p].transpose() + ti.Matrix.identity(
                ti.f32, 3
            ) * la * J * (J - 1.0)
            stress = (-dt * p_vol * 4.0 * inv_dx * inv_dx) * stress
            affine = stress + p_mass * C[p]
            for i, j, k in ti.static(ti.ndrange(3, 3, 3)):
                offset = ti.Vector([i, j, k])
                dpos = (ti.cast(offset, ti.f32) - fx) * dx
                weight = w[i][0] * w[j][1] * w[k][2]
                grid_v[base + offset] += weight * (p_mass * v[p] + affine @ dpos)
                grid_m[base + offset] += weight * p_mass
        for I in ti.grouped(grid_m):
            if grid_m[I] > 0:
                vel = grid_v[I] / grid_m[I]
                vel[2] -= dt * gravity
                if ti.static(glued):
                    if I[2] <= bound:
                        vel = ti.Vector.zero(ti.f32, 3)
                elif I[2] < bound and vel[2] < 0:
                    vn = vel[2]
                    vt = ti.Vector([vel[0], vel[1], 0.0])
                    t = vt.norm()
                    vel = ti.Vector.zero(ti.f32, 3) if t <= -floor_mu * vn else vt * (1.0 + floor_mu * vn / t)
                if I[2] > n_grid - bound and vel[2] > 0:
                    vel[2] = 0.0
                for a in ti.static(range(2)):
                    if (I[a] < bound and vel[a] < 0) or (I[a] > n_grid - bound and vel[a] > 0):
                        vel[a] = 0.0
                grid_v[I] = vel
        for p in x:
            base = ti.cast(x[p] * inv_dx - 0.5, ti.i32)
            fx = x[p] * inv_dx - ti.cast(base, ti.f32)
            w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
            new_v = ti.Vector.zero(ti.f32, 3)
            new_C = ti.Matrix.zero(ti.f32, 3, 3)
            for i, j, k in ti.static(ti.ndrange(3, 3, 3)):
                dpos = ti.Vector([i, j, k]).cast(ti.f32) - fx
                g_v = grid_v[base + ti.Vector([i, j, k])]
                weight = w[i][0] * w[j][1] * w[k][2]
                new_v += weight * g_v
                new_C += 4.0 * inv_dx * weight * g_v.outer_product(dpos)
            v[p], C[p] = new_v, new_C
            x[p] = ti.math.clamp(x[p] + dt * new_v, bound * dx, 1.0 - bound * dx)

    for _ in range(20):  # compile and warm up
        substep()
    ti.sync()
    best = float("inf")
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(100):
            substep()
        ti.sync()
        best = min(best, time.perf_counter() - t)
    assert np.isfinite(x.to_numpy()).all()
    return n * 100 / best


def main() -> None:
    spec, ours = rust()
    peer = taichi(spec)
    print()
    print(
        f"MLS-MPM, {spec['particles']} particles, {spec['solver']['grid']}^3 grid, dt {spec['solver']['dt']}, 2 threads"
    )
    print(f"  dexwm:  {ours / 1e6:6.2f} M particle-substeps/s")
    print(f"  Taichi: {peer / 1e6:6.2f} M particle-substeps/s (CPU backend)")
    print(f"  ratio:  {ours / peer:6.2f}x")


if __name__ == "__main__":
    main()
