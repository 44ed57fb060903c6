//! MLS-MPM (moving least squares material point method, APIC transfers,
//! quadratic B-splines) for elastoplastic clay: corotated elasticity with
//! von Mises plasticity by return mapping in log (Hencky) strain, as in
//! PlasticineLab. Everything runs in a normalised cube [0, 1]³ so the
//! published parameters apply unchanged; [`UnitCube`](crate::UnitCube) maps it to metres.
//!
//! Determinism: every phase is either per particle or per node, except the
//! particle-to-grid scatter, which runs over a fixed partition of the
//! particles into blocks with private grids summed in block order, so the
//! result does not depend on the thread count.

use crate::error::{Result, check_positive, config_err};
use crate::svd3::{LANES, svd3_lanes};
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Clay material (normalised units: the domain is a unit cube).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Material {
    /// Young's modulus (PlasticineLab: 5e3).
    pub youngs_modulus: f64,
    /// Poisson's ratio (0.2).
    pub poisson_ratio: f64,
    /// Von Mises yield stress; `inf` makes the clay purely elastic (50: soft clay, 130–200: firm).
    pub yield_stress: f64,
    /// Density (1).
    pub density: f64,
}

impl Default for Material {
    fn default() -> Self {
        Self { youngs_modulus: 5e3, poisson_ratio: 0.2, yield_stress: 50.0, density: 1.0 }
    }
}

impl Material {
    /// Lamé parameters (μ, λ).
    pub fn lame(&self) -> (f64, f64) {
        let (e, nu) = (self.youngs_modulus, self.poisson_ratio);
        (e / (2.0 * (1.0 + nu)), e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)))
    }

    /// Speed of the fastest (P) wave, in domain units per second.
    pub fn wave_speed(&self) -> f64 {
        let (mu, lambda) = self.lame();
        ((lambda + 2.0 * mu) / self.density).sqrt()
    }
}

/// Grid and time stepping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Solver {
    /// Grid cells per axis of the unit domain.
    pub grid: usize,
    /// Substep (normalised seconds).
    pub dt: f64,
    /// Gravity (normalised units/s², along −z).
    pub gravity: f64,
    /// Cells at each face where the walls and the floor act.
    pub bound: usize,
    /// How the table holds the clay.
    pub floor: Floor,
    /// Coulomb friction of a [`Floor::Slip`] table.
    pub floor_friction: f64,
    /// Particle blocks of the parallel scatter (fixed, so results do not depend on threads).
    pub scatter_blocks: usize,
}

impl Default for Solver {
    fn default() -> Self {
        Self {
            grid: 64,
            dt: 1e-4,
            gravity: 30.0,
            bound: 3,
            floor: Floor::Glued,
            floor_friction: 1.5,
            scatter_blocks: 8,
        }
    }
}

/// The table's contact with the clay.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Floor {
    /// Plasticine sticks to its board: the grid nodes of the table's layer (the boundary cells and
    /// the layer the clay rests on) are held still, so clay touching the table neither slides nor
    /// lifts. Without it, a fast pinch sweeps the clay off the table (README, Plasticine Reshaping).
    Glued,
    /// Clay slides with Coulomb friction `floor_friction` and lifts freely (PlasticineLab's floor).
    Slip,
}

impl Solver {
    /// Refuses grids, steps and materials that cannot be stable.
    pub fn check(&self, material: &Material) -> Result<()> {
        check_positive("solver.dt", self.dt)?;
        check_positive("material.youngs_modulus", material.youngs_modulus)?;
        check_positive("material.density", material.density)?;
        if !(material.poisson_ratio > -1.0 && material.poisson_ratio < 0.5) {
            return Err(config_err(
                "material.poisson_ratio",
                format!("must be in (-1, 0.5), got {}", material.poisson_ratio),
            ));
        }
        if material.yield_stress.is_nan() || material.yield_stress <= 0.0 {
            return Err(config_err(
                "material.yield_stress",
                format!("must be positive (or inf), got {}", material.yield_stress),
            ));
        }
        if !(8..=256).contains(&self.grid) || self.bound < 2 || 2 * self.bound + 4 >= self.grid {
            return Err(config_err(
                "solver.grid",
                format!("{} cells with a {}-cell boundary is not a usable grid", self.grid, self.bound),
            ));
        }
        if self.scatter_blocks == 0 {
            return Err(config_err("solver.scatter_blocks", "must be at least 1"));
        }
        // Elastic waves must not cross a cell per substep (CFL); keep a margin of 2.
        let dx = 1.0 / self.grid as f64;
        let cfl = material.wave_speed() * self.dt / dx;
        if cfl > 0.5 {
            return Err(config_err(
                "solver.dt",
                format!(
                    "unstable: the elastic wave speed {:.1} units/s crosses {cfl:.2} cells per substep (at most 0.5); use dt <= {:.2e}",
                    material.wave_speed(),
                    0.5 * dx / material.wave_speed()
                ),
            ));
        }
        Ok(())
    }

