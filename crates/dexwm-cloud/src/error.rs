//! The one error type of dexwm-cloud.

use std::path::PathBuf;

/// What can go wrong reading or writing a point cloud; each variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum CloudError {
    /// The operating system refused a read or write.
    #[error("{path}: {source}")]
    Io {
        /// File being read or written.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// A PLY file is malformed (or a cloud cannot be written as one).
    #[error("{path}: PLY {place}: {reason}")]
    Ply {
        /// File being read or written.
        path: PathBuf,
        /// Where in the file: a header line, the body or a vertex.
        place: String,
        /// What is wrong.
        reason: String,
    },
}

/// Result with [`CloudError`].
pub type Result<T, E = CloudError> = std::result::Result<T, E>;

impl CloudError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), source }
    }
}
