//! Object Pushing: box-pose targets, the box pose read off its particles,
//! the two predictors (the pushing world model, the simulator), and the
//! closed loop that pushes the box toward a target pose.

use crate::closed_loop::{ClosedLoopConfig, Distances, Ending};
use crate::error::{PlanError, Result};
use crate::planner::{PlanUpdate, WarmStart, plan_update_in};
use crate::predictor::{ModelScratch, Predictor, Timing, roll_out_joint_targets};
use crate::space::PushSpace;
use dexwm_data::Task;
use dexwm_graph::{DpiNet, ObjectCache};
use dexwm_sim::{EpisodeData, PushPlacement, PushPlan, PushingScene, PushingSetup, place_push};
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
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

/// The pushing world model as a predictor: each push is placed against the
/// box pose fitted to the current (predicted) particles.
pub struct PushModelPredictor<'a> {
    setup: &'a PushingSetup,
    model: &'a DpiNet,
    object: Vec<[f32; 3]>,
    /// The observed box's part of every candidate's first step, computed once.
    shared: Option<ObjectCache>,
}

impl<'a> PushModelPredictor<'a> {
    /// Predicts from the observed box `object` particles with the hand of `setup`.
    pub fn new(setup: &'a PushingSetup, model: &'a DpiNet, object: Vec<[f32; 3]>) -> Self {
        let shared = model.object_cache(&object);
        Self { setup, model, object, shared }
    }
}

/// `p` placed against the box pose fitted to `object`: the pose and the push.
fn placed(setup: &PushingSetup, object: &[[f32; 3]], p: &PushPlacement, steps: usize) -> Result<(BoxPose, PushPlan)> {
    let pose = fit_box_pose(setup, object)?;
    Ok((pose, place_push(setup, pose.xy, pose.yaw, p, steps)?))
}

impl Predictor for PushModelPredictor<'_> {
    type Scratch = ModelScratch;
    type Placement = PushPlacement;

    fn object(&self) -> &[[f32; 3]] {
        &self.object
    }

    fn predict(
        &self,
        pushes: &[PushPlacement],
        steps: usize,
        scratch: &mut ModelScratch,
        timing: &mut Timing,
    ) -> Result<Option<Vec<[f32; 3]>>> {
        let (hand, set) = (self.setup.hand(), &self.setup.hand_particles);
        let mut object = self.object.clone();
        for push in pushes {
            let t = Instant::now();
            let (_, plan) = placed(self.setup, &object, push, steps)?;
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

/// The pushing simulator itself as a predictor: each push runs in a fresh
/// scene with the box at rest at its fitted pose (pushes end with the box
/// nearly at rest; the known-dynamics reference of the tests).
pub struct PushSimPredictor<'a> {
    setup: &'a PushingSetup,
    object: Vec<[f32; 3]>,
}

impl<'a> PushSimPredictor<'a> {
    /// Predicts from the observed box `object` particles.
    pub fn new(setup: &'a PushingSetup, object: Vec<[f32; 3]>) -> Self {
        Self { setup, object }
    }
}

impl Predictor for PushSimPredictor<'_> {
    type Scratch = ();
    type Placement = PushPlacement;

    fn object(&self) -> &[[f32; 3]] {
        &self.object
    }

    fn predict(
        &self,
        pushes: &[PushPlacement],
        steps: usize,
        _: &mut (),
        timing: &mut Timing,
    ) -> Result<Option<Vec<[f32; 3]>>> {
        let mut object = self.object.clone();
        for push in pushes {
            let t = Instant::now();
            let (pose, plan) = placed(self.setup, &object, push, steps)?;
            timing.placement += t.elapsed();
            let t = Instant::now();
            // The box at rest at its fitted pose: pushes end with it nearly still.
            let mut scene = self.setup.scene(&plan.q0, pose.xy, pose.yaw)?;
            for target in &plan.targets {
                scene.step_to(target);
            }
            object = scene.object_particles();
            timing.model += t.elapsed();
        }
        Ok(Some(object))
    }
}

/// Which model the pushing planner predicts with.
#[derive(Clone, Copy)]
pub enum PushDynamics<'m> {
    /// A learned pushing world model.
    Model(&'m DpiNet),
    /// The plant's own simulator (known dynamics).
    Simulator,
}

/// One planning update of a pushing run and what it led to.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PushUpdateRecord {
    /// Index of the update.
    pub update: usize,
    /// The planner's result.
    pub plan: PlanUpdate<PushPlacement>,
    /// Pushes carried out.
    pub executed: Vec<PushPlacement>,
    /// The observed distances after them.
    pub after: Distances,
    /// The box pose after them.
    pub pose: BoxPose,
}

