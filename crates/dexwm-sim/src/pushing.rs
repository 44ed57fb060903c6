//! Object Pushing: a hand on an arm pushes a box across a table (rapier3d).
//!
//! Every hand link is a kinematic position-based body that follows
//! dexwm-kin's forward kinematics each physics frame (so rapier derives link
//! velocities from the pose change and friction acts on the box); the box is
//! dynamic with CCD; the table is fixed. Kinematic bodies do not collide
//! with fixed ones, so targets that would put the hand into the table are
//! raised above it before they are executed, and each such clamp is counted.

use crate::colliders::{TableGuard, link_colliders, to_pose};
use crate::error::{Result, SimError, check_positive, config_err};
use dexwm_kin::{FkScratch, Hand, ParticleSet, ShapeKind, farthest_point_sampling, sample_surface};
use nalgebra::{Isometry3, Vector3};
use rand::SeedableRng;
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

/// Scene and physics parameters of Object Pushing. Recorded with the data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PushingConfig {
    /// Physics time step (s).
    pub dt: f64,
    /// Physics frames per model step (one recorded step = `dt * frames_per_step` s).
    pub frames_per_step: usize,
    /// Solver iterations per frame.
    pub solver_iterations: usize,
    /// Box edge lengths (m).
    pub box_size: [f64; 3],
    /// Box mass (kg).
    pub box_mass: f64,
    /// Box friction coefficient.
    pub box_friction: f64,
    /// Table friction coefficient.
    pub table_friction: f64,
    /// Hand friction coefficient.
    pub hand_friction: f64,
    /// Lowest allowed height of the hand's surface above the table (m).
    pub table_clearance: f64,
    /// Object particles on the box surface.
    pub n_object: usize,
    /// Hand particles (`None`: the hand spec's pushing count).
    pub n_hand: Option<usize>,
    /// Particles used to keep the hand above the table.
    pub clearance_particles: usize,
}

impl Default for PushingConfig {
    fn default() -> Self {
        Self {
            dt: 1.0 / 240.0,
            frames_per_step: 24,
            solver_iterations: 4,
            box_size: [0.1, 0.1, 0.1],
            box_mass: 0.5,
            box_friction: 0.5,
            table_friction: 0.5,
            hand_friction: 0.8,
            table_clearance: 0.004,
            n_object: 100,
            n_hand: None,
            clearance_particles: 400,
        }
    }
}

impl PushingConfig {
    /// Seconds per model step.
    pub fn step_dt(&self) -> f64 {
        self.dt * self.frames_per_step as f64
    }

    /// Refuses values that make no physical sense.
    pub fn validate(&self) -> Result<()> {
        check_positive("pushing.dt", self.dt)?;
        if self.dt > 0.02 {
            return Err(config_err(
                "pushing.dt",
                format!("{} s is too coarse for finger contacts (at most 0.02)", self.dt),
            ));
        }
        for (k, v) in self.box_size.iter().enumerate() {
            check_positive(&format!("pushing.box_size[{k}]"), *v)?;
        }
        check_positive("pushing.box_mass", self.box_mass)?;
        for (what, v) in [
            ("pushing.box_friction", self.box_friction),
            ("pushing.table_friction", self.table_friction),
            ("pushing.hand_friction", self.hand_friction),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(config_err(what, format!("must be a non-negative number, got {v}")));
            }
        }
        if self.frames_per_step == 0
            || self.solver_iterations == 0
            || self.n_object == 0
            || self.clearance_particles == 0
        {
            return Err(config_err(
                "pushing",
                "frames_per_step, solver_iterations, n_object and clearance_particles must be at least 1",
            ));
        }
        Ok(())
    }
}

/// Everything about a hand that the pushing scene derives once and reuses
/// across episodes: its particles, colliders, and the box's particles.
pub struct PushingSetup {
    hand: Hand,
    config: PushingConfig,
    /// Recorded hand particles.
    pub hand_particles: ParticleSet,
    guard: TableGuard,
    /// Object particles in the box frame.
    box_points: Vec<[f32; 3]>,
    /// For each link with geometry: its collider shapes in the link frame.
    link_shapes: Vec<(usize, Vec<(Pose, SharedShape)>)>,
}

