#![doc = include_str!("../README.md")]

pub mod bf16;
mod config;
mod error;
pub mod gate;
mod graph;
mod model;
pub mod nn;
mod rigid;
pub mod simd;
pub mod train;

pub use config::DpiConfig;
pub use error::{GraphError, Result};
pub use graph::{Edges, GraphScratch, group_by_target, radius_graph};
pub use model::{DpiNet, EDGE_BLOCK, EDGE_INPUTS, NODE_INPUTS, ObjectCache, Precision, Workspace, node_inputs};
pub use rigid::project_planar_rigid;
