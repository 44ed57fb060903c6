//! The one error type of dexwm-data.

use std::path::PathBuf;

/// Everything that can go wrong reading or writing dexwm data. Each variant
/// names the file and, where it applies, the episode, step or element.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The operating system refused a read or write.
    #[error("{path}: {source}")]
    Io {
        /// File being read or written.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The MCAP layer reported a malformed or unwritable file.
    #[error("{path}: MCAP: {source}")]
    Mcap {
        /// File being read or written.
        path: PathBuf,
        /// Underlying error.
        source: mcap::McapError,
    },
    /// The file is a valid MCAP file but not a dexwm dataset, or its dexwm
    /// records are inconsistent.
    #[error("{path}: not a readable dexwm dataset: {reason}")]
    Format {
        /// File being read.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A message could not be decoded with its schema.
    #[error("{path}: episode {episode} step {step} on {topic}: cannot decode: {reason}")]
    Decode {
        /// File being read.
        path: PathBuf,
        /// Topic of the message.
        topic: String,
        /// Episode index.
        episode: usize,
        /// Step index within the episode.
        step: usize,
        /// What the decoder said.
        reason: String,
    },
    /// A step of an episode has no message on a topic that every step needs.
    #[error("{path}: episode {episode} step {step}: no message on {topic}")]
    MissingMessage {
        /// File being read.
        path: PathBuf,
        /// Episode index.
        episode: usize,
        /// Step index within the episode.
        step: usize,
        /// Topic with no message.
        topic: &'static str,
    },
    /// An array has the wrong number of elements.
    #[error("{context}: {what}: expected {expected} values, found {found}")]
    WrongCount {
        /// Where: file, episode and step.
        context: String,
        /// Which array.
        what: &'static str,
        /// Count the episode header or the format requires.
        expected: usize,
        /// Count given.
        found: usize,
    },
    /// A coordinate or joint value is NaN or infinite.
    #[error("{context}: {what}[{index}] is not finite ({value})")]
    NonFinite {
        /// Where: file, episode and step.
        context: String,
        /// Which array.
        what: &'static str,
        /// Index of the first bad value.
        index: usize,
        /// The value itself.
        value: f32,
    },
    /// An episode or step index out of range.
    #[error("{path}: no {what} {index} (there are {count})")]
    OutOfRange {
        /// File being read.
        path: PathBuf,
        /// `"episode"` or `"step"`.
        what: &'static str,
        /// Index asked for.
        index: usize,
        /// How many there are.
        count: usize,
    },
    /// A call made in the wrong order (a step outside an episode, an episode
    /// inside another).
    #[error("{path}: {reason}")]
    Usage {
        /// File being written.
        path: PathBuf,
        /// What was wrong with the call.
        reason: String,
    },
    /// Perception could not make particles of the frames it was given.
    #[error("{path}: perception: {reason}")]
    Perception {
        /// The frames (folder or recording) perceived.
        path: PathBuf,
        /// What is wrong, in the frames' terms.
        reason: String,
    },
    /// A PLY file is malformed.
    #[error("{path}: PLY {place}: {reason}")]
    Ply {
        /// File being read.
        path: PathBuf,
        /// Where in the file: a header line or a vertex.
        place: String,
        /// What is wrong.
        reason: String,
    },
}

/// Result with [`DataError`].
pub type Result<T, E = DataError> = std::result::Result<T, E>;

impl From<dexwm_cloud::CloudError> for DataError {
    fn from(e: dexwm_cloud::CloudError) -> Self {
        match e {
            dexwm_cloud::CloudError::Io { path, source } => Self::Io { path, source },
            dexwm_cloud::CloudError::Ply { path, place, reason } => Self::Ply { path, place, reason },
        }
    }
}

impl DataError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), source }
    }

    pub(crate) fn mcap(path: impl Into<PathBuf>, source: mcap::McapError) -> Self {
        Self::Mcap { path: path.into(), source }
    }

    pub(crate) fn format(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Self::Format { path: path.into(), reason: reason.into() }
    }
}

/// Checks that `values` has `expected` elements, all finite.
pub(crate) fn check_values(
    context: impl FnOnce() -> String,
    what: &'static str,
    values: &[f32],
    expected: usize,
) -> Result<()> {
    if values.len() != expected {
        return Err(DataError::WrongCount { context: context(), what, expected, found: values.len() });
    }
    if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(DataError::NonFinite { context: context(), what, index, value });
    }
    Ok(())
}
