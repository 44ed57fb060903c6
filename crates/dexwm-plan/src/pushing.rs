//! Object Pushing as a plant of the closed loop: the box pose read off its
//! particles, pushes placed against it, and the rapier simulator as the plant
//! and as the known-dynamics predictor.

use crate::closed_loop::{Carried, Execution, ExecutionContext, Plant};
use crate::error::{PlanError, Result};
use crate::planner::PlannerConfig;
use crate::predictor::{JointMotion, Placer, Predictor, Timing};
use crate::space::PushSpace;
use dexwm_data::Task;
use dexwm_kin::{Hand, ParticleSet};
use dexwm_sim::{EpisodeData, PushPlacement, PushPlan, PushingScene, PushingSetup, place_push};
use serde::Serialize;
use std::borrow::Cow;
use std::time::Instant;

/// A box pose in the table plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BoxPose {
    /// Centre (m).
    pub xy: [f64; 2],
    /// Yaw (rad).
    pub yaw: f64,
}

/// The box pose that best explains `particles` (the setup's box points in
/// order, as observed or predicted): a least-squares rigid fit in the table
/// plane (2-D Kabsch), exact for a rigid motion.
pub fn fit_box_pose(setup: &PushingSetup, particles: &[[f32; 3]]) -> Result<BoxPose> {
    let local = setup.box_points();
    if particles.len() != local.len() {
        return Err(PlanError::Input(format!(
            "box particles: expected {} (the setup's box points), got {}",
            local.len(),
            particles.len()
        )));
    }
    if particles.iter().flatten().any(|v| !v.is_finite()) {
        return Err(PlanError::Input("box particles: not finite".into()));
    }
    let n = local.len() as f64;
    let mean = |pts: &mut dyn Iterator<Item = [f64; 2]>| {
        let (sx, sy) = pts.fold((0.0, 0.0), |(a, b), p| (a + p[0], b + p[1]));
        [sx / n, sy / n]
    };
    let lm = mean(&mut local.iter().map(|p| [p[0] as f64, p[1] as f64]));
    let om = mean(&mut particles.iter().map(|p| [p[0] as f64, p[1] as f64]));
    // The rotation angle maximising sum (R l_i) . o_i: atan2 of the summed cross and dot products.
    let (mut cross, mut dot) = (0.0, 0.0);
    for (l, o) in local.iter().zip(particles) {
        let (lx, ly) = (l[0] as f64 - lm[0], l[1] as f64 - lm[1]);
        let (ox, oy) = (o[0] as f64 - om[0], o[1] as f64 - om[1]);
        cross += lx * oy - ly * ox;
        dot += lx * ox + ly * oy;
    }
    let yaw = cross.atan2(dot);
    let (s, c) = yaw.sin_cos();
    let xy = [om[0] - (c * lm[0] - s * lm[1]), om[1] - (s * lm[0] + c * lm[1])];
    Ok(BoxPose { xy, yaw })
}

/// `p` placed against the box pose fitted to `object`: the pose and the push.
fn placed(setup: &PushingSetup, object: &[[f32; 3]], p: &PushPlacement, steps: usize) -> Result<(BoxPose, PushPlan)> {
    let pose = fit_box_pose(setup, object)?;
    Ok((pose, place_push(setup, pose.xy, pose.yaw, p, steps)?))
}

impl Placer for PushingSetup {
    type Placement = PushPlacement;

    fn hand(&self) -> &Hand {
        PushingSetup::hand(self)
    }

    fn hand_particles(&self) -> &ParticleSet {
        &self.hand_particles
    }

    fn place(&self, object: &[[f32; 3]], push: &PushPlacement, steps: usize) -> Result<JointMotion> {
        let (_, plan) = placed(self, object, push, steps)?;
        Ok(JointMotion { q0: plan.q0, targets: plan.targets })
    }
}

impl Carried for PushPlacement {
    /// A push is always carried out (the hand moves through the air to its start).
    fn carried_out(&self) -> bool {
        true
    }