impl PushingSetup {
    /// Prepares `hand` for pushing with `config`.
    pub fn new(hand: &Hand, config: PushingConfig) -> Result<Self> {
        config.validate()?;
        let guard = TableGuard::new(hand, config.clearance_particles, config.table_clearance)?.ok_or_else(|| {
            SimError::Hand {
                hand: hand.name().into(),
                reason: "pushing needs the mount's z coordinate in q (spec `mount.actuated` must include \"z\")".into(),
            }
        })?;
        let n_hand = config.n_hand.unwrap_or(hand.spec().particles.pushing);
        let hand_particles = ParticleSet::sample(hand, n_hand)?;
        let link_shapes = link_colliders(hand);
        if link_shapes.is_empty() {
            return Err(SimError::Hand { hand: hand.name().into(), reason: "no link has collision geometry".into() });
        }
        // Object particles: area-uniform samples on the box, then FPS; fixed for every episode.
        let half = Vector3::from(config.box_size) / 2.0;
        let surface = dexwm_kin::Shape { pose: Isometry3::identity(), kind: ShapeKind::Cuboid { half } }.surface();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let dense: Vec<[f32; 3]> = sample_surface(&surface, 50 * config.n_object, &mut rng)
            .iter()
            .map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect();
        let box_points = farthest_point_sampling(&dense, config.n_object, 0).into_iter().map(|i| dense[i]).collect();
        Ok(Self { hand: hand.clone(), config, hand_particles, guard, box_points, link_shapes })
    }

    /// The hand.
    pub fn hand(&self) -> &Hand {
        &self.hand
    }

    /// The configuration.
    pub fn config(&self) -> &PushingConfig {
        &self.config
    }

    /// The object particles in the box frame (fixed for every episode).
    pub fn box_points(&self) -> &[[f32; 3]] {
        &self.box_points
    }

    /// The object particles of the box resting on the table at (x, y) with `yaw`.
    pub fn box_particles_at(&self, xy: [f64; 2], yaw: f64) -> Vec<[f32; 3]> {
        let (s, c) = yaw.sin_cos();
        let z = self.config.box_size[2] / 2.0;
        self.box_points
            .iter()
            .map(|p| {
                let (x, y) = (p[0] as f64, p[1] as f64);
                [(xy[0] + c * x - s * y) as f32, (xy[1] + s * x + c * y) as f32, (z + p[2] as f64) as f32]
            })
            .collect()
    }

    /// Raises the wrist so every surface point of the hand is at least the
    /// clearance above the table. Returns whether `q` was changed.
    pub fn clamp_above_table(&self, q: &mut [f64], scratch: &mut FkScratch) -> bool {
        self.guard.lift(&self.hand, q, scratch)
    }

    /// A fresh scene with the hand at `q` and the box resting at (x, y) with yaw.
    pub fn scene(&self, q: &[f64], box_xy: [f64; 2], box_yaw: f64) -> Result<PushingScene<'_>> {
        self.hand.check_q(q, "q")?;
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let table = bodies.insert(RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, -0.05)));
        colliders.insert_with_parent(
            ColliderBuilder::cuboid(2.0, 2.0, 0.05).friction(self.config.table_friction as f32),
            table,
            &mut bodies,
        );
        let c = &self.config;
        let box_pose = Pose::from_parts(
            Vector::new(box_xy[0] as f32, box_xy[1] as f32, (c.box_size[2] / 2.0) as f32),
            Rotation::from_rotation_z(box_yaw as f32),
        );
        let box_body = bodies.insert(RigidBodyBuilder::dynamic().pose(box_pose).ccd_enabled(true));
        let volume = c.box_size.iter().product::<f64>();
        colliders.insert_with_parent(
            ColliderBuilder::cuboid(
                (c.box_size[0] / 2.0) as f32,
                (c.box_size[1] / 2.0) as f32,
                (c.box_size[2] / 2.0) as f32,
            )
            .density((c.box_mass / volume) as f32)
            .friction(c.box_friction as f32),
            box_body,
            &mut bodies,
        );
        let mut scratch = self.hand.scratch();
        let poses = self.hand.fk_into(q, &mut scratch).to_vec();
        let mut links = Vec::with_capacity(self.link_shapes.len());
        for (l, shapes) in &self.link_shapes {
            let body = bodies.insert(RigidBodyBuilder::kinematic_position_based().pose(to_pose(&poses[*l])));
            for (pose, shape) in shapes {
                colliders.insert_with_parent(
                    ColliderBuilder::new(shape.clone()).position(*pose).friction(c.hand_friction as f32),
                    body,
                    &mut bodies,
                );
            }
            links.push((*l, body));
        }
        let params = IntegrationParameters {
            dt: c.dt as f32,
            num_solver_iterations: c.solver_iterations,
            // One Coulomb constraint per contact point. rapier's default (Simplified) adds a
            // twist constraint that holds the box's face on the table against turning: a
            // push at a corner then slides the box straight instead of turning it.
            friction_model: FrictionModel::Coulomb,
            ..IntegrationParameters::default()
        };
        Ok(PushingScene {
            setup: self,
            bodies,
            colliders,
            params,
            pipeline: PhysicsPipeline::new(),
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            box_body,
            links,
            scratch,
            q: q.to_vec(),
            frames: 0,
        })
    }
}

