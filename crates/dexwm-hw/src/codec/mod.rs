//! Byte-level codecs of each protocol: pure functions and incremental
//! parsers, shared by the drivers and the emulators.

pub mod dynamixel;
pub mod ppp;
pub mod psyonic;
pub mod xhand;
