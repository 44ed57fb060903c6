//! What the planner asks of a dynamics model: the object after a sequence of
//! skills. The learned model answers for either task through a [`Placer`]
//! (the task's skills as joint motions), forward kinematics and batched graph
//! rollouts ([`ModelPredictor`]); each task's simulator answers by running the
//! skills itself (the known-dynamics reference, in the task's module).

use crate::error::{PlanError, Result};
use dexwm_graph::{DpiNet, ObjectCache, Workspace};
use dexwm_kin::{Hand, ParticleSet};
use std::borrow::Cow;
use std::time::{Duration, Instant};

/// CPU time spent per stage, summed over threads.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Timing {
    /// Placing skills next to the object (joint targets).
    #[serde(serialize_with = "secs")]
    pub placement: Duration,
    /// Forward kinematics: hand particles and particle actions.
    #[serde(serialize_with = "secs")]
    pub fk: Duration,
    /// Dynamics: world-model rollouts or simulation.
    #[serde(serialize_with = "secs")]
    pub model: Duration,
    /// The cost (Chamfer + EMD).
    #[serde(serialize_with = "secs")]
    pub cost: Duration,
}

fn secs<S: serde::Serializer>(d: &Duration, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_f64(d.as_secs_f64())
}

impl std::ops::AddAssign for Timing {
    fn add_assign(&mut self, o: Self) {
        self.placement += o.placement;
        self.fk += o.fk;
        self.model += o.model;
        self.cost += o.cost;
    }
}

/// A dynamics model the planner can query, from one current state, one skill
/// at a time: the planner scores candidates after their first skills and
/// drops the worst before predicting the rest ([`crate::PlannerConfig::keep`]).
pub trait Predictor: Sync {
    /// Per-thread buffers.
    type Scratch: Default + Send;

    /// What one skill is (see [`crate::ActionSpace`]).
    type Placement;

    /// What a prediction carries from one skill to the next: the object
    /// particles for a learned model, the whole scene for a simulator.
    type State: Send;

    /// The current object particles.
    fn object(&self) -> &[[f32; 3]];

    /// The state before any skill.
    fn start(&self) -> Self::State;

    /// The object particles of `state`.
    fn particles<'s>(&self, state: &'s Self::State) -> Cow<'s, [[f32; 3]]>;

    /// Moves `state` through one skill of `steps` model steps; `false` where
    /// the skill cannot be carried out (the state is then unspecified).
    fn advance(
        &self,
        state: &mut Self::State,
        skill: &Self::Placement,
        steps: usize,
        scratch: &mut Self::Scratch,
        timing: &mut Timing,
    ) -> Result<bool>;

    /// The object particles after `skills` run one after another (each over
    /// `steps` model steps); `None` where a skill cannot be carried out.
    fn predict(
        &self,
        skills: &[Self::Placement],
        steps: usize,
        scratch: &mut Self::Scratch,
        timing: &mut Timing,
    ) -> Result<Option<Vec<[f32; 3]>>> {
        let mut state = self.start();
        for skill in skills {
            if !self.advance(&mut state, skill, steps, scratch, timing)? {
                return Ok(None);
            }
        }
        Ok(Some(self.particles(&state).into_owned()))
    }
}

/// The joint motion of one placed skill: where the hand starts and the
/// target of each model step.
#[derive(Debug, Clone, PartialEq)]
pub struct JointMotion {
    /// Start configuration.
    pub q0: Vec<f64>,
    /// Joint target of each model step.
    pub targets: Vec<Vec<f64>>,
}

/// How a task turns its skills into hand motion next to an observed object:
/// what a world model needs to predict a skill (the hand, its particles, the
/// joint motion).
pub trait Placer: Sync {
    /// What one skill is.
    type Placement;

    /// The hand.
    fn hand(&self) -> &Hand;

    /// The hand's particles.
    fn hand_particles(&self) -> &ParticleSet;

    /// The joint motion of `placement` over `steps` model steps next to `object`.
    fn place(&self, object: &[[f32; 3]], placement: &Self::Placement, steps: usize) -> Result<JointMotion>;
}

