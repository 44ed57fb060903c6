#![doc = include_str!("../README.md")]

mod episode;
mod error;
pub mod format;
pub mod perception;
mod ply;
mod reader;
mod records;
mod scene;
mod writer;

pub use dexwm_cloud::{Cloud, PlyEncoding, farthest_point_sampling};
pub use episode::{Domain, Episode, EpisodeInfo, StepArray, StepRecord, Task, as_flat, as_points};
pub use error::{DataError, Result};
pub use format::EpisodeSpan;
pub use ply::{parse_ply, read_ply, write_ply};
pub use reader::{AttachmentData, DatasetReader, EpisodeEntry};
pub use scene::{Transform, write_scene};
pub use writer::{DatasetWriter, FinishReport};
