#![doc = include_str!("../README.md")]

mod collect;
mod error;
mod push_sampler;
mod pushing;

pub use collect::{CollectReport, EpisodeData, collect_pushing, pushing_episode};
pub use error::{Result, SimError};
pub use push_sampler::{PushEpisodePlan, PushSampler};
pub use pushing::{PushingConfig, PushingScene, PushingSetup, point};
