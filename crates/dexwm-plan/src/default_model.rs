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

/// The default reshaping ensemble, by name: the first model, two trained on
/// data of the simulator with the hand-speed cap (skills at up to 1 m/s,
/// contact over the whole footprint), from scratch and by fine-tuning the
/// first, and `reshaping_capped` fine-tuned on skills chained four to a clay,
/// the worked clay a closed loop plans from after its first skill
/// (docs/models.md).
pub const DEFAULT_RESHAPING_ENSEMBLE: [(&str, &[u8]); 4] = [
    ("reshaping", DEFAULT_RESHAPING_MODEL),
    ("reshaping_capped", include_bytes!("../../../models/reshaping_capped.safetensors")),
    ("reshaping_capped_finetuned", include_bytes!("../../../models/reshaping_capped_finetuned.safetensors")),
    ("reshaping_chain", include_bytes!("../../../models/reshaping_chain.safetensors")),
];

/// The embedded default reshaping ensemble, [`default_reshaping_model`] first.
pub fn default_reshaping_models() -> Result<Vec<DpiNet>> {
    DEFAULT_RESHAPING_ENSEMBLE
        .iter()
        .map(|(name, bytes)| {
            Ok(DpiNet::from_safetensors(bytes, Path::new(&format!("<embedded default model {name}>")))?)
        })
        .collect()
}

/// `models/pushing.safetensors`, trained by the project's own pipeline.
pub const DEFAULT_PUSHING_MODEL: &[u8] = include_bytes!("../../../models/pushing.safetensors");

/// The embedded default pushing model.
pub fn default_pushing_model() -> Result<DpiNet> {
    Ok(DpiNet::from_safetensors(DEFAULT_PUSHING_MODEL, Path::new("<embedded default pushing model>"))?)
}
