//! The one error type of dexwm-graph.

use std::path::PathBuf;

/// What can go wrong loading a model or running it.
#[derive(Debug, thiserror::Error)]
pub enum GraphError {
    /// The weights file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The file is not a valid safetensors file or has no usable config.
    #[error("{path}: {reason}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A model configuration that makes no model.
    #[error("model configuration: {0}")]
    Config(String),
    /// A tensor the architecture needs is absent.
    #[error("{path}: missing tensor {name:?}")]
    MissingTensor {
        /// The file.
        path: PathBuf,
        /// Its name in the PyTorch state_dict.
        name: String,
    },
    /// A tensor the architecture does not use.
    #[error("{path}: unexpected tensor {name:?} (not part of this architecture)")]
    ExtraTensor {
        /// The file.
        path: PathBuf,
        /// Its name.
        name: String,
    },
    /// A tensor of the wrong shape or dtype.
    #[error("{path}: tensor {name:?} has shape {found:?} ({dtype}), expected {expected:?} (F32)")]
    TensorShape {
        /// The file.
        path: PathBuf,
        /// Its name.
        name: String,
        /// Shape the architecture needs.
        expected: Vec<usize>,
        /// Shape in the file.
        found: Vec<usize>,
        /// Dtype in the file.
        dtype: String,
    },
    /// A precision this CPU or this model cannot run at.
    #[error("{0}")]
    Precision(String),
    /// Inputs of the wrong size or with non-finite values.
    #[error("{0}")]
    Input(String),
}

/// Result with [`GraphError`].
pub type Result<T, E = GraphError> = std::result::Result<T, E>;