/// One pushing scene: the physics world and the hand's current configuration.
pub struct PushingScene<'a> {
    setup: &'a PushingSetup,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    params: IntegrationParameters,
    pipeline: PhysicsPipeline,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    ccd: CCDSolver,
    box_body: RigidBodyHandle,
    links: Vec<(usize, RigidBodyHandle)>,
    scratch: FkScratch,
    q: Vec<f64>,
    frames: u64,
}

impl<'a> PushingScene<'a> {
    /// The setup the scene was made from.
    pub fn setup(&self) -> &'a PushingSetup {
        self.setup
    }

    /// The hand's configuration.
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// Physics frames run so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Moves the hand linearly from its configuration to `target` over one
    /// model step (`frames_per_step` physics frames). `target` must have been
    /// checked and kept above the table by the caller.
    pub fn step_to(&mut self, target: &[f64]) {
        let n = self.setup.config.frames_per_step;
        let start = std::mem::take(&mut self.q);
        let mut q = start.clone();
        for f in 1..=n {
            let s = f as f64 / n as f64;
            for ((v, a), b) in q.iter_mut().zip(&start).zip(target) {
                *v = a + (b - a) * s;
            }
            self.frame(&q);
        }
        self.q = target.to_vec();
    }

    /// Moves the hand to `q` at once, without sweeping through what lies
    /// between (the next physics frame starts from there): for repositioning
    /// between pushes. `q` must keep the hand clear of the box.
    pub fn place_hand(&mut self, q: &[f64]) {
        let poses = self.setup.hand.fk_into(q, &mut self.scratch);
        for (l, body) in &self.links {
            if let Some(b) = self.bodies.get_mut(*body) {
                b.set_position(to_pose(&poses[*l]), true);
                b.set_next_kinematic_position(to_pose(&poses[*l]));
            }
        }
        self.q = q.to_vec();
    }

    /// Runs one physics frame with the hand moving to `q`.
    pub fn frame(&mut self, q: &[f64]) {
        let poses = self.setup.hand.fk_into(q, &mut self.scratch);
        for (l, body) in &self.links {
            if let Some(b) = self.bodies.get_mut(*body) {
                b.set_next_kinematic_position(to_pose(&poses[*l]));
            }
        }
        self.pipeline.step(
            Vector::new(0.0, 0.0, -9.81),
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
        self.frames += 1;
    }

    /// Box pose `[x, y, z, qx, qy, qz, qw]`.
    pub fn box_pose(&self) -> [f32; 7] {
        let p = self.bodies[self.box_body].position();
        let (t, r) = (p.translation, p.rotation);
        [t.x, t.y, t.z, r.x, r.y, r.z, r.w]
    }

    /// Box linear and angular speed (m/s, rad/s).
    pub fn box_speed(&self) -> (f32, f32) {
        let b = &self.bodies[self.box_body];
        (b.linvel().length(), b.angvel().length())
    }

    /// Object particles: the box's surface points moved rigidly with it.
    pub fn object_particles(&self) -> Vec<[f32; 3]> {
        let p = self.bodies[self.box_body].position();
        self.setup
            .box_points
            .iter()
            .map(|v| {
                let w = *p * Vector::new(v[0], v[1], v[2]);
                [w.x, w.y, w.z]
            })
            .collect()
    }

    /// Lowest point of the box (m), for checks against the table.
    pub fn box_lowest_z(&self) -> f32 {
        self.object_particles().iter().map(|p| p[2]).fold(f32::INFINITY, f32::min)
    }

    /// Hand particles at the current configuration.
    pub fn hand_particles(&self) -> Vec<[f32; 3]> {
        let mut out = vec![[0.0; 3]; self.setup.hand_particles.len()];
        let mut scratch = self.setup.hand.scratch();
        self.setup.hand_particles.place(self.setup.hand.fk_into(&self.q, &mut scratch), &mut out);
        out
    }
}
