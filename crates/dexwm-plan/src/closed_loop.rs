//! The closed loop of both tasks: observe the object, plan with a model,
//! carry out the first skills in the plant, observe again, until the target
//! is reached or the skill budget is spent. What differs between tasks and
//! plants (the simulator of either task; hardware) is behind [`Plant`].

use crate::cost::{chamfer, emd};
use crate::error::{PlanError, Result};
use crate::planner::{PlanUpdate, PlannerConfig, WarmStart, plan_update_ensemble, plan_update_in};
use crate::predictor::{ModelPredictor, Placer, Predictor};
use crate::space::ActionSpace;
use dexwm_data::Task;
use dexwm_graph::DpiNet;
use dexwm_sim::EpisodeData;
use serde::{Deserialize, Serialize};
use std::fmt::Debug;
use std::sync::atomic::{AtomicBool, Ordering};

/// The paper's success threshold on CD + EMD (m).
pub const SUCCESS_THRESHOLD: f64 = 0.0125;

/// The default least predicted improvement (m): the spread of the same-shape
/// floor between samplings of one block (0.0111 to 0.0117, `crates/dexwm-plan/tests/targets.rs`),
/// so that the loop does not act on a predicted change the metric cannot resolve.
pub const MIN_IMPROVEMENT: f64 = 0.0005;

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
    /// cost of doing nothing by the margin of [`Acceptance`]; after this many
    /// updates in a row without such a plan (each with fresh samples) the loop ends.
    pub patience: usize,
    /// Least predicted improvement (m of CD + EMD) for a plan to be carried out:
    /// by default [`MIN_IMPROVEMENT`].
    pub min_improvement: f64,
    /// Whether the margin grows to the largest error of the model's predictions
    /// seen so far in the run: a plan predicted to improve by less than the
    /// model has been wrong by is not trusted.
    pub margin_from_model_error: bool,
    /// Whether predicted gains are discounted by the run's realised ratio:
    /// the gain the plans carried out so far achieved over the gain they were
    /// predicted to achieve (at most 1; a trust-region ratio). A model that
    /// has delivered a third of what it promised must promise three times the
    /// margin; one whose plans made things worse is not trusted again.
    pub discount_by_realised_gain: bool,
}

impl Default for ClosedLoopConfig {
    fn default() -> Self {
        Self {
            planner: PlannerConfig::default(),
            max_skills: 4,
            success_threshold: SUCCESS_THRESHOLD,
            patience: 2,
            min_improvement: MIN_IMPROVEMENT,
            margin_from_model_error: true,
            discount_by_realised_gain: true,
        }
    }
}

/// Which plans the loop carries out: those predicted to beat doing nothing by
/// a margin, the configured least improvement or, where enabled, the largest
/// error of the run's predictions so far (predicted against observed cost of
/// the plans carried out in full), the predicted gain discounted, where
/// enabled, by the share of predicted gains the run has realised. With known
/// dynamics the error is zero and the share one.
///
/// The error counts both ways: a model that predicted a pinch to end at 0.031
/// where it ended at 0.015 is as unreliable for the next, smaller gain as one
/// that over-promised. Counting only over-promises let the embedded ensemble
/// act on such gains toward targets the skills can reach, and its second
/// skills took two of three trials from 0.0154 to 0.0167 and from 0.0159 to
/// 0.0224 (docs/planning.md, "Targets the skills can reach").
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Acceptance {
    /// The configured least improvement (m).
    pub min_improvement: f64,
    /// Whether the margin follows the model's error.
    pub from_model_error: bool,
    /// Whether predicted gains are discounted by [`Acceptance::realised_ratio`].
    pub discount: bool,
    /// Largest |predicted − observed| cost of a plan carried out in full (m).
    pub model_error: f64,
    /// Sum of the gains predicted for the plans carried out in full (m).
    pub predicted_gain: f64,
    /// Sum of the gains those plans realised (m; negative where they made things worse).
    pub realised_gain: f64,
}

