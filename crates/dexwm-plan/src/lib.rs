#![doc = include_str!("../README.md")]

mod assignment;
mod closed_loop;
mod cost;
mod default_model;
mod error;
mod optimizer;
mod planner;
mod predictor;
mod pushing;
mod space;
mod targets;

pub use assignment::{Assignment, solve};
pub use closed_loop::{
    ClosedLoopConfig, ClosedLoopReport, Distances, Dynamics, Ending, ExecutedSkill, SUCCESS_THRESHOLD, UpdateRecord,
    closed_loop,
};
pub use cost::{cd_emd_batch, chamfer, cost_matrix, emd};
pub use default_model::{
    DEFAULT_PUSHING_MODEL, DEFAULT_RESHAPING_MODEL, default_pushing_model, default_reshaping_model,
};
pub use error::{PlanError, Result};
pub use optimizer::{MIN_SKILL_PROBABILITY, MIN_STD, Optimizer, SkillDistribution, refit};
pub use planner::{IterationStats, PlanUpdate, PlannerConfig, WarmStart, cost, plan_update, plan_update_in};
pub use predictor::{MAX_PLACEMENT_LIFT, ModelPredictor, ModelScratch, Predictor, SimPredictor, Timing, execute_skill};
pub use pushing::{
    BoxPose, PushDynamics, PushLoopReport, PushModelPredictor, PushSimPredictor, PushUpdateRecord, fit_box_pose,
    push_closed_loop,
};
pub use space::{ActionSpace, PARAMS_PER_SKILL, PushSpace, SkillChoice, SkillSpace, YAW0, wrap_unit};
pub use targets::{LETTERS, LetterConfig, ReachableTarget, letter, reachable};
