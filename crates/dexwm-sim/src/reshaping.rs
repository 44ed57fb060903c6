//! Plasticine Reshaping: a block of clay on the table, molded by a hand whose
//! links act on the MPM grid as moving colliders.

use crate::colliders::{TableGuard, link_colliders, to_pose};
use crate::error::{Result, SimError, check_positive, config_err};
use crate::mpm::{Clay, Collider, Material, Mpm, Solver};
use dexwm_kin::{Hand, ParticleSet, farthest_point_sampling};
use nalgebra::{Isometry3, Vector3};
use rand::SeedableRng;
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

/// Scene parameters of Plasticine Reshaping (metres unless noted). Recorded with the data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReshapingConfig {
    /// Edge of the simulated cube (m); the table is its floor, centred on the origin in x and y.
    pub domain_size: f64,
    /// Clay block edge lengths (m), resting on the table at the origin.
    pub block_size: [f64; 3],
    /// Particles per grid cell along each axis (2: 8 per cell).
    pub particles_per_axis: usize,
    /// MPM substeps per model step (at least; see `max_hand_speed`).
    pub substeps_per_step: usize,
    /// Fastest a hand surface moves (m/s of simulated time): a model step whose
    /// hand would move faster runs more substeps, so it lasts longer. Fast
    /// fingers throw clay; at about a real hand's speed the clay deforms
    /// quasi-statically and the result no longer depends on the speed
    /// (docs/simulation.md). `None` (`false` in a config file): every step
    /// runs `substeps_per_step`.
    #[serde(with = "crate::number_or_false")]
    pub max_hand_speed: Option<f64>,
    /// Recorded object particles (chosen by FPS at the first frame, then tracked).
    pub n_object: usize,
    /// Hand particles (`None`: the spec's reshaping count).
    pub n_hand: Option<usize>,
    /// Coulomb friction between the hand and the clay.
    pub hand_friction: f64,
    /// Clay material.
    pub material: Material,
    /// Grid and time stepping.
    pub solver: Solver,
    /// Seed of the particle lattice jitter.
    pub seed: u64,
}

impl Default for ReshapingConfig {
    fn default() -> Self {
        Self {
            domain_size: 0.3,
            block_size: [0.055, 0.055, 0.04],
            particles_per_axis: 2,
            substeps_per_step: 50,
            max_hand_speed: Some(DEFAULT_MAX_HAND_SPEED),
            n_object: 300,
            n_hand: None,
            hand_friction: 0.8,
            material: Material::default(),
            solver: Solver::default(),
            seed: 0,
        }
    }
}

/// The default [`ReshapingConfig::max_hand_speed`] (m/s): at half of it skills shape the clay within
/// 3 mm CD + EMD of the same (examples/skill_speed.rs), a quarter of the same-shape floor.
pub const DEFAULT_MAX_HAND_SPEED: f64 = 1.0;

/// The fastest a hand surface may move, in grid cells per substep.
pub const MAX_CELLS_PER_SUBSTEP: f64 = 0.5;

/// Height step of [`ReshapingScene::place_hand_above`] (m).
pub const PLACE_LIFT_STEP: f64 = 0.002;

/// The map between world metres and the unit simulation cube of the MPM.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnitCube {
    /// World position of the cube's corner (0, 0, 0).
    pub origin: Vector3<f64>,
    /// Edge length (m).
    pub size: f64,
}

impl UnitCube {
    /// World → unit cube.
    pub fn to_unit(&self, p: &Vector3<f64>) -> Vector3<f32> {
        ((p - self.origin) / self.size).cast::<f32>()
    }

    /// Unit cube → world.
    pub fn to_world(&self, p: &Vector3<f32>) -> Vector3<f64> {
        self.origin + p.cast::<f64>() * self.size
    }
}

/// One link moving from `from` to `to` during a substep, as an MPM collider.
struct LinkCollider<'a> {
    shapes: &'a [(Pose, SharedShape)],
    from: Isometry3<f64>,
    to: Isometry3<f64>,
    to_pose: Pose,
    cube: UnitCube,
    /// World seconds per substep cancel out: velocities are unit-cube lengths per substep time.
    dt: f64,
    friction: f32,
    bounds: Option<([f32; 3], [f32; 3])>,
}

