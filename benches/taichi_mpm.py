"""dexwm's MLS-MPM step written again in Taichi, from the same equations: the
peer of the MPM benchmark (`benches/mpm_vs_taichi.py`) and the reference of
`tests/python/test_mpm_taichi.py`.

APIC transfers with quadratic B-splines, corotated elasticity, von Mises
plasticity by return mapping in log strain (singular values clamped at 0.05),
gravity, an optional rigid ball moving at a constant velocity (Coulomb
friction on the relative velocity at the grid nodes within half a cell of
it), the glued or Coulomb table, free-slip walls, positions clamped inside
the boundary cells. Parameters are the `[reshaping.solver]` and
`[reshaping.material]` tables of dexwm (dicts).
"""

from __future__ import annotations

from typing import Any

import numpy as np


class TaichiMpm:
    """One block of clay in Taichi's CPU backend: `substep()`, `positions()`."""

    def __init__(
        self,
        x: np.ndarray,
        solver: dict[str, Any],
        material: dict[str, Any],
        particle_volume: float,
        sphere: dict[str, Any] | None = None,
        threads: int = 2,
        f64: bool = False,
    ) -> None:
        import taichi as ti

        real = ti.f64 if f64 else ti.f32
        ti.init(arch=ti.cpu, cpu_max_num_threads=threads, default_fp=real, log_level=ti.WARN)
        n = len(x)
        n_grid, dt, gravity, bound = solver["grid"], solver["dt"], solver["gravity"], solver["bound"]
        floor_mu = solver["floor_friction"]
        glued = solver["floor"] == "glued"
        dx, inv_dx = 1.0 / n_grid, float(n_grid)
        e, nu, yield_stress, rho = (
            material["youngs_modulus"],
            material["poisson_ratio"],
            material["yield_stress"],
            material["density"],
        )
        mu, la = e / (2 * (1 + nu)), e * nu / ((1 + nu) * (1 - 2 * nu))
        plastic = bool(np.isfinite(yield_stress))
        yield_strain = yield_stress / (2.0 * mu) if plastic else 0.0
        p_mass = particle_volume * rho
        has_sphere = sphere is not None
        ball = sphere or {"centre": [0.0] * 3, "radius": 0.0, "velocity": [0.0] * 3, "friction": 0.0}
        radius, ball_mu = float(ball["radius"]), float(ball["friction"])
        self._ball_velocity = np.asarray(ball["velocity"], np.float64 if f64 else np.float32)
        self._dt = dt

        self.x = ti.Vector.field(3, real, n)
        v = ti.Vector.field(3, real, n)
        C = ti.Matrix.field(3, 3, real, n)
        F = ti.Matrix.field(3, 3, real, n)
        grid_v = ti.Vector.field(3, real, (n_grid + 1,) * 3)
        grid_m = ti.field(real, (n_grid + 1,) * 3)
        self.centre = ti.Vector.field(3, real, ())
        np_real = np.float64 if f64 else np.float32
        self.x.from_numpy(np.asarray(x, np_real))
        F.from_numpy(np.tile(np.eye(3, dtype=np_real), (n, 1, 1)))
        self.centre.from_numpy(np.asarray(ball["centre"], np_real))
        x_f = self.x
        centre = self.centre
        ball_v = ti.Vector(list(map(float, self._ball_velocity)))

        @ti.func
        def collide(vel, vc, normal, friction):  # type: ignore[no-untyped-def]
            rel = vel - vc
            vn = rel.dot(normal)
            out = vel
            if vn < 0.0:
                vt = rel - normal * vn
                t = vt.norm()
                rel = ti.Vector.zero(real, 3)
                if t > -friction * vn:
                    rel = vt * (1.0 + friction * vn / t)
                out = rel + vc
            return out

        @ti.kernel
        def substep():  # type: ignore[no-untyped-def]  # a Taichi kernel takes no return annotation
            for I in ti.grouped(grid_m):
                grid_v[I] = ti.Vector.zero(real, 3)
                grid_m[I] = 0.0
            for p in x_f:
                base = ti.cast(x_f[p] * inv_dx - 0.5, ti.i32)
                fx = x_f[p] * inv_dx - ti.cast(base, real)
                w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
                F[p] = (ti.Matrix.identity(real, 3) + dt * C[p]) @ F[p]
                U, sig, V = ti.svd(F[p])
                eps = ti.Vector([ti.log(ti.max(sig[i, i], 0.05)) for i in ti.static(range(3))])
                if ti.static(plastic):
                    hat = eps - eps.sum() / 3.0
                    norm = hat.norm() + 1e-8
                    gamma = norm - yield_strain
                    if gamma > 0.0:
                        eps -= (gamma / norm) * hat
                s = ti.Matrix.zero(real, 3, 3)
                for i in ti.static(range(3)):
                    s[i, i] = ti.exp(eps[i])
                F[p] = U @ s @ V.transpose()
                J = s[0, 0] * s[1, 1] * s[2, 2]
                stress = 2.0 * mu * (F[p] - U @ V.transpose()) @ F[p].transpose() + ti.Matrix.identity(
                    real, 3
                ) * la * J * (J - 1.0)
                stress = (-dt * particle_volume * 4.0 * inv_dx * inv_dx) * stress
                affine = stress + p_mass * C[p]
                for i, j, k in ti.static(ti.ndrange(3, 3, 3)):
                    offset = ti.Vector([i, j, k])
                    dpos = (ti.cast(offset, real) - fx) * dx
                    weight = w[i][0] * w[j][1] * w[k][2]
                    grid_v[base + offset] += weight * (p_mass * v[p] + affine @ dpos)
                    grid_m[base + offset] += weight * p_mass
            for I in ti.grouped(grid_m):
                if grid_m[I] > 0:
                    vel = grid_v[I] / grid_m[I]
                    vel[2] -= dt * gravity
                    if ti.static(has_sphere):
                        off = ti.cast(I, real) * dx - centre[None]
                        length = off.norm()
                        if length - radius < 0.5 * dx and length > 0.0:
                            vel = collide(vel, ball_v, off / length, ball_mu)
                    if ti.static(glued):
                        if I[2] <= bound:
                            vel = ti.Vector.zero(real, 3)
                    elif I[2] < bound and vel[2] < 0:
                        vel = collide(vel, ti.Vector.zero(real, 3), ti.Vector([0.0, 0.0, 1.0]), floor_mu)
                    if I[2] > n_grid - bound and vel[2] > 0:
                        vel[2] = 0.0
                    for a in ti.static(range(2)):
                        if (I[a] < bound and vel[a] < 0) or (I[a] > n_grid - bound and vel[a] > 0):
                            vel[a] = 0.0
                    grid_v[I] = vel
            for p in x_f:
                base = ti.cast(x_f[p] * inv_dx - 0.5, ti.i32)
                fx = x_f[p] * inv_dx - ti.cast(base, real)
                w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
                new_v = ti.Vector.zero(real, 3)
                new_C = ti.Matrix.zero(real, 3, 3)
                for i, j, k in ti.static(ti.ndrange(3, 3, 3)):
                    dpos = ti.Vector([i, j, k]).cast(real) - fx
                    g_v = grid_v[base + ti.Vector([i, j, k])]
                    weight = w[i][0] * w[j][1] * w[k][2]
                    new_v += weight * g_v
                    new_C += 4.0 * inv_dx * weight * g_v.outer_product(dpos)
                v[p], C[p] = new_v, new_C
                x_f[p] = ti.math.clamp(x_f[p] + dt * new_v, bound * dx, 1.0 - bound * dx)

        self._kernel = substep
        self._ti = ti

    def substep(self) -> None:
        """One substep; the ball then moves on by its velocity."""
        self._kernel()
        self.centre.from_numpy(self.centre.to_numpy() + self._dt * self._ball_velocity)

    def sync(self) -> None:
        self._ti.sync()

    def positions(self) -> np.ndarray:
        return np.asarray(self.x.to_numpy())
