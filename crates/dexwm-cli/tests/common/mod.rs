//! Running the `dexwm` binary from the CLI tests.
#![allow(dead_code, clippy::unwrap_used)]

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};

/// Runs `dexwm` with `args` and waits for it.
pub fn dexwm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dexwm")).args(args).output().unwrap()
}

/// Its stdout and stderr together, for assertions and messages.
pub fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// The repository root.
pub fn repo() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

/// `dexwm hw emulate --hand HAND` running, and the pseudo-terminal it printed.
pub fn spawn_emulator(hand: &str) -> (Child, String) {
    let mut emu = Command::new(env!("CARGO_BIN_EXE_dexwm"))
        .args(["hw", "emulate", "--hand", hand])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(emu.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let port = line.trim().to_string();
    assert!(port.starts_with("/dev/"), "{port}");
    (emu, port)
}