impl<'a> LinkCollider<'a> {
    fn new(
        shapes: &'a [(Pose, SharedShape)],
        from: Isometry3<f64>,
        to: Isometry3<f64>,
        cube: UnitCube,
        dt: f64,
        friction: f32,
    ) -> Self {
        let target_pose = to_pose(&to);
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for iso in [&from, &to] {
            let pose = to_pose(iso);
            for (local, shape) in shapes {
                let aabb = shape.compute_aabb(&(pose * *local));
                for k in 0..3 {
                    let (a, b) = (aabb.mins[k] as f64, aabb.maxs[k] as f64);
                    let o = cube.origin[k];
                    lo[k] = lo[k].min(((a - o) / cube.size) as f32);
                    hi[k] = hi[k].max(((b - o) / cube.size) as f32);
                }
            }
        }
        let inside = (0..3).all(|k| hi[k] >= 0.0 && lo[k] <= 1.0);
        Self { shapes, from, to, to_pose: target_pose, cube, dt, friction, bounds: inside.then_some((lo, hi)) }
    }
}

impl Collider for LinkCollider<'_> {
    fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        self.bounds
    }

    fn query(&self, p: Vector3<f32>, band: f32) -> Option<(f32, Vector3<f32>, Vector3<f32>)> {
        let w = self.cube.to_world(&p);
        let pw = Vector::new(w.x as f32, w.y as f32, w.z as f32);
        let mut best: Option<(f32, Vector3<f32>)> = None;
        for (local, shape) in self.shapes {
            let proj = shape.project_point(&(self.to_pose * *local), pw, false);
            let delta = pw - proj.point;
            let dist = delta.length();
            let (d, n) = if proj.is_inside { (-dist, -delta) } else { (dist, delta) };
            let d_unit = d / self.cube.size as f32;
            if best.is_none_or(|(bd, _)| d_unit < bd) && dist > 1e-9 {
                best = Some((d_unit, Vector3::new(n.x, n.y, n.z) / dist));
            }
        }
        let (d, n) = best?;
        if d > band {
            return None;
        }
        // The velocity of the point carried by the link's rigid motion over the substep.
        let point = nalgebra::Point3::from(w);
        let before = self.from * self.to.inverse_transform_point(&point);
        let vc = ((point - before) / (self.cube.size * self.dt)).cast::<f32>();
        Some((d, n, vc))
    }

    fn friction(&self) -> f32 {
        self.friction
    }
}

/// A hand prepared for reshaping: its particles and link shapes.
pub struct ReshapingSetup {
    hand: Hand,
    config: ReshapingConfig,
    /// Recorded hand particles.
    pub hand_particles: ParticleSet,
    links: Vec<(usize, Vec<(Pose, SharedShape)>)>,
    cube: UnitCube,
    guard: TableGuard,
}

impl ReshapingSetup {
    /// Checks the configuration (including MPM stability) and prepares `hand`.
    pub fn new(hand: &Hand, config: ReshapingConfig) -> Result<Self> {
        config.solver.check(&config.material)?;
        check_positive("reshaping.domain_size", config.domain_size)?;
        for (k, v) in config.block_size.iter().enumerate() {
            check_positive(&format!("reshaping.block_size[{k}]"), *v)?;
        }
        let usable = config.domain_size * (1.0 - 2.0 * (config.solver.bound + 1) as f64 / config.solver.grid as f64);
        if config.block_size.iter().any(|&b| b > usable) {
            return Err(config_err(
                "reshaping.block_size",
                format!("{:?} m does not fit the {usable:.3} m usable domain", config.block_size),
            ));
        }
        if config.substeps_per_step == 0 || config.n_object == 0 || config.particles_per_axis == 0 {
            return Err(config_err(
                "reshaping",
                "substeps_per_step, n_object and particles_per_axis must be at least 1",
            ));
        }
        if let Some(v) = config.max_hand_speed
            && !(v.is_finite() && v > 0.0)
        {
            return Err(config_err("reshaping.max_hand_speed", format!("must be a positive speed in m/s, got {v}")));
        }
        if !(config.hand_friction.is_finite() && config.hand_friction >= 0.0) {
            return Err(config_err("reshaping.hand_friction", "must be a non-negative number"));
        }
        let n_hand = config.n_hand.unwrap_or(hand.spec().particles.reshaping);
        let hand_particles = ParticleSet::sample(hand, n_hand)?;
        let links = link_colliders(hand);
        let guard = TableGuard::new(hand, 400, 0.002)?.ok_or_else(|| SimError::Hand {
            hand: hand.name().into(),
            reason: "reshaping needs the mount's z coordinate in q".into(),
        })?;
        if links.is_empty() {
            return Err(SimError::Hand { hand: hand.name().into(), reason: "no link has collision geometry".into() });
        }
        let bound_z = config.solver.bound as f64 / config.solver.grid as f64 * config.domain_size;
        let cube = UnitCube {
            origin: Vector3::new(-config.domain_size / 2.0, -config.domain_size / 2.0, -bound_z),
            size: config.domain_size,
        };
        Ok(Self { hand: hand.clone(), config, hand_particles, links, cube, guard })
    }

