//! What the planner asks of a dynamics model: the object after a sequence of
//! skills. The learned model answers through forward kinematics and batched
//! graph rollouts; the simulator answers by branching the scene (the
//! known-dynamics reference of the tests).

use crate::error::Result;
use dexwm_graph::{DpiNet, ObjectCache, Workspace};
use dexwm_sim::{Obstacle, ReshapePlan, ReshapingScene, ReshapingSetup, SkillPlacement, place_skill};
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

/// Lifts allowed when the simulator places a hand over clay the observation missed (m).
pub const MAX_PLACEMENT_LIFT: f64 = 0.03;

/// A dynamics model the planner can query, from one current state.
pub trait Predictor: Sync {
    /// Per-thread buffers.
    type Scratch: Default + Send;

    /// What one skill is (see [`crate::ActionSpace`]).
    type Placement;

    /// The current object particles.
    fn object(&self) -> &[[f32; 3]];

    /// The object particles after `skills` run one after another (each over
    /// `steps` model steps); `None` where a skill cannot be carried out.
    fn predict(
        &self,
        skills: &[Self::Placement],
        steps: usize,
        scratch: &mut Self::Scratch,
        timing: &mut Timing,
    ) -> Result<Option<Vec<[f32; 3]>>>;
}

/// The learned world model as a predictor.
pub struct ModelPredictor<'a> {
    setup: &'a ReshapingSetup,
    model: &'a DpiNet,
    object: Vec<[f32; 3]>,
    /// The observed object's part of every candidate's first step, computed once.
    shared: Option<ObjectCache>,
}

impl<'a> ModelPredictor<'a> {
    /// Predicts from the observed `object` particles with the hand of `setup`.
    pub fn new(setup: &'a ReshapingSetup, model: &'a DpiNet, object: Vec<[f32; 3]>) -> Self {
        let shared = model.object_cache(&object);
        Self { setup, model, object, shared }
    }
}

/// Moves `object` by the world model through the hand's motion from `q0` along
/// `targets`: joint targets → FK → particle actions → one rollout (into the
/// scratch buffers), the first step's object part from `shared` where it was
/// built for `object`. Shared by the reshaping and pushing model predictors.
#[allow(clippy::too_many_arguments)]
pub(crate) fn roll_out_joint_targets(
    model: &DpiNet,
    shared: Option<&ObjectCache>,
    hand: &dexwm_kin::Hand,
    set: &dexwm_kin::ParticleSet,
    q0: &[f64],
    targets: &[Vec<f64>],
    object: &mut [[f32; 3]],
    scratch: &mut ModelScratch,
    timing: &mut Timing,
) -> Result<()> {
    let t = Instant::now();
    let start = hand.particles(set, q0)?;
    scratch.actions.clear();
    let mut prev = q0;
    for target in targets {
        let u: Vec<f64> = target.iter().zip(prev).map(|(a, b)| a - b).collect();
        scratch.actions.extend(hand.particle_action(set, prev, &u)?);
        prev = target;
    }
    timing.fk += t.elapsed();
    let t = Instant::now();
    let (n, no) = (targets.len(), object.len());
    scratch.out.resize(n * no, [0.0; 3]);
    let shared = shared.filter(|c| c.object() == object);
    model.rollout_in(object, &start, &scratch.actions, n, shared, &mut scratch.ws, &mut scratch.out)?;
    object.copy_from_slice(&scratch.out[(n - 1) * no..]);
    timing.model += t.elapsed();
    Ok(())
}

/// Buffers of one thread of [`ModelPredictor`] (and the pushing model predictor).
#[derive(Default)]
pub struct ModelScratch {
    ws: Workspace,
    actions: Vec<[f32; 3]>,
    out: Vec<[f32; 3]>,
}

impl Predictor for ModelPredictor<'_> {
    type Scratch = ModelScratch;
    type Placement = SkillPlacement;

    fn object(&self) -> &[[f32; 3]] {
        &self.object
    }

    fn predict(
        &self,
        skills: &[SkillPlacement],
        steps: usize,
        scratch: &mut ModelScratch,
        timing: &mut Timing,
    ) -> Result<Option<Vec<[f32; 3]>>> {
        let (hand, set) = (self.setup.hand(), &self.setup.hand_particles);
        let mut object = self.object.clone();
        for placement in skills {
            let t = Instant::now();
            let plan = place_skill(self.setup, &Obstacle::Cloud(&object), placement, steps)?;
            timing.placement += t.elapsed();
            let shared = self.shared.as_ref();
            roll_out_joint_targets(
                self.model,
                shared,
                hand,
                set,
                &plan.q0,
                &plan.targets,
                &mut object,
                scratch,
                timing,
            )?;
        }
        Ok(Some(object))
    }
}

/// The simulator itself as a predictor: each query branches the scene.
pub struct SimPredictor<'s, 'a> {
    scene: &'s ReshapingScene<'a>,
    object: Vec<[f32; 3]>,
}

impl<'s, 'a> SimPredictor<'s, 'a> {
    /// Predicts from the state of `scene`.
    pub fn new(scene: &'s ReshapingScene<'a>) -> Self {
        Self { object: scene.object_particles(), scene }
    }
}

impl Predictor for SimPredictor<'_, '_> {
    type Scratch = ();
    type Placement = SkillPlacement;

    fn object(&self) -> &[[f32; 3]] {
        &self.object
    }

    fn predict(
        &self,
        skills: &[SkillPlacement],
        steps: usize,
        _: &mut (),
        timing: &mut Timing,
    ) -> Result<Option<Vec<[f32; 3]>>> {
        let mut scene = self.scene.clone();
        for placement in skills {
            let t = Instant::now();
            let plan = place_skill(scene.setup(), &Obstacle::Cloud(&scene.object_particles()), placement, steps)?;
            timing.placement += t.elapsed();
            let t = Instant::now();
            let done = execute_skill(&mut scene, &plan, &mut |_, _| Ok(()))?;
            timing.model += t.elapsed();
            if done.is_none() {
                return Ok(None);
            }
        }
        Ok(Some(scene.object_particles()))
    }
}

/// Carries out a placed skill in the simulator: places the hand at its start
/// (raised where the clay is higher than observed), then steps through the
/// targets, calling `on_step(scene, target)` before each step. Returns the lift,
/// or `None` where the hand cannot be placed within [`MAX_PLACEMENT_LIFT`].
pub fn execute_skill(
    scene: &mut ReshapingScene<'_>,
    plan: &ReshapePlan,
    on_step: &mut dyn FnMut(&ReshapingScene<'_>, &[f64]) -> Result<()>,
) -> Result<Option<f64>> {
    let Ok(lift) = scene.place_hand_above(&plan.q0, MAX_PLACEMENT_LIFT) else {
        return Ok(None);
    };
    let iz = scene.setup().hand().q_index("mount_z");
    for target in &plan.targets {
        let mut target = target.clone();
        if let Some(iz) = iz {
            target[iz] += lift;
        }
        on_step(scene, &target)?;
        scene.step_to(&target)?;
    }
    Ok(Some(lift))
}
