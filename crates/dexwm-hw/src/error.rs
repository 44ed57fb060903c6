//! The one error type of dexwm-hw.

/// What can go wrong talking to a hand.
#[derive(Debug, thiserror::Error)]
pub enum HwError {
    /// A frame that does not parse (length, layout).
    #[error("frame: {0}")]
    Frame(String),
    /// A checksum or CRC mismatch.
    #[error("checksum: {0}")]
    Checksum(String),
    /// Opening or using the serial port.
    #[error("{port}: {reason}")]
    Port {
        /// The device path.
        port: String,
        /// What failed.
        reason: String,
    },
    /// No (complete) reply within the deadline.
    #[error("{port}: no reply from {what} within {ms} ms")]
    Timeout {
        /// The device path.
        port: String,
        /// What was asked.
        what: String,
        /// The deadline.
        ms: u64,
    },
    /// The device answered with an error.
    #[error("{device}: {reason}")]
    Device {
        /// Which device (servo ID, hand).
        device: String,
        /// The reported error.
        reason: String,
    },
    /// A command refused by the safety layer (NaN, wrong size).
    #[error("refused command: {0}")]
    Refused(String),
    /// The hand's kinematic description does not fit the driver.
    #[error("hand {hand}: {reason}")]
    Hand {
        /// The hand.
        hand: String,
        /// What does not fit.
        reason: String,
    },
}

/// Result with [`HwError`].
pub type Result<T, E = HwError> = std::result::Result<T, E>;
