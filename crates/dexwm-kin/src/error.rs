//! The one error type of dexwm-kin.

use std::path::PathBuf;

/// Everything that can go wrong loading a hand or evaluating its kinematics.
/// Each variant names the file and the element at fault.
#[derive(Debug, thiserror::Error)]
pub enum KinError {
    /// A file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// A recorded hand-mesh sequence is unreadable or its topology changes.
    #[error("{path}: hand mesh sequence: {reason}")]
    MeshSequence {
        /// The folder or frame file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The URDF is not well-formed XML or does not follow the URDF schema.
    #[error("{path}: invalid URDF: {reason}")]
    UrdfSyntax {
        /// The URDF file (or `<string>` for in-memory text).
        path: PathBuf,
        /// What the parser said.
        reason: String,
    },
    /// The URDF parses but describes no valid kinematic tree.
    #[error("{path}: {element}: {reason}")]
    Urdf {
        /// The URDF file.
        path: PathBuf,
        /// The element, e.g. `joint "index_q1"` or `link "palm"`.
        element: String,
        /// What is wrong.
        reason: String,
    },
    /// A mesh file is missing, unreadable or empty.
    #[error("{path}: {element}: mesh {mesh}: {reason}")]
    Mesh {
        /// The URDF that references the mesh.
        path: PathBuf,
        /// The link whose geometry it is.
        element: String,
        /// The mesh path as resolved.
        mesh: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A mesh file on its own (see [`crate::load_mesh`]) is missing, unreadable or empty.
    #[error("{mesh}: {reason}")]
    MeshFile {
        /// The mesh file.
        mesh: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The hand spec is malformed or disagrees with the URDF.
    #[error("{path}: hand spec: {reason}")]
    Spec {
        /// The spec file (or `<built-in NAME>`).
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// No built-in hand has this name.
    #[error("unknown hand {name:?}; built-in hands: {known}")]
    UnknownHand {
        /// The name asked for.
        name: String,
        /// The built-in names, comma-separated.
        known: String,
    },
    /// No skill has this name.
    #[error("unknown skill {name:?}: expected one of {known}")]
    UnknownSkill {
        /// The name asked for.
        name: String,
        /// The skill names, comma-separated.
        known: String,
    },
    /// A joint vector of the wrong length.
    #[error("hand {hand}: {what} has {found} values, expected {expected} ({names})")]
    WrongDof {
        /// Hand name.
        hand: String,
        /// Which argument (`q`, `u`, or a batch row).
        what: String,
        /// Expected length.
        expected: usize,
        /// Length given.
        found: usize,
        /// The joint names, for the message.
        names: String,
    },
    /// A joint value is NaN or infinite.
    #[error("hand {hand}: {what}[{index}] (joint {joint}) is not finite ({value})")]
    NonFinite {
        /// Hand name.
        hand: String,
        /// Which argument.
        what: String,
        /// Index of the bad value.
        index: usize,
        /// Joint name.
        joint: String,
        /// The value.
        value: f64,
    },
    /// A joint value outside its limits, where the call refuses rather than clamps.
    #[error("hand {hand}: joint {joint} = {value} is outside its limits [{lower}, {upper}]")]
    OutOfLimits {
        /// Hand name.
        hand: String,
        /// Joint name.
        joint: String,
        /// The value.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// A particle request that cannot be met (zero particles, no surface).
    #[error("hand {hand}: {reason}")]
    Particles {
        /// Hand name.
        hand: String,
        /// What is wrong.
        reason: String,
    },
}

/// Result with [`KinError`].
pub type Result<T, E = KinError> = std::result::Result<T, E>;