    fn describe(&self) -> String {
        format!("push {:.3} m toward {:.2} rad, {:.3} m off the centre", self.distance, self.direction, self.offset)
    }
}

/// The pushing simulator itself as a predictor: each push runs in a fresh
/// scene with the box at rest at its fitted pose (pushes end with the box
/// nearly at rest; the known-dynamics reference of the tests).
pub struct PushingSimPredictor<'a> {
    setup: &'a PushingSetup,
    object: Vec<[f32; 3]>,
}

impl<'a> PushingSimPredictor<'a> {
    /// Predicts from the observed box `object` particles.
    pub fn new(setup: &'a PushingSetup, object: Vec<[f32; 3]>) -> Self {
        Self { setup, object }
    }
}

impl Predictor for PushingSimPredictor<'_> {
    type Scratch = ();
    type Placement = PushPlacement;
    type State = Vec<[f32; 3]>;

    fn object(&self) -> &[[f32; 3]] {
        &self.object
    }

    fn start(&self) -> Vec<[f32; 3]> {
        self.object.clone()
    }

    fn particles<'s>(&self, object: &'s Vec<[f32; 3]>) -> Cow<'s, [[f32; 3]]> {
        Cow::Borrowed(object)
    }

    fn advance(
        &self,
        object: &mut Vec<[f32; 3]>,
        push: &PushPlacement,
        steps: usize,
        _: &mut (),
        timing: &mut Timing,
    ) -> Result<bool> {
        let t = Instant::now();
        let (pose, plan) = placed(self.setup, object, push, steps)?;
        timing.placement += t.elapsed();
        let t = Instant::now();
        // The box at rest at its fitted pose: pushes end with it nearly still.
        let mut scene = self.setup.scene(&plan.q0, pose.xy, pose.yaw)?;
        for target in &plan.targets {
            scene.step_to(target);
        }
        *object = scene.object_particles();
        timing.model += t.elapsed();
        Ok(true)
    }
}

impl<'a> Plant for PushingScene<'a> {
    type Space = PushSpace;
    type Placer = PushingSetup;
    type Simulator<'s>
        = PushingSimPredictor<'a>
    where
        Self: 's;
    type Executed = PushPlacement;
    type Pose = BoxPose;

    const TASK: Task = Task::Pushing;

    fn space(config: &PlannerConfig) -> &PushSpace {
        &config.push_space
    }

    fn placer(&self) -> &PushingSetup {
        self.setup()
    }

    fn observe(&self) -> Vec<[f32; 3]> {
        self.object_particles()
    }

    fn pose(&self, object: &[[f32; 3]]) -> Result<BoxPose> {
        fit_box_pose(self.setup(), object)
    }

    fn simulator(&self) -> Result<PushingSimPredictor<'a>> {
        Ok(PushingSimPredictor::new(self.setup(), self.object_particles()))
    }

    fn execute(&mut self, push: &PushPlacement, context: &ExecutionContext) -> Result<Execution<PushPlacement>> {
        let setup = self.setup();
        let (hand, set, c) = (setup.hand(), &setup.hand_particles, setup.config());
        let (_, placed) = placed(setup, &self.object_particles(), push, context.steps)?;
        let mut episode =
            EpisodeData::new(hand, set, Task::Pushing, c.n_object, c.step_dt(), context.seed, placed.targets.len() + 1);
        // Between pushes the hand is lifted clear and set down at the start of the next line.
        self.place_hand(&placed.q0);
        for target in &placed.targets {
            episode.record(hand, set, self.q(), target, self.object_particles())?;
            self.step_to(target);
        }
        let q = self.q().to_vec();
        episode.record(hand, set, &q, &q, self.object_particles())?;
        episode.frames = (placed.targets.len() * c.frames_per_step) as u64;
        episode.info.params = serde_json::json!({
            "source": "dexwm plan --task pushing (closed loop)",
            "update": context.update,
            "placement": push,
            "final_step_has_no_action": true,
        });
        Ok(Execution { record: *push, episode: Some(episode), steps: placed.targets.len() })
    }
}