    /// Cell size.
    pub fn dx(&self) -> f64 {
        1.0 / self.grid as f64
    }
}

/// Something the grid must not let clay into: signed distance and velocity at a point.
pub trait Collider: Sync {
    /// Axis-aligned bounds `(lo, hi)` of what may touch the clay this substep (normalised units).
    fn bounds(&self) -> Option<([f32; 3], [f32; 3])>;
    /// Signed distance (negative inside), outward unit normal and velocity at `p`, or `None`
    /// when `p` is farther than `band` from the surface.
    fn query(&self, p: Vector3<f32>, band: f32) -> Option<(f32, Vector3<f32>, Vector3<f32>)>;
    /// Coulomb friction with the clay.
    fn friction(&self) -> f32;
}

/// The clay: particles and their state.
#[derive(Debug, Clone, PartialEq)]
pub struct Clay {
    /// Positions (normalised).
    pub x: Vec<Vector3<f32>>,
    /// Velocities.
    pub v: Vec<Vector3<f32>>,
    /// APIC affine velocity matrices.
    pub c: Vec<Matrix3<f32>>,
    /// Elastic deformation gradients.
    pub f: Vec<Matrix3<f32>>,
    /// Mass of each particle.
    pub mass: f32,
    /// Initial volume of each particle.
    pub volume: f32,
}

impl Clay {
    /// A box of clay with `per_cell` particles per grid cell on a jittered lattice.
    pub fn block(
        lo: [f64; 3],
        hi: [f64; 3],
        solver: &Solver,
        material: &Material,
        per_axis: usize,
        rng: &mut impl rand::Rng,
    ) -> Self {
        use rand::RngExt;
        let spacing = solver.dx() / per_axis as f64;
        let n: Vec<usize> = (0..3).map(|k| ((hi[k] - lo[k]) / spacing).round().max(1.0) as usize).collect();
        let mut x = Vec::with_capacity(n[0] * n[1] * n[2]);
        for i in 0..n[0] {
            for j in 0..n[1] {
                for k in 0..n[2] {
                    let jitter = |rng: &mut dyn rand::Rng| (rng.random::<f64>() - 0.5) * 0.5 * spacing;
                    x.push(Vector3::new(
                        (lo[0] + (i as f64 + 0.5) * spacing + jitter(rng)) as f32,
                        (lo[1] + (j as f64 + 0.5) * spacing + jitter(rng)) as f32,
                        (lo[2] + (k as f64 + 0.5) * spacing + jitter(rng)) as f32,
                    ));
                }
            }
        }
        let volume = spacing.powi(3) as f32;
        let count = x.len();
        Self {
            x,
            v: vec![Vector3::zeros(); count],
            c: vec![Matrix3::zeros(); count],
            f: vec![Matrix3::identity(); count],
            mass: volume * material.density as f32,
            volume,
        }
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}

/// `x.floor() as i32` without a call to libm's `floorf` (x86-64 has no rounding
/// instruction before SSE4.1, and the stencil takes three per particle per transfer).
#[inline(always)]
fn floor_i32(x: f32) -> i32 {
    let t = x as i32;
    t - i32::from((t as f32) > x)
}

/// Quadratic B-spline weights and the base node of a particle.
#[inline]
fn stencil(x: &Vector3<f32>, inv_dx: f32) -> ([i32; 3], [[f32; 3]; 3], Vector3<f32>) {
    let g = x * inv_dx;
    let base = [floor_i32(g.x - 0.5), floor_i32(g.y - 0.5), floor_i32(g.z - 0.5)];
    let fx = Vector3::new(g.x - base[0] as f32, g.y - base[1] as f32, g.z - base[2] as f32);
    let mut w = [[0.0f32; 3]; 3];
    for k in 0..3 {
        let f = fx[k];
        w[0][k] = 0.5 * (1.5 - f) * (1.5 - f);
        w[1][k] = 0.75 - (f - 1.0) * (f - 1.0);
        w[2][k] = 0.5 * (f - 0.5) * (f - 0.5);
    }
    (base, w, fx)
}

/// The background grid and the scratch buffers of one simulation.
#[derive(Clone)]
pub struct Mpm {
    /// Solver parameters.
    pub solver: Solver,
    /// Material.
    pub material: Material,
    n: usize,
    /// Per particle: the stress term of the scatter (computed in parallel).
    affine: Vec<Matrix3<f32>>,
    /// Private grids of the scatter blocks, over the particle bounding box.
    block_mass: Vec<Vec<f32>>,
    block_mom: Vec<Vec<Vector3<f32>>>,
    /// Per node of the bounding box: mass and velocity after the grid update.
    grid: Vec<(f32, Vector3<f32>)>,
    grid_mass: f64,
}

impl Mpm {
    /// A solver after checking its stability.
    pub fn new(solver: Solver, material: Material) -> Result<Self> {
        solver.check(&material)?;
        Ok(Self {
            n: solver.grid,
            affine: Vec::new(),
            block_mass: Vec::new(),
            block_mom: Vec::new(),
            grid: Vec::new(),
            grid_mass: 0.0,
            solver,
            material,
        })
    }

