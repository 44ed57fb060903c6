//! Running the `dexwm` binary from the CLI tests.
#![allow(dead_code, clippy::unwrap_used)]

use std::process::{Command, Output};

/// Runs `dexwm` with `args` and waits for it.
pub fn dexwm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dexwm")).args(args).output().unwrap()
}

/// Its stdout and stderr together, for assertions and messages.
pub fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}
