//! The one error type of dexwm-plan.

use std::path::PathBuf;

/// What can go wrong computing costs or planning.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// Inputs of the wrong size or with non-finite values.
    #[error("{0}")]
    Input(String),
    /// Planner settings that cannot work.
    #[error("planner configuration: {0}")]
    Config(String),
    /// No candidate could be carried out.
    #[error("no feasible plan: {0}")]
    Infeasible(String),
    /// The simulator (placement or the plant of a closed loop).
    #[error(transparent)]
    Sim(#[from] dexwm_sim::SimError),
    /// Forward kinematics.
    #[error(transparent)]
    Kinematics(#[from] dexwm_kin::KinError),
    /// The world model.
    #[error(transparent)]
    Model(#[from] dexwm_graph::GraphError),
    /// Reading a target or writing results.
    #[error(transparent)]
    Data(#[from] dexwm_data::DataError),
    /// The devices of a hardware plant (a driver, the arm, the cameras).
    #[error("hardware: {0}")]
    Hardware(String),
    /// A result file that could not be written.
    #[error("{path}: {reason}")]
    Output {
        /// The file.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
    /// A file that could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What failed.
        source: std::io::Error,
    },
}

/// Result with [`PlanError`].
pub type Result<T, E = PlanError> = std::result::Result<T, E>;