    /// The hand.
    pub fn hand(&self) -> &Hand {
        &self.hand
    }

    /// The configuration.
    pub fn config(&self) -> &ReshapingConfig {
        &self.config
    }

    /// Raises the wrist so the hand stays above the table; returns whether `q` changed.
    pub fn clamp_above_table(&self, q: &mut [f64]) -> bool {
        let mut scratch = self.hand.scratch();
        self.guard.lift(&self.hand, q, &mut scratch)
    }

    /// The farthest a hand surface point may move in one model step (m).
    pub fn max_travel_per_step(&self) -> f64 {
        MAX_CELLS_PER_SUBSTEP * self.cube.size / self.config.solver.grid as f64 * self.config.substeps_per_step as f64
    }

    /// The largest displacement of a recorded hand particle in a step from `from` to `to` (m).
    pub fn step_travel(&self, from: &[f64], to: &[f64]) -> Result<f64> {
        let u: Vec<f64> = to.iter().zip(from).map(|(b, a)| b - a).collect();
        let action = self.hand.particle_action(&self.hand_particles, from, &u)?;
        Ok(action.iter().map(|d| (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() as f64).fold(0.0, f64::max))
    }

    /// Substeps of a model step whose fastest hand point travels `travel` (m):
    /// `substeps_per_step`, or more where the hand would be faster than `max_hand_speed`.
    pub fn substeps_for(&self, travel: f64) -> usize {
        let c = &self.config;
        let base = c.substeps_per_step;
        match c.max_hand_speed {
            // Rounding may not add a substep to a step exactly at the cap.
            Some(v) if travel.is_finite() => base.max((travel / (v * c.solver.dt) - 1e-9).ceil() as usize),
            _ => base,
        }
    }

    /// Simulated duration of a model step whose fastest hand point travels `travel` (s).
    pub fn step_duration(&self, travel: f64) -> f64 {
        self.substeps_for(travel) as f64 * self.config.solver.dt
    }

    /// World ↔ unit cube.
    pub fn unit_cube(&self) -> UnitCube {
        self.cube
    }

    /// A fresh scene: the clay block at rest on the table, the hand at `q`.
    pub fn scene(&self, q: &[f64]) -> Result<ReshapingScene<'_>> {
        self.hand.check_q(q, "q")?;
        let c = &self.config;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(c.seed);
        let half = [c.block_size[0] / 2.0, c.block_size[1] / 2.0];
        let lo = self.cube.to_unit(&Vector3::new(-half[0], -half[1], 0.0)).cast::<f64>();
        let hi = self.cube.to_unit(&Vector3::new(half[0], half[1], c.block_size[2])).cast::<f64>();
        let clay =
            Clay::block([lo.x, lo.y, lo.z], [hi.x, hi.y, hi.z], &c.solver, &c.material, c.particles_per_axis, &mut rng);
        let world: Vec<[f32; 3]> = clay.x.iter().map(|p| self.cube.to_world(p).cast::<f32>().into()).collect();
        let tracked = farthest_point_sampling(&world, c.n_object, 0);
        Ok(ReshapingScene {
            setup: self,
            mpm: Mpm::new(c.solver.clone(), c.material.clone())?,
            clay,
            tracked,
            q: q.to_vec(),
            substeps: 0,
        })
    }
}