/// What a closed-loop pushing run did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PushLoopReport {
    /// Distances at the start.
    pub start: Distances,
    /// Distances at the end.
    pub end: Distances,
    /// The box pose at the start and at the end.
    pub poses: [BoxPose; 2],
    /// Whether the end is below the success threshold.
    pub success: bool,
    /// Model steps carried out in the plant.
    pub steps: usize,
    /// Per planning update.
    pub updates: Vec<PushUpdateRecord>,
    /// Why the run ended.
    pub ending: Ending,
    /// The executed trajectory: one episode per push.
    #[serde(skip)]
    pub episodes: Vec<EpisodeData>,
}

/// Pushes the box of `scene` toward `target` (the box particles at the target
/// pose, see [`PushingSetup::box_particles_at`]): plan in `space`, carry out
/// the first pushes in the simulator, observe, replan, as the reshaping loop
/// does with the same config (budget = `max_skills` pushes).
pub fn push_closed_loop(
    scene: &mut PushingScene<'_>,
    dynamics: PushDynamics<'_>,
    space: &PushSpace,
    target: &[[f32; 3]],
    config: &ClosedLoopConfig,
    stop: &AtomicBool,
    on_update: &mut dyn FnMut(&PushUpdateRecord),
) -> Result<PushLoopReport> {
    config.planner.validate()?;
    let setup = scene.setup();
    let start = Distances::between(&scene.object_particles(), target)?;
    let pose0 = fit_box_pose(setup, &scene.object_particles())?;
    let mut report = PushLoopReport {
        start,
        end: start,
        poses: [pose0, pose0],
        success: start.total < config.success_threshold,
        steps: 0,
        updates: Vec::new(),
        ending: Ending::Budget,
        episodes: Vec::new(),
    };
    let (hand, set, c) = (setup.hand(), &setup.hand_particles, setup.config());
    let mut warm: Option<WarmStart> = None;
    let (mut pushes, mut idle) = (0, 0);
    let mut stopped = false;
    while !report.success && pushes < config.max_skills && idle < config.patience.max(1) {
        if stop.load(Ordering::Relaxed) {
            stopped = true;
            break;
        }
        let update = report.updates.len();
        let observed = scene.object_particles();
        let (plan, carry) = match dynamics {
            PushDynamics::Model(model) => {
                let predictor = PushModelPredictor::new(setup, model, observed);
                plan_update_in(&config.planner, space, &predictor, target, warm.as_ref(), update as u64)?
            }
            PushDynamics::Simulator => {
                let predictor = PushSimPredictor::new(setup, observed);
                plan_update_in(&config.planner, space, &predictor, target, warm.as_ref(), update as u64)?
            }
        };
        let improves = plan.cost < plan.current_cost;
        idle = if improves { 0 } else { idle + 1 };
        let budget = if improves { config.planner.execute.min(config.max_skills - pushes) } else { 0 };
        let mut executed = Vec::new();
        for push in plan.placements.iter().take(budget) {
            let (_, placed) = placed(setup, &scene.object_particles(), push, space.steps)?;
            let mut episode = EpisodeData::new(
                hand,
                set,
                Task::Pushing,
                c.n_object,
                c.step_dt(),
                config.planner.seed,
                placed.targets.len() + 1,
            );
            // Between pushes the hand is lifted clear and set down at the start of the next line.
            scene.place_hand(&placed.q0);
            for target in &placed.targets {
                episode.record(hand, set, scene.q(), target, scene.object_particles())?;
                scene.step_to(target);
            }
            let q = scene.q().to_vec();
            episode.record(hand, set, &q, &q, scene.object_particles())?;
            episode.frames = (placed.targets.len() * c.frames_per_step) as u64;
            episode.info.params = serde_json::json!({
                "source": "dexwm plan --task pushing (closed loop)",
                "update": update,
                "placement": push,
                "final_step_has_no_action": true,
            });
            report.episodes.push(episode);
            report.steps += placed.targets.len();
            pushes += 1;
            executed.push(*push);
        }
        let after = Distances::between(&scene.object_particles(), target)?;
        let pose = fit_box_pose(setup, &scene.object_particles())?;
        report.end = after;
        report.poses[1] = pose;
        report.success = after.total < config.success_threshold;
        let record = PushUpdateRecord { update, plan, executed, after, pose };
        on_update(&record);
        report.updates.push(record);
        warm = Some(carry);
    }
    report.ending = Ending::of(stopped, report.success, idle >= config.patience.max(1));
    Ok(report)
}
