#![doc = include_str!("../README.md")]

mod assignment;
mod closed_loop;
mod cost;
mod default_model;
mod error;
mod figures;
mod hardware;
mod optimizer;
mod planner;
mod predictor;
mod pushing;
mod reshaping;
mod run_files;
mod space;
mod summary;
mod targets;

pub use assignment::{Assignment, solve};
pub use closed_loop::{
    Acceptance, Carried, ClosedLoopConfig, ClosedLoopReport, DenseScore, Distances, Dynamics, Ending, Execution,
    ExecutionContext, MIN_IMPROVEMENT, PlacementOf, Plant, ReportOf, SUCCESS_THRESHOLD, UpdateOf, UpdateRecord,
    closed_loop, plan_on,
};
pub use cost::{cd_emd_batch, chamfer, closest_distance, cost_matrix, emd, hausdorff};
pub use default_model::{
    DEFAULT_PUSHING_MODEL, DEFAULT_RESHAPING_ENSEMBLE, DEFAULT_RESHAPING_MODEL, default_pushing_model,
    default_reshaping_model, default_reshaping_models,
};
pub use error::{PlanError, Result};
pub use figures::{Layer, draw_height_maps, draw_views};
pub use hardware::{Hardware, HardwareConfig, HardwarePlant, NoSimulator};
pub use optimizer::{MIN_SKILL_PROBABILITY, MIN_STD, Optimizer, SkillDistribution, refit};
pub use planner::{
    IterationStats, PlanUpdate, PlannerConfig, WarmStart, cost, plan_update, plan_update_ensemble, plan_update_in,
};
pub use predictor::{JointMotion, ModelPredictor, ModelScratch, Placer, Predictor, Timing};
pub use pushing::{BoxPose, PushingSimPredictor, fit_box_pose};
pub use reshaping::{ClayPose, ExecutedSkill, ReshapingSimPredictor, TOUCH_DISTANCE};

/// The report of a reshaping run.
pub type ReshapingReport = ClosedLoopReport<dexwm_sim::SkillPlacement, ExecutedSkill, ClayPose>;
/// The report of a pushing run.
pub type PushingReport = ClosedLoopReport<dexwm_sim::PushPlacement, dexwm_sim::PushPlacement, BoxPose>;
/// One update of a reshaping run.
pub type ReshapingUpdate = UpdateRecord<dexwm_sim::SkillPlacement, ExecutedSkill, ClayPose>;
/// One update of a pushing run.
pub type PushingUpdate = UpdateRecord<dexwm_sim::PushPlacement, dexwm_sim::PushPlacement, BoxPose>;
pub use run_files::{RUN_FILES, RunFiles, write_run};
pub use space::{ActionSpace, PARAMS_PER_SKILL, PushSpace, SkillChoice, SkillSpace, YAW0, wrap_unit};
pub use summary::{RunInfo, RunSummary};
pub use targets::{
    FLOOR_SPACINGS, LETTERS, LetterConfig, RandomTarget, RandomTargets, ReachableTarget, letter, letter_floor,
    random_reachable, reachable, read_target,
};
