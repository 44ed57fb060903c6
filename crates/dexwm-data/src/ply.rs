//! PLY I/O of [`dexwm_cloud`] with this crate's error type.

use crate::error::Result;
use dexwm_cloud::{Cloud, PlyEncoding};
use std::path::Path;

/// Reads a PLY file (see [`dexwm_cloud::read_ply`]).
pub fn read_ply(path: impl AsRef<Path>) -> Result<Cloud> {
    Ok(dexwm_cloud::read_ply(path)?)
}

/// Parses PLY bytes; `path` only names the source in errors.
pub fn parse_ply(bytes: &[u8], path: &Path) -> Result<Cloud> {
    Ok(dexwm_cloud::parse_ply(bytes, path)?)
}

/// Writes a PLY file (see [`dexwm_cloud::write_ply`]).
pub fn write_ply(path: impl AsRef<Path>, cloud: &Cloud, encoding: PlyEncoding) -> Result<()> {
    Ok(dexwm_cloud::write_ply(path, cloud, encoding)?)
}
