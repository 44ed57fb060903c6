#![doc = include_str!("../README.md")]

mod assignment;
mod cost;
mod error;

pub use assignment::{Assignment, solve};
pub use cost::{cd_emd_batch, chamfer, cost_matrix, emd};
pub use error::{PlanError, Result};