impl Acceptance {
    /// The rule of `config`, no error seen yet.
    pub fn of(config: &ClosedLoopConfig) -> Self {
        Self {
            min_improvement: config.min_improvement,
            from_model_error: config.margin_from_model_error,
            discount: config.discount_by_realised_gain,
            model_error: 0.0,
            predicted_gain: 0.0,
            realised_gain: 0.0,
        }
    }

    /// The share of its predicted gains the run has realised, at most 1 (1
    /// before any plan was carried out, or without the discount).
    pub fn realised_ratio(&self) -> f64 {
        if !self.discount || self.predicted_gain <= 0.0 {
            1.0
        } else {
            (self.realised_gain / self.predicted_gain).min(1.0)
        }
    }

    /// The predicted improvement a plan needs (m); `None` once the run's plans
    /// have realised no gain, when none is trusted.
    pub fn margin(&self) -> Option<f64> {
        let margin =
            if self.from_model_error { self.min_improvement.max(self.model_error) } else { self.min_improvement };
        let ratio = self.realised_ratio();
        (ratio > 0.0).then(|| margin / ratio)
    }

    /// Whether a plan predicted to cost `predicted` from `current` is carried out.
    pub fn accepts(&self, predicted: f64, current: f64) -> bool {
        self.margin().is_some_and(|margin| predicted < current - margin)
    }

    /// Records a plan carried out in full: the cost before it, its predicted and the observed cost.
    pub fn observe(&mut self, current: f64, predicted: f64, observed: f64) {
        let error = (predicted - observed).abs();
        if error.is_finite() {
            self.model_error = self.model_error.max(error);
        }
        let (gain, realised) = (current - predicted, current - observed);
        if gain.is_finite() && realised.is_finite() {
            self.predicted_gain += gain;
            self.realised_gain += realised;
        }
    }
}

impl ClosedLoopConfig {
    /// Refuses a planner that cannot run and a margin that is not a length.
    pub fn validate(&self) -> Result<()> {
        self.planner.validate()?;
        if !(self.min_improvement.is_finite() && self.min_improvement >= 0.0) {
            return Err(PlanError::Config(format!(
                "min_improvement must be a non-negative CD + EMD (m), got {}",
                self.min_improvement
            )));
        }
        Ok(())
    }

    /// A preset by name for `task` (see [`PlannerConfig::preset_for`]) with its
    /// budget: quick, 4 reshaping skills or 6 pushes; middle, 6 skills or 6
    /// pushes; paper, 8.
    pub fn preset(name: &str, task: Task) -> Option<Self> {
        let planner = PlannerConfig::preset_for(name, task)?;
        let max_skills = match (name, task) {
            ("paper", _) => 8,
            (_, Task::Pushing) | ("middle", _) => 6,
            _ => 4,
        };
        Some(Self { planner, max_skills, ..Self::default() })
    }
}

/// Which model the planner predicts with (either task).
#[derive(Clone, Copy)]
pub enum Dynamics<'m> {
    /// A learned world model, or an ensemble of them: the planner scores a
    /// candidate by the mean of their predicted costs and the loop acts on the
    /// least optimistic of them.
    Model(&'m [DpiNet]),
    /// The plant's own simulator (known dynamics).
    Simulator,
}

impl std::fmt::Debug for Dynamics<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Dynamics::{}({} members)", self.name(), self.members())
    }
}

impl Dynamics<'_> {
    /// `"model"` or `"simulator"`, as `dexwm plan --dynamics` spells it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Model(_) => "model",
            Self::Simulator => "simulator",
        }
    }

    /// What the models' dense layers compute in (f32 or bf16; none for the simulator).
    pub fn precision(&self) -> Option<dexwm_graph::Precision> {
        match self {
            Self::Model(models) => models.first().map(DpiNet::precision),
            Self::Simulator => None,
        }
    }

    /// How many learned models predict (0 for the simulator).
    pub fn members(&self) -> usize {
        match self {
            Self::Model(models) => models.len(),
            Self::Simulator => 0,
        }
    }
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

