//! The one error type of dexwm-plan.

/// What can go wrong computing costs or planning.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// Inputs of the wrong size or with non-finite values.
    #[error("{0}")]
    Input(String),
}

/// Result with [`PlanError`].
pub type Result<T, E = PlanError> = std::result::Result<T, E>;
