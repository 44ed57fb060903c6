#![doc = include_str!("../README.md")]

mod error;
mod fps;
mod ply;

pub use error::{CloudError, Result};
pub use fps::farthest_point_sampling;
pub use ply::{Cloud, PlyEncoding, parse_ply, read_ply, write_ply};