/// A run scored with more particles than the model tracks: the start and
/// the end of the object's whole cloud, each reduced by farthest-point
/// sampling to the dense target's points, against that target. Two samplings
/// of one shape differ less at more points (a letter's floor is about 0.0125
/// at 300 points and 0.008 at 1,000), so this tells shapes apart that the
/// 300-particle cost cannot; the success threshold stays on the latter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DenseScore {
    /// Points of each cloud.
    pub points: usize,
    /// At the start.
    pub start: Distances,
    /// At the end.
    pub end: Distances,
}

impl DenseScore {
    /// `start` and `end` (whole clouds, at least as many points as `target`) against `target`.
    pub fn between(start: &[[f32; 3]], end: &[[f32; 3]], target: &[[f32; 3]]) -> Result<Self> {
        let n = target.len();
        let reduce = |cloud: &[[f32; 3]], what: &str| -> Result<Vec<[f32; 3]>> {
            if cloud.len() < n {
                return Err(PlanError::Input(format!(
                    "dense score: the {what} object has {} particles, the dense target {n}",
                    cloud.len()
                )));
            }
            Ok(dexwm_kin::farthest_point_sampling(cloud, n, 0).into_iter().map(|i| cloud[i]).collect())
        };
        Ok(Self {
            points: n,
            start: Distances::between(&reduce(start, "start")?, target)?,
            end: Distances::between(&reduce(end, "end")?, target)?,
        })
    }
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

/// What the loop asks of the world it acts in: observe the object, place and
/// carry out a skill (recording what happened), and, where the plant is a
/// simulator, predict with its own dynamics. The reshaping and pushing
/// simulators implement it; a hardware plant would too.
pub trait Plant {
    /// The task's action space.
    type Space: ActionSpace;
    /// How the task places its skills against an observed object.
    type Placer: Placer<Placement = PlacementOf<Self>>;
    /// The plant's own dynamics as a predictor (known dynamics).
    type Simulator<'s>: Predictor<Placement = PlacementOf<Self>>
    where
        Self: 's;
    /// What the loop records of one skill carried out.
    type Executed: Clone + Debug + PartialEq + Serialize + Carried + Send;
    /// Where the object is: the box's pose, the clay's centroid and extent.
    type Pose: Copy + Debug + PartialEq + Serialize + Send;

    /// The task.
    const TASK: Task;

    /// The task's space in `config`.
    fn space(config: &PlannerConfig) -> &Self::Space;

    /// The task's placement of skills.
    fn placer(&self) -> &Self::Placer;

    /// The object particles as observed now.
    fn observe(&self) -> Vec<[f32; 3]>;

    /// Every particle of the object, where the plant has more than it observes
    /// for the model (the simulator's whole clay), for [`DenseScore`].
    fn dense_object(&self) -> Option<Vec<[f32; 3]>> {
        None
    }

    /// Where `object` (observed, predicted or a target) is.
    fn pose(&self, object: &[[f32; 3]]) -> Result<Self::Pose>;

    /// The plant's own dynamics from its current state.
    fn simulator(&self) -> Result<Self::Simulator<'_>>;

    /// Places `placement` against the object as observed now and carries it out.
    fn execute(
        &mut self,
        placement: &PlacementOf<Self>,
        context: &ExecutionContext,
    ) -> Result<Execution<Self::Executed>>;
}

/// One skill of `P`'s space.
pub type PlacementOf<P> = <<P as Plant>::Space as ActionSpace>::Placement;

/// What a plant needs to know to carry out and record a skill.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExecutionContext {
    /// Model steps of the skill.
    pub steps: usize,
    /// Index of the planning update that chose it.
    pub update: usize,
    /// The planner's seed (recorded with the episode).
    pub seed: u64,
}

