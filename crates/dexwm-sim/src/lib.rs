#![doc = include_str!("../README.md")]

mod collect;
mod collect_file;
mod colliders;
mod error;
pub mod mpm;
pub mod number_or_false;
mod pseudo_real;
mod push_placement;
mod push_sampler;
mod pushing;
mod reshape_sampler;
mod reshaping;
mod skill_placement;
mod start;
pub mod svd3;

pub use collect::{
    CollectReport, EpisodeData, collect_episodes, collect_pushing, collect_reshaping, pushing_episode, reshaping_clay,
    reshaping_episode, reshaping_episode_observed,
};
pub use collect_file::{CollectConfig, CollectJob, FileReport, collect_file};
pub use error::{Result, SimError};
pub use pseudo_real::{PseudoRealConfig, default_rig, observe, render_frames};
pub use push_placement::{PushPlacement, PushPlan, place_push};
pub use push_sampler::{PushEpisodePlan, PushSampler};
pub use pushing::{PushingConfig, PushingScene, PushingSetup};
pub use reshape_sampler::{
    CloudBounds, FOOTPRINT_MARGIN, Footprint, ReshapeSampler, STROKE_CURL, STROKE_DEPTH, STROKE_TRAVEL,
};
pub use reshaping::{
    DEFAULT_MAX_HAND_SPEED, MAX_CELLS_PER_SUBSTEP, PLACE_LIFT_STEP, ReshapingConfig, ReshapingScene, ReshapingSetup,
    UnitCube,
};
pub use skill_placement::{
    CLOUD_CONTACT_MARGIN, MAX_PLACEMENT_LIFT, Obstacle, OnStep, ReshapePlan, SkillPlacement, fastest_step, peak_speed,
    place_skill,
};
pub use start::{START_HEIGHT, start_q};
