//! The CLI's error: one variant per library crate, plus bad arguments.

/// Why a `dexwm` command failed.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Reading or writing data.
    #[error(transparent)]
    Data(#[from] dexwm_data::DataError),
    /// Loading a hand or evaluating its kinematics.
    #[error(transparent)]
    Kin(#[from] dexwm_kin::KinError),
    /// Running a simulation.
    #[error(transparent)]
    Sim(#[from] dexwm_sim::SimError),
    /// Loading or running a world model.
    #[error(transparent)]
    Model(#[from] dexwm_graph::GraphError),
    /// Hardware.
    #[error(transparent)]
    Hw(#[from] dexwm_hw::HwError),
    /// Planning.
    #[error(transparent)]
    Plan(#[from] dexwm_plan::PlanError),
    /// Arguments that parse but make no sense together.
    #[error("{0}")]
    Usage(String),
    /// Writing an output file.
    #[error("{path}: {reason}")]
    Output {
        /// The file.
        path: std::path::PathBuf,
        /// What went wrong.
        reason: String,
    },
}