/// What carrying out one skill gave.
#[derive(Debug, Clone)]
pub struct Execution<E> {
    /// What the loop records of it.
    pub record: E,
    /// The recorded episode (hand and object per step); `None` where the skill could not be carried out.
    pub episode: Option<EpisodeData>,
    /// Model steps carried out.
    pub steps: usize,
}

/// Whether a record of an executed skill says it was carried out.
pub trait Carried {
    /// False where the plant skipped the skill.
    fn carried_out(&self) -> bool;

    /// One line for a terminal: what the skill did.
    fn describe(&self) -> String;
}

/// One planning update and what it led to.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UpdateRecord<Pl, Ex, Po> {
    /// Index of the update.
    pub update: usize,
    /// The planner's result.
    pub plan: PlanUpdate<Pl>,
    /// Skills carried out (or tried).
    pub executed: Vec<Ex>,
    /// The observed state's distances after them.
    pub after: Distances,
    /// Where the object is after them.
    pub pose: Po,
    /// The predicted improvement the next plan needs ([`Acceptance::margin`], m;
    /// `None` where the run's plans realised no gain and none is trusted).
    pub margin: Option<f64>,
    /// What the loop has learnt of its predictions so far, the margin's inputs.
    pub acceptance: Acceptance,
}

/// What a closed-loop run did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClosedLoopReport<Pl, Ex, Po> {
    /// Distances at the start.
    pub start: Distances,
    /// Distances at the end.
    pub end: Distances,
    /// Where the object was at the start and at the end.
    pub poses: [Po; 2],
    /// Whether the end is below the success threshold.
    pub success: bool,
    /// Model steps carried out in the plant.
    pub steps: usize,
    /// Per planning update.
    pub updates: Vec<UpdateRecord<Pl, Ex, Po>>,
    /// Whether the stop flag ended the run.
    pub stopped: bool,
    /// Why the run ended.
    pub ending: Ending,
    /// The executed trajectory: one episode per skill carried out (hand and object per step).
    #[serde(skip)]
    pub episodes: Vec<EpisodeData>,
}

impl<Pl, Ex: Carried, Po> ClosedLoopReport<Pl, Ex, Po> {
    /// Skills carried out in the plant (skipped ones not counted): one episode each.
    pub fn skills(&self) -> usize {
        self.updates.iter().flat_map(|u| &u.executed).filter(|e| e.carried_out()).count()
    }
}

/// The report of plant `P`.
pub type ReportOf<P> = ClosedLoopReport<PlacementOf<P>, <P as Plant>::Executed, <P as Plant>::Pose>;

/// The update record of plant `P`.
pub type UpdateOf<P> = UpdateRecord<PlacementOf<P>, <P as Plant>::Executed, <P as Plant>::Pose>;

/// One planning update on `plant` as observed now, predicting with
/// `dynamics`; `update` numbers the updates of a run (its random stream),
/// `warm` is the previous update's carry-over.
pub fn plan_on<P: Plant>(
    plant: &P,
    dynamics: Dynamics<'_>,
    config: &PlannerConfig,
    target: &[[f32; 3]],
    warm: Option<&WarmStart>,
    update: u64,
) -> Result<(PlanUpdate<PlacementOf<P>>, WarmStart)> {
    let space = P::space(config);
    match dynamics {
        Dynamics::Model(models) => {
            let observed = plant.observe();
            let members = models
                .iter()
                .map(|model| {
                    ModelPredictor::new(plant.placer(), model, observed.clone()).with_motion_gate(config.motion_gate)
                })
                .collect::<Result<Vec<_>>>()?;
            plan_update_ensemble(config, space, &members, target, warm, update)
        }
        Dynamics::Simulator => plan_update_in(config, space, &plant.simulator()?, target, warm, update),
    }
}