/// One reshaping scene. Cloning it branches the simulation (the planner's
/// simulator-as-model does so per candidate).
#[derive(Clone)]
pub struct ReshapingScene<'a> {
    setup: &'a ReshapingSetup,
    mpm: Mpm,
    /// The clay particles.
    pub clay: Clay,
    tracked: Vec<usize>,
    q: Vec<f64>,
    substeps: u64,
}

impl<'a> ReshapingScene<'a> {
    /// The setup the scene was made from.
    pub fn setup(&self) -> &'a ReshapingSetup {
        self.setup
    }

    /// The same state on `setup`, which must be this scene's setup or one equal to it
    /// (same hand and config): for owners that keep the setup behind a pointer.
    pub fn with_setup<'b>(&self, setup: &'b ReshapingSetup) -> Result<ReshapingScene<'b>> {
        let same = std::ptr::eq(self.setup, setup)
            || (setup.hand.name() == self.setup.hand.name()
                && setup.config == self.setup.config
                && setup.hand_particles.len() == self.setup.hand_particles.len());
        if !same {
            return Err(SimError::Config {
                what: "with_setup".into(),
                reason: format!(
                    "a scene of {:?} cannot move to a setup of {:?} with another config",
                    self.setup.hand.name(),
                    setup.hand.name()
                ),
            });
        }
        Ok(ReshapingScene {
            setup,
            mpm: self.mpm.clone(),
            clay: self.clay.clone(),
            tracked: self.tracked.clone(),
            q: self.q.clone(),
            substeps: self.substeps,
        })
    }

    /// The hand's configuration.
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// MPM substeps run so far.
    pub fn substeps(&self) -> u64 {
        self.substeps
    }

    /// Total mass the grid carried in the last substep.
    pub fn grid_mass(&self) -> f64 {
        self.mpm.grid_mass()
    }

    /// Moves the hand linearly from its configuration to `target` over one
    /// model step, evaluating the link poses at every substep; the step runs
    /// [`ReshapingSetup::substeps_for`] its fastest hand point's travel. Refuses
    /// a target that would move any hand particle more than half a grid cell
    /// per substep at `substeps_per_step` (the hand would tunnel through the clay).
    pub fn step_to(&mut self, target: &[f64]) -> Result<()> {
        let hand = &self.setup.hand;
        hand.check_q(target, "target")?;
        let travel = self.setup.step_travel(&self.q, target)?;
        let limit = self.setup.max_travel_per_step();
        if travel > limit {
            return Err(config_err(
                "reshaping target",
                format!(
                    "moves the hand {:.1} mm in one step; at most {:.1} mm ({MAX_CELLS_PER_SUBSTEP} cells per substep)",
                    travel * 1e3,
                    limit * 1e3
                ),
            ));
        }
        let n = self.setup.substeps_for(travel);
        // Buffers reused across the substeps: the interpolated q, link poses before and
        // after the substep, and the colliders between them.
        let mut scratch = hand.scratch();
        let start = self.q.clone();
        let mut q = start.clone();
        let mut prev = hand.fk_into(&start, &mut scratch).to_vec();
        let mut next = prev.clone();
        let mut colliders: Vec<LinkCollider<'_>> = Vec::with_capacity(self.setup.links.len());
        let (cube, dt, friction) =
            (self.setup.cube, self.setup.config.solver.dt, self.setup.config.hand_friction as f32);
        for k in 1..=n {
            let s = k as f64 / n as f64;
            for ((v, a), b) in q.iter_mut().zip(&start).zip(target) {
                *v = a + (b - a) * s;
            }
            next.copy_from_slice(hand.fk_into(&q, &mut scratch));
            colliders.clear();
            for (l, shapes) in &self.setup.links {
                let c = LinkCollider::new(shapes, prev[*l], next[*l], cube, dt, friction);
                if c.bounds.is_some() {
                    colliders.push(c);
                }
            }
            self.mpm.substep(&mut self.clay, &colliders);
            self.substeps += 1;
            std::mem::swap(&mut prev, &mut next);
        }
        self.q = target.to_vec();
        Ok(())
    }

    /// Moves the hand to `q` through the air, outside the simulation (lift,
    /// move, descend): the clay does not see the move. Refuses a `q` where
    /// a link would enclose a clay particle, as that move would have to pass
    /// through the clay.
    pub fn place_hand(&mut self, q: &[f64]) -> Result<()> {
        let hand = &self.setup.hand;
        hand.check_q(q, "q")?;
        let poses = hand.link_poses(q)?;
        let clay = self.clay_world();
        for (l, shapes) in &self.setup.links {
            let pose = to_pose(&poses[*l]);
            for (local, shape) in shapes {
                let world = pose * *local;
                let aabb = shape.compute_aabb(&world);
                let inside = clay.iter().position(|p| {
                    let v = Vector::new(p[0], p[1], p[2]);
                    (0..3).all(|k| v[k] >= aabb.mins[k] && v[k] <= aabb.maxs[k]) && shape.contains_point(&world, v)
                });
                if let Some(i) = inside {
                    return Err(SimError::Hand {
                        hand: hand.name().into(),
                        reason: format!(
                            "placing the hand there puts link {} inside the clay (particle {i} at {:?})",
                            hand.model().links()[*l].name,
                            clay[i]
                        ),
                    });
                }
            }
        }
        self.q = q.to_vec();
        Ok(())
    }

    /// [`Self::place_hand`], raising the wrist in steps of `PLACE_LIFT_STEP`
    /// (up to `max_lift`) while a link would enclose clay; returns the lift (m).
    pub fn place_hand_above(&mut self, q: &[f64], max_lift: f64) -> Result<f64> {
        let iz = self.setup.hand.q_index("mount_z").ok_or_else(|| SimError::Hand {
            hand: self.setup.hand.name().into(),
            reason: "placing the hand needs the mount's z coordinate in q".into(),
        })?;
        let mut q = q.to_vec();
        let mut lift = 0.0;
        loop {
            match self.place_hand(&q) {
                Ok(()) => return Ok(lift),
                Err(e) if lift + PLACE_LIFT_STEP > max_lift => return Err(e),
                Err(_) => {
                    q[iz] += PLACE_LIFT_STEP;
                    lift += PLACE_LIFT_STEP;
                }
            }
        }
    }

    /// Moves the hand to `q` the way a hand on an arm gets there: simulated
    /// over one model step where the move fits one ([`ReshapingSetup::max_travel_per_step`]),
    /// through the air otherwise ([`Self::place_hand_above`], raised by up to
    /// `max_lift` where the hand would enclose clay). Returns the lift (m).
    /// The world of dry-run deployments and of hardware doubles.
    pub fn move_hand(&mut self, q: &[f64], max_lift: f64) -> Result<f64> {
        if self.setup.step_travel(&self.q, q)? <= self.setup.max_travel_per_step() {
            self.step_to(q)?;
            return Ok(0.0);
        }
        self.place_hand_above(q, max_lift)
    }

    /// Runs `steps` model steps with the hand still.
    pub fn settle(&mut self, steps: usize) -> Result<()> {
        let q = self.q.clone();
        for _ in 0..steps {
            self.step_to(&q)?;
        }
        Ok(())
    }

    /// The recorded object particles in world coordinates (tracked by index).
    pub fn object_particles(&self) -> Vec<[f32; 3]> {
        self.tracked.iter().map(|&i| self.setup.cube.to_world(&self.clay.x[i]).cast::<f32>().into()).collect()
    }

    /// Every clay particle in world coordinates.
    pub fn clay_world(&self) -> Vec<[f32; 3]> {
        self.clay.x.iter().map(|p| self.setup.cube.to_world(p).cast::<f32>().into()).collect()
    }

    /// Hand particles at the current configuration.
    pub fn hand_particles(&self) -> Result<Vec<[f32; 3]>> {
        Ok(self.setup.hand.particles(&self.setup.hand_particles, &self.q)?)
    }
}