    /// Total mass the last substep scattered to the grid (equals the clay's mass).
    pub fn grid_mass(&self) -> f64 {
        self.grid_mass
    }

    /// Advances the clay by one substep with `colliders` (positioned for this substep).
    pub fn substep<C: Collider>(&mut self, clay: &mut Clay, colliders: &[C]) {
        let dt = self.solver.dt as f32;
        let inv_dx = self.n as f32;
        let dx = 1.0 / inv_dx;
        let (mu, lambda) = self.material.lame();
        let (mu, lambda) = (mu as f32, lambda as f32);
        let yield_stress = self.material.yield_stress as f32;
        let p_vol = clay.volume;
        let p_mass = clay.mass;

        // 1. Deformation update, plasticity and stress, per particle, in groups of
        //    `LANES` whose SVDs are taken together (the tail is padded with identities).
        self.affine.resize(clay.len(), Matrix3::zeros());
        let scale = -dt * p_vol * 4.0 * inv_dx * inv_dx;
        clay.f.par_chunks_mut(LANES).zip(clay.c.par_chunks(LANES)).zip(self.affine.par_chunks_mut(LANES)).for_each(
            |((f, c), a)| {
                let mut trial = [Matrix3::identity(); LANES];
                for ((t, f), c) in trial.iter_mut().zip(f.iter()).zip(c) {
                    *t = (Matrix3::identity() + *c * dt) * *f;
                }
                // U and V are rotations; an inverted element carries a negative last singular value.
                let svd = svd3_lanes(&trial);
                for (l, ((f, c), a)) in f.iter_mut().zip(c).zip(a.iter_mut()).enumerate() {
                    let (u, v_t) = (svd.u[l], svd.v[l].transpose());
                    let mut sig = svd.sigma[l].map(|s| s.max(0.05));
                    if yield_stress.is_finite() {
                        let eps = sig.map(f32::ln);
                        let hat = eps - Vector3::repeat(eps.sum() / 3.0);
                        let norm = hat.norm() + 1e-8;
                        let gamma = norm - yield_stress / (2.0 * mu);
                        if gamma > 0.0 {
                            sig = (eps - hat * (gamma / norm)).map(f32::exp);
                        }
                    }
                    let new_f = u * Matrix3::from_diagonal(&sig) * v_t;
                    let r = u * v_t;
                    let j = sig.x * sig.y * sig.z;
                    let stress =
                        (new_f - r) * new_f.transpose() * (2.0 * mu) + Matrix3::identity() * (lambda * j * (j - 1.0));
                    *f = new_f;
                    *a = stress * scale + c * p_mass;
                }
            },
        );

        // 2. Scatter to the grid over the particles' bounding box, in fixed blocks.
        let (mut lo, mut hi) = ([i32::MAX; 3], [i32::MIN; 3]);
        for x in &clay.x {
            for k in 0..3 {
                let b = floor_i32(x[k] * inv_dx - 0.5);
                lo[k] = lo[k].min(b);
                hi[k] = hi[k].max(b + 2);
            }
        }
        if clay.is_empty() {
            return;
        }
        let ext = [hi[0] - lo[0] + 1, hi[1] - lo[1] + 1, hi[2] - lo[2] + 1];
        let local = (ext[0] * ext[1] * ext[2]) as usize;
        let blocks = self.solver.scatter_blocks.min(clay.len());
        self.block_mass.resize_with(blocks, Vec::new);
        self.block_mom.resize_with(blocks, Vec::new);
        let per = clay.len().div_ceil(blocks);
        let (x, v, affine) = (&clay.x, &clay.v, &self.affine);
        self.block_mass.par_iter_mut().zip(self.block_mom.par_iter_mut()).enumerate().for_each(|(b, (bm, bp))| {
            bm.clear();
            bm.resize(local, 0.0);
            bp.clear();
            bp.resize(local, Vector3::zeros());
            for p in b * per..((b + 1) * per).min(x.len()) {
                let (base, w, fx) = stencil(&x[p], inv_dx);
                // APIC momentum at node (i, j, k): m v + A (x_node − x_p), with x_node − x_p =
                // ((i, j, k) − fx) dx; it is affine in (i, j, k), so it is built by adding A's columns.
                let col = |a: usize| affine[p].column(a) * dx;
                let (a0, a1, a2) = (col(0), col(1), col(2));
                let q0 = v[p] * p_mass - (a0 * fx.x + a1 * fx.y + a2 * fx.z);
                for i in 0..3 {
                    let qi = q0 + a0 * i as f32;
                    for j in 0..3 {
                        let qij = qi + a1 * j as f32;
                        let wij = w[i][0] * w[j][1];
                        let row = (((base[0] + i as i32 - lo[0]) * ext[1] + base[1] + j as i32 - lo[1]) * ext[2]
                            + base[2]
                            - lo[2]) as usize;
                        for k in 0..3 {
                            let weight = wij * w[k][2];
                            bm[row + k] += weight * p_mass;
                            bp[row + k] += (qij + a2 * k as f32) * weight;
                        }
                    }
                }
            }
        });
        // Sum the blocks in block order into the grid, then update velocities per node.
        let n = self.n as i32;
        let gravity = self.solver.gravity as f32;
        let bound = self.solver.bound as i32;
        let (floor, floor_mu) = (self.solver.floor, self.solver.floor_friction as f32);
        let band = 0.5 * dx;
        let (block_mass, block_mom) = (&self.block_mass, &self.block_mom);
        let row_len = (ext[1] * ext[2]) as usize;
        self.grid.clear();
        self.grid.resize(local, (0.0, Vector3::zeros()));
        self.grid.par_chunks_mut(row_len).enumerate().for_each(|(gi, row)| {
            let gi = gi as i32;
            for gj in 0..ext[1] {
                for gk in 0..ext[2] {
                    let idx = ((gi * ext[1] + gj) * ext[2] + gk) as usize;
                    let mut m = 0.0f32;
                    let mut p = Vector3::zeros();
                    for b in 0..blocks {
                        m += block_mass[b][idx];
                        p += block_mom[b][idx];
                    }
                    if m <= 0.0 {
                        continue;
                    }
                    let mut vel = p / m;
                    vel.z -= dt * gravity;
                    let (i, j, k) = (gi + lo[0], gj + lo[1], gk + lo[2]);
                    let pos = Vector3::new(i as f32, j as f32, k as f32) * dx;
                    for c in colliders {
                        // Only nodes within the collider's bounds (inflated by two cells) are tested.
                        let Some((clo, chi)) = c.bounds() else { continue };
                        if (0..3).any(|a| pos[a] < clo[a] - 2.0 * dx || pos[a] > chi[a] + 2.0 * dx) {
                            continue;
                        }
                        if let Some((d, normal, vc)) = c.query(pos, band)
                            && d < band
                        {
                            vel = collide(vel, vc, normal, c.friction());
                        }
                    }
                    // Floor (table): glued, or Coulomb friction; walls free-slip.
                    match floor {
                        Floor::Glued if k <= bound => vel = Vector3::zeros(),
                        Floor::Slip if k < bound && vel.z < 0.0 => {
                            vel = collide(vel, Vector3::zeros(), Vector3::z(), floor_mu)
                        }
                        _ => {}
                    }
                    if k > n - bound && vel.z > 0.0 {
                        vel.z = 0.0;
                    }
                    for a in 0..2 {
                        let g = [i, j][a];
                        if (g < bound && vel[a] < 0.0) || (g > n - bound && vel[a] > 0.0) {
                            vel[a] = 0.0;
                        }
                    }
                    row[(gj * ext[2] + gk) as usize] = (m, vel);
                }
            }
        });
        self.grid_mass = self.grid.iter().map(|(m, _)| *m as f64).sum();

        // 3. Gather back to the particles (velocity, affine matrix, position).
        let grid = &self.grid;
        let hi_clamp = 1.0 - bound as f32 * dx;
        let lo_clamp = bound as f32 * dx;
        clay.x.par_iter_mut().zip(clay.v.par_iter_mut()).zip(clay.c.par_iter_mut()).for_each(|((x, v), c)| {
            let (base, w, fx) = stencil(x, inv_dx);
            // v = Σ w g and C = 4/dx Σ w g ((i, j, k) − fx)ᵀ = 4/dx (Σ w g (i, j, k)ᵀ − v fxᵀ): the
            // sums over k, then j, then i, each weighted by its own index.
            let mut nv = Vector3::zeros();
            let mut moment = [Vector3::zeros(); 3];
            for i in 0..3 {
                let (mut si, mut sj, mut sk) = (Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
                for j in 0..3 {
                    let row = (((base[0] + i as i32 - lo[0]) * ext[1] + base[1] + j as i32 - lo[1]) * ext[2] + base[2]
                        - lo[2]) as usize;
                    let (g0, g1, g2) = (grid[row].1 * w[0][2], grid[row + 1].1 * w[1][2], grid[row + 2].1 * w[2][2]);
                    let sum = g0 + g1 + g2;
                    si += sum * w[j][1];
                    sj += sum * (w[j][1] * j as f32);
                    sk += (g1 + g2 * 2.0) * w[j][1];
                }
                nv += si * w[i][0];
                moment[0] += si * (w[i][0] * i as f32);
                moment[1] += sj * w[i][0];
                moment[2] += sk * w[i][0];
            }
            let nc = (Matrix3::from_columns(&moment) - nv * fx.transpose()) * (4.0 * inv_dx);
            *v = nv;
            *c = nc;
            *x += nv * dt;
            for a in 0..3 {
                x[a] = x[a].clamp(lo_clamp, hi_clamp);
            }
        });
    }
}

/// A rigid ball moving at a constant velocity: the simplest scripted collider,
/// for checking the solver against other MPM codes (`benches/taichi_mpm.py`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sphere {
    /// Centre (normalised units); [`Sphere::advance`] moves it.
    pub centre: [f32; 3],
    /// Radius.
    pub radius: f32,
    /// Velocity (normalised units per second).
    pub velocity: [f32; 3],
    /// Coulomb friction with the clay.
    pub friction: f32,
}

impl Sphere {
    /// Moves the centre by `dt` of its velocity.
    pub fn advance(&mut self, dt: f32) {
        for (c, v) in self.centre.iter_mut().zip(self.velocity) {
            *c += v * dt;
        }
    }
}

impl Collider for Sphere {
    fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        let r = self.radius;
        let c = self.centre;
        Some(([c[0] - r, c[1] - r, c[2] - r], [c[0] + r, c[1] + r, c[2] + r]))
    }

    fn query(&self, p: Vector3<f32>, band: f32) -> Option<(f32, Vector3<f32>, Vector3<f32>)> {
        let offset = p - Vector3::from(self.centre);
        let length = offset.norm();
        let d = length - self.radius;
        (d < band && length > 0.0).then(|| (d, offset / length, Vector3::from(self.velocity)))
    }

    fn friction(&self) -> f32 {
        self.friction
    }
}

/// Removes the velocity into a surface of normal `n` moving at `vc`, with Coulomb friction `mu`.
#[inline]
fn collide(v: Vector3<f32>, vc: Vector3<f32>, n: Vector3<f32>, mu: f32) -> Vector3<f32> {
    let rel = v - vc;
    let vn = rel.dot(&n);
    if vn >= 0.0 {
        return v;
    }
    let vt = rel - n * vn;
    let t = vt.norm();
    let rel = if t <= -mu * vn { Vector3::zeros() } else { vt * (1.0 + mu * vn / t) };
    rel + vc
}