/// Runs the closed loop on `plant` toward `target` (as many points as the
/// plant's observed object particles). `stop` is checked between updates;
/// `on_update` is called after each.
pub fn closed_loop<P: Plant>(
    plant: &mut P,
    dynamics: Dynamics<'_>,
    target: &[[f32; 3]],
    config: &ClosedLoopConfig,
    stop: &AtomicBool,
    on_update: &mut dyn FnMut(&UpdateOf<P>),
) -> Result<ReportOf<P>> {
    config.validate()?;
    let space = P::space(&config.planner);
    let observed = plant.observe();
    let start = Distances::between(&observed, target)?;
    let pose = plant.pose(&observed)?;
    let mut report = ClosedLoopReport {
        start,
        end: start,
        poses: [pose, pose],
        success: start.total < config.success_threshold,
        steps: 0,
        updates: Vec::new(),
        stopped: false,
        ending: Ending::Budget,
        episodes: Vec::new(),
    };
    let mut warm: Option<WarmStart> = None;
    let mut acceptance = Acceptance::of(config);
    let (mut skills, mut idle) = (0, 0);
    while !report.success && skills < config.max_skills && idle < config.patience.max(1) {
        if stop.load(Ordering::Relaxed) {
            report.stopped = true;
            break;
        }
        let update = report.updates.len();
        let (plan, carry) = plan_on(plant, dynamics, &config.planner, target, warm.as_ref(), update as u64)?;
        // Doing nothing is a candidate too: carry out only plans that every member
        // predicts to beat it by more than the models have been wrong by.
        let improves = acceptance.accepts(plan.worst_cost(), plan.current_cost);
        idle = if improves { 0 } else { idle + 1 };
        let budget = if improves { config.planner.execute.min(config.max_skills - skills) } else { 0 };
        let context = ExecutionContext { steps: space.steps(), update, seed: config.planner.seed };
        let mut executed = Vec::new();
        for placement in plan.placements.iter().take(budget) {
            let done = plant.execute(placement, &context)?;
            skills += 1;
            report.steps += done.steps;
            report.episodes.extend(done.episode);
            executed.push(done.record);
        }
        let observed = plant.observe();
        let after = Distances::between(&observed, target)?;
        let pose = plant.pose(&observed)?;
        report.end = after;
        report.poses[1] = pose;
        report.success = after.total < config.success_threshold;
        // What the executed skills were predicted to give (the least optimistic
        // member, as the acceptance judged) against what they gave.
        if executed.len() == config.planner.execute && executed.iter().all(|e| e.carried_out()) {
            acceptance.observe(plan.current_cost, plan.worst_executed_cost(), after.total);
        }
        let margin = acceptance.margin();
        let record = UpdateRecord { update, plan, executed, after, pose, margin, acceptance };
        on_update(&record);
        report.updates.push(record);
        warm = Some(carry);
    }
    report.ending = Ending::of(report.stopped, report.success, idle >= config.patience.max(1));
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_grow_from_quick_to_paper_and_unknown_names_are_none() {
        for task in [Task::Reshaping, Task::Pushing] {
            let work = |name: &str| {
                let c = ClosedLoopConfig::preset(name, task).unwrap();
                c.validate().unwrap();
                c.planner.predicted_skills()
            };
            let [quick, middle, paper] = PlannerConfig::PRESETS.map(work);
            assert!(quick < middle && middle < paper, "{task:?}: {quick} {middle} {paper}");
            assert!(ClosedLoopConfig::preset("fast", task).is_none());
        }
        let middle = ClosedLoopConfig::preset("middle", Task::Reshaping).unwrap();
        let p = &middle.planner;
        assert_eq!((p.samples, p.horizon, p.iterations, p.keep), (160, 2, 6, 0.5));
        // As many skill rollouts as 120 samples without halving: 160 first skills and 80 second ones.
        assert_eq!(p.predicted_skills(), PlannerConfig { samples: 120, keep: 1.0, ..p.clone() }.predicted_skills());
        assert_eq!(p.predicted_skills(), (160 + 80) * 6);
        assert_eq!(middle.max_skills, 6);
    }

    #[test]
    fn the_margin_grows_to_the_largest_model_error_seen() {
        let rule = Acceptance::of(&ClosedLoopConfig::default());
        // No error seen: a predicted improvement of at least MIN_IMPROVEMENT will do.
        assert!(rule.accepts(0.0214, 0.0220));
        assert!(!rule.accepts(0.0218, 0.0220), "0.0002 is below the metric's resolution");
        assert!(!rule.accepts(0.0220, 0.0220));
        // A plan predicted at 0.0216 ended at 0.0223: the model was 0.0007 wrong.
        let config = ClosedLoopConfig { discount_by_realised_gain: false, ..Default::default() };
        let mut rule = Acceptance::of(&config);
        rule.observe(0.0220, 0.0216, 0.0223);
        assert!((rule.margin().unwrap() - 0.0007).abs() < 1e-12);
        assert!(!rule.accepts(0.0219, 0.0223), "0.0004 predicted is within the model's error");
        assert!(rule.accepts(0.0213, 0.0223));
        // A smaller error later does not shrink the margin; NaN is ignored.
        rule.observe(0.0223, 0.0200, 0.0201);
        rule.observe(0.0201, f64::NAN, 0.02);
        assert!((rule.margin().unwrap() - 0.0007).abs() < 1e-12);
        // The configured floor holds; without the model-error rule only it counts.
        let config = ClosedLoopConfig {
            min_improvement: 0.001,
            margin_from_model_error: false,
            discount_by_realised_gain: false,
            ..Default::default()
        };
        let mut fixed = Acceptance::of(&config);
        fixed.observe(0.01, 0.0, 0.01);
        assert_eq!(fixed.margin(), Some(0.001));
        assert!(!fixed.accepts(0.0215, 0.0223) && fixed.accepts(0.0212, 0.0223));
        // A margin that is not a length is refused.
        for bad in [-0.001, f64::NAN] {
            let config = ClosedLoopConfig { min_improvement: bad, ..Default::default() };
            assert!(config.validate().unwrap_err().to_string().contains("min_improvement"));
        }
        ClosedLoopConfig::default().validate().unwrap();
    }

    #[test]
    fn predicted_gains_are_discounted_by_the_share_the_run_realised() {
        let mut rule = Acceptance::of(&ClosedLoopConfig { margin_from_model_error: false, ..Default::default() });
        assert_eq!(rule.realised_ratio(), 1.0);
        assert!(rule.accepts(0.0214, 0.0220), "nothing carried out yet: the gain is taken as predicted");
        // Predicted 0.0300 -> 0.0260, realised 0.0300 -> 0.0290: a quarter of the gain.
        rule.observe(0.0300, 0.0260, 0.0290);
        assert!((rule.realised_ratio() - 0.25).abs() < 1e-9);
        assert!((rule.margin().unwrap() - 4.0 * MIN_IMPROVEMENT).abs() < 1e-12);
        assert!(!rule.accepts(0.0275, 0.0290), "0.0015 predicted is 0.000375 expected");
        assert!(rule.accepts(0.0265, 0.0290));
        // Known dynamics realises what it predicts: no discount, never above 1.
        let mut exact = Acceptance::of(&ClosedLoopConfig::default());
        exact.observe(0.0300, 0.0260, 0.0260);
        exact.observe(0.0260, 0.0250, 0.0249);
        assert_eq!(exact.realised_ratio(), 1.0);
        // A run whose plans made things worse trusts no predicted gain.
        rule.observe(0.0290, 0.0250, 0.0330);
        assert!(rule.realised_ratio() < 0.0 && rule.margin().is_none());
        assert!(!rule.accepts(0.0, 0.0330));
        // Without the discount only the margin counts.
        let mut plain = Acceptance::of(&ClosedLoopConfig { discount_by_realised_gain: false, ..Default::default() });
        plain.observe(0.0300, 0.0260, 0.0330);
        assert_eq!(plain.realised_ratio(), 1.0);
    }
}