/// The learned world model as a predictor, for any task: each skill is placed
/// against the current (predicted) object and rolled out.
pub struct ModelPredictor<'a, T> {
    placer: &'a T,
    model: &'a DpiNet,
    object: Vec<[f32; 3]>,
    /// The observed object's part of every candidate's first step, computed once.
    shared: ObjectCache,
    /// [`crate::PlannerConfig::motion_gate`].
    motion_gate: Option<f32>,
}

impl<'a, T: Placer> ModelPredictor<'a, T> {
    /// Predicts from the observed `object` particles with the hand of `placer`.
    pub fn new(placer: &'a T, model: &'a DpiNet, object: Vec<[f32; 3]>) -> Self {
        let shared = model.object_cache(&object);
        Self { placer, model, object, shared, motion_gate: None }
    }

    /// Predicts with clay farther than `gate` (m) from every hand particle held
    /// in place at each model step ([`crate::PlannerConfig::motion_gate`]).
    /// Refused for models of a rigid object.
    pub fn with_motion_gate(mut self, gate: Option<f32>) -> Result<Self> {
        if gate.is_some() && self.model.config.rigid_planar {
            return Err(PlanError::Config(
                "motion_gate is for clay: this model moves its object as one rigid body".into(),
            ));
        }
        self.motion_gate = gate;
        Ok(self)
    }
}

/// Buffers of one thread of [`ModelPredictor`].
#[derive(Default)]
pub struct ModelScratch {
    ws: Workspace,
    actions: Vec<[f32; 3]>,
    out: Vec<[f32; 3]>,
}

impl<T: Placer> Predictor for ModelPredictor<'_, T> {
    type Scratch = ModelScratch;
    type Placement = T::Placement;
    type State = Vec<[f32; 3]>;

    fn object(&self) -> &[[f32; 3]] {
        &self.object
    }

    fn start(&self) -> Vec<[f32; 3]> {
        self.object.clone()
    }

    fn particles<'s>(&self, state: &'s Vec<[f32; 3]>) -> Cow<'s, [[f32; 3]]> {
        Cow::Borrowed(state)
    }

    fn advance(
        &self,
        object: &mut Vec<[f32; 3]>,
        placement: &T::Placement,
        steps: usize,
        scratch: &mut ModelScratch,
        timing: &mut Timing,
    ) -> Result<bool> {
        let t = Instant::now();
        let motion = self.placer.place(object, placement, steps)?;
        timing.placement += t.elapsed();
        self.roll_out(&motion, object, scratch, timing)?;
        Ok(true)
    }
}

impl<T: Placer> ModelPredictor<'_, T> {
    /// Moves `object` by the world model through `motion`: joint targets → FK →
    /// particle actions → one rollout (into the scratch buffers), the first
    /// step's object part from the shared cache where it was built for `object`.
    fn roll_out(
        &self,
        motion: &JointMotion,
        object: &mut [[f32; 3]],
        scratch: &mut ModelScratch,
        timing: &mut Timing,
    ) -> Result<()> {
        let (hand, set) = (self.placer.hand(), self.placer.hand_particles());
        let t = Instant::now();
        let start = hand.particles(set, &motion.q0)?;
        scratch.actions.clear();
        let mut prev = motion.q0.as_slice();
        for target in &motion.targets {
            let u: Vec<f64> = target.iter().zip(prev).map(|(a, b)| a - b).collect();
            scratch.actions.extend(hand.particle_action(set, prev, &u)?);
            prev = target;
        }
        timing.fk += t.elapsed();
        let t = Instant::now();
        let (n, no) = (motion.targets.len(), object.len());
        let shared = Some(&self.shared).filter(|c| c.object() == object);
        let ModelScratch { ws, actions, out } = scratch;
        out.resize(n * no, [0.0; 3]);
        // Each step's gate sees where the hand is at that step.
        let gate = dexwm_graph::gate::hook(self.motion_gate);
        self.model.rollout_in_with(object, &start, actions, n, shared, ws, out, gate)?;
        object.copy_from_slice(&out[(n - 1) * no..]);
        timing.model += t.elapsed();
        Ok(())
    }
}
