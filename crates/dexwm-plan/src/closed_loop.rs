//! Closed-loop reshaping: plan with a model, carry out the first skills in
//! the simulator (the plant), observe the clay, replan, until the target is
//! reached or the skill budget is spent.

use crate::cost::{chamfer, emd};
use crate::error::Result;
use crate::planner::{PlanUpdate, PlannerConfig, WarmStart, plan_update};
use crate::predictor::{ModelPredictor, SimPredictor, execute_skill};
use dexwm_data::Task;
use dexwm_graph::DpiNet;
use dexwm_kin::SkillParams;
use dexwm_sim::{EpisodeData, Obstacle, ReshapingScene, SkillPlacement, place_skill};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};

/// The paper's success threshold on CD + EMD (m).
pub const SUCCESS_THRESHOLD: f64 = 0.0125;

/// Parameters of a closed-loop run. Recorded with its results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClosedLoopConfig {
    /// The planner.
    pub planner: PlannerConfig,
    /// Most skills carried out in the plant.
    pub max_skills: usize,
    /// Stop when CD + EMD against the target falls below this (m).
    pub success_threshold: f64,
    /// A plan is carried out only if its predicted cost is below the predicted
    /// cost of doing nothing; after this many updates in a row without such a
    /// plan (each with fresh samples) the loop ends.
    pub patience: usize,
}

impl Default for ClosedLoopConfig {
    fn default() -> Self {
        Self { planner: PlannerConfig::default(), max_skills: 4, success_threshold: SUCCESS_THRESHOLD, patience: 2 }
    }
}

impl ClosedLoopConfig {
    /// A preset by name for `task` (see [`PlannerConfig::preset_for`]) with its
    /// budget: quick, 4 reshaping skills or 6 pushes; paper, 8.
    pub fn preset(name: &str, task: Task) -> Option<Self> {
        let planner = PlannerConfig::preset_for(name, task)?;
        let max_skills = match (name, task) {
            ("paper", _) => 8,
            (_, Task::Pushing) => 6,
            _ => 4,
        };
        Some(Self { planner, max_skills, ..Self::default() })
    }
}

/// Which model the planner predicts with.
#[derive(Clone, Copy)]
pub enum Dynamics<'m> {
    /// A learned world model.
    Model(&'m DpiNet),
    /// The plant's own simulator (known dynamics).
    Simulator,
}

/// CD, EMD and their sum.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Distances {
    /// Chamfer distance (m).
    pub cd: f64,
    /// Earth mover's distance (m).
    pub emd: f64,
    /// Their sum, the planning cost J.
    pub total: f64,
}

impl Distances {
    /// Of `object` against `target`.
    pub fn between(object: &[[f32; 3]], target: &[[f32; 3]]) -> Result<Self> {
        let cd = chamfer(object, target)? as f64;
        let emd = emd(object, target, None)?.0 as f64;
        Ok(Self { cd, emd, total: cd + emd })
    }
}

/// One skill carried out in the plant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExecutedSkill {
    /// As planned.
    pub placement: SkillPlacement,
    /// As carried out (slowed down where the simulator needs it).
    pub params: SkillParams,
    /// How far the hand was raised over clay the observation missed (m).
    pub lift: f64,
    /// False where the hand could not be placed at all (skipped).
    pub done: bool,
}

/// One planning update and what it led to.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UpdateRecord {
    /// Index of the update.
    pub update: usize,
    /// The planner's result.
    pub plan: PlanUpdate,
    /// Skills carried out.
    pub executed: Vec<ExecutedSkill>,
    /// The observed state's distances after them.
    pub after: Distances,
}

/// Why a closed-loop run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Ending {
    /// CD + EMD fell below the success threshold.
    Success,
    /// The skill budget was spent.
    Budget,
    /// No plan was predicted to improve on doing nothing for `patience` updates.
    NoImprovement,
    /// The stop flag was set.
    Stopped,
}

impl Ending {
    /// Why a loop ended, in order of precedence: stopped, reached, out of patience, out of budget.
    pub fn of(stopped: bool, success: bool, out_of_patience: bool) -> Self {
        if stopped {
            Self::Stopped
        } else if success {
            Self::Success
        } else if out_of_patience {
            Self::NoImprovement
        } else {
            Self::Budget
        }
    }
}

