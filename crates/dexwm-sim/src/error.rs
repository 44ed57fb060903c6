//! The one error type of dexwm-sim.

/// What can go wrong setting up or running a simulation.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The hand could not be evaluated.
    #[error(transparent)]
    Kin(#[from] dexwm_kin::KinError),
    /// Writing the dataset failed.
    #[error(transparent)]
    Data(#[from] dexwm_data::DataError),
    /// A configuration value is out of its valid range.
    #[error("{what}: {reason}")]
    Config {
        /// The parameter.
        what: String,
        /// Why it is refused.
        reason: String,
    },
    /// A hand the simulator cannot drive (e.g. no `mount_z` coordinate).
    #[error("hand {hand}: {reason}")]
    Hand {
        /// Hand name.
        hand: String,
        /// What is missing.
        reason: String,
    },
    /// A file to resume cannot be continued.
    #[error("{path}: {reason}")]
    Resume {
        /// The dataset.
        path: std::path::PathBuf,
        /// Why.
        reason: String,
    },
    /// The simulation produced a non-finite state.
    #[error("episode {episode} step {step}: the simulation diverged ({what} is not finite)")]
    Diverged {
        /// Episode index.
        episode: usize,
        /// Step index.
        step: usize,
        /// Which quantity.
        what: String,
    },
}

/// Result with [`SimError`].
pub type Result<T, E = SimError> = std::result::Result<T, E>;

pub(crate) fn config_err(what: &str, reason: impl Into<String>) -> SimError {
    SimError::Config { what: what.into(), reason: reason.into() }
}

/// `v` must be a finite number above zero.
pub(crate) fn check_positive(what: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err(config_err(what, format!("must be a positive number, got {v}"))) }
}

/// `v` must be a finite number, zero or more.
pub(crate) fn check_non_negative(what: &str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(config_err(what, format!("must be a non-negative number, got {v}")))
    }
}

/// `r` must be a range `[low, high]` of non-negative numbers.
pub(crate) fn check_range(what: &str, r: [f64; 2]) -> Result<()> {
    if r.iter().all(|v| v.is_finite() && *v >= 0.0) && r[0] <= r[1] {
        Ok(())
    } else {
        Err(config_err(what, format!("must be a range [low, high] of non-negative numbers, got {r:?}")))
    }
}
