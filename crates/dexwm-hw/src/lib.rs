#![doc = include_str!("../README.md")]

pub mod codec;
mod error;

pub use error::{HwError, Result};
pub mod driver;
pub mod emulator;
pub mod link;

pub use driver::{DriverOptions, FaultCounts, Hand, HandState, Protocol, Safety, open};