/// What a closed-loop run did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClosedLoopReport {
    /// Distances at the start.
    pub start: Distances,
    /// Distances at the end.
    pub end: Distances,
    /// Whether the end is below the success threshold.
    pub success: bool,
    /// Model steps carried out in the plant.
    pub steps: usize,
    /// Per planning update.
    pub updates: Vec<UpdateRecord>,
    /// Whether the stop flag ended the run.
    pub stopped: bool,
    /// Why the run ended.
    pub ending: Ending,
    /// The executed trajectory: one episode per skill (hand and clay per step).
    #[serde(skip)]
    pub episodes: Vec<EpisodeData>,
}

/// Runs the closed loop on `scene` toward `target` (as many points as the
/// scene's tracked object particles). `stop` is checked between updates;
/// `on_update` is called after each.
pub fn closed_loop(
    scene: &mut ReshapingScene<'_>,
    dynamics: Dynamics<'_>,
    target: &[[f32; 3]],
    config: &ClosedLoopConfig,
    stop: &AtomicBool,
    on_update: &mut dyn FnMut(&UpdateRecord),
) -> Result<ClosedLoopReport> {
    config.planner.validate()?;
    let setup = scene.setup();
    let start = Distances::between(&scene.object_particles(), target)?;
    let mut report = ClosedLoopReport {
        start,
        end: start,
        success: start.total < config.success_threshold,
        steps: 0,
        updates: Vec::new(),
        stopped: false,
        ending: Ending::Budget,
        episodes: Vec::new(),
    };
    let mut warm: Option<WarmStart> = None;
    let mut skills = 0;
    let mut idle = 0;
    while !report.success && skills < config.max_skills && idle < config.patience.max(1) {
        if stop.load(Ordering::Relaxed) {
            report.stopped = true;
            break;
        }
        let update = report.updates.len();
        let (plan, carry) = match dynamics {
            Dynamics::Model(model) => {
                let predictor = ModelPredictor::new(setup, model, scene.object_particles());
                plan_update(&config.planner, &predictor, target, warm.as_ref(), update as u64)?
            }
            Dynamics::Simulator => {
                let predictor = SimPredictor::new(scene);
                plan_update(&config.planner, &predictor, target, warm.as_ref(), update as u64)?
            }
        };
        let mut executed = Vec::new();
        // Doing nothing is a candidate too: carry out only plans predicted to beat it.
        let improves = plan.cost < plan.current_cost;
        idle = if improves { 0 } else { idle + 1 };
        let budget = if improves { config.planner.execute.min(config.max_skills - skills) } else { 0 };
        for placement in plan.placements.iter().take(budget) {
            let observed = scene.object_particles();
            let placed = place_skill(setup, &Obstacle::Cloud(&observed), placement, config.planner.space.steps)?;
            let (hand, set, c) = (setup.hand(), &setup.hand_particles, setup.config());
            let step_dt = c.solver.dt * c.substeps_per_step as f64;
            let mut episode = EpisodeData::new(
                hand,
                set,
                Task::Reshaping,
                c.n_object,
                step_dt,
                config.planner.seed,
                placed.targets.len() + 1,
            );
            let lift = execute_skill(scene, &placed, &mut |s, target| {
                episode.record(hand, set, s.q(), target, s.object_particles())?;
                Ok(())
            })?;
            skills += 1;
            if let Some(lift) = lift {
                let q = scene.q().to_vec();
                episode.record(hand, set, &q, &q, scene.object_particles())?;
                report.steps += placed.targets.len();
                episode.frames = (placed.targets.len() * c.substeps_per_step) as u64;
                episode.info.params = serde_json::json!({
                    "source": "dexwm plan (closed loop)",
                    "update": update,
                    "placement": placement,
                    "skill": placed.params,
                    "lift": lift,
                    "final_step_has_no_action": true,
                });
                report.episodes.push(episode);
            }
            executed.push(ExecutedSkill {
                placement: *placement,
                params: placed.params,
                lift: lift.unwrap_or(0.0),
                done: lift.is_some(),
            });
        }
        let after = Distances::between(&scene.object_particles(), target)?;
        report.end = after;
        report.success = after.total < config.success_threshold;
        let record = UpdateRecord { update, plan, executed, after };
        on_update(&record);
        report.updates.push(record);
        warm = Some(carry);
    }
    report.ending = Ending::of(report.stopped, report.success, idle >= config.patience.max(1));
    Ok(report)
}
