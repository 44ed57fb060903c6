//! The embedded default world models, so that planning works on a fresh
//! clone with no other file (their training commands are in the README).

use crate::error::Result;
use dexwm_graph::DpiNet;
use std::path::Path;

/// `models/reshaping.safetensors`, trained by the project's own pipeline.
pub const DEFAULT_RESHAPING_MODEL: &[u8] = include_bytes!("../../../models/reshaping.safetensors");

/// The embedded default reshaping model.
pub fn default_reshaping_model() -> Result<DpiNet> {
    Ok(DpiNet::from_safetensors(DEFAULT_RESHAPING_MODEL, Path::new("<embedded default reshaping model>"))?)
}

/// `models/pushing.safetensors`, trained by the project's own pipeline.
pub const DEFAULT_PUSHING_MODEL: &[u8] = include_bytes!("../../../models/pushing.safetensors");

/// The embedded default pushing model.
pub fn default_pushing_model() -> Result<DpiNet> {
    Ok(DpiNet::from_safetensors(DEFAULT_PUSHING_MODEL, Path::new("<embedded default pushing model>"))?)
}
