//! The embedded default world model, so that planning works on a fresh
//! clone with no other file (its training commands are in the README).

use crate::error::Result;
use dexwm_graph::DpiNet;
use std::path::Path;

/// `models/reshaping.safetensors`, trained by the project's own pipeline.
pub const DEFAULT_RESHAPING_MODEL: &[u8] = include_bytes!("../../../models/reshaping.safetensors");

/// The embedded default reshaping model.
pub fn default_reshaping_model() -> Result<DpiNet> {
    Ok(DpiNet::from_safetensors(DEFAULT_RESHAPING_MODEL, Path::new("<embedded default reshaping model>"))?)
}
