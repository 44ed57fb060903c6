//! `dexwm hw` against `dexwm hw emulate`: ping, move, read with a recording, and a wrong hand.
#![allow(clippy::unwrap_used)]

use dexwm_data::{DatasetReader, Domain};

mod common;
use common::{dexwm, spawn_emulator, text};

#[test]
fn hw_commands_drive_the_emulated_leap_hand() {
    let (mut emu, port) = spawn_emulator("leap");

    let o = dexwm(&["hw", "ping", "--hand", "leap", "--port", &port]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("16 joints"), "{}", text(&o));

    let o = dexwm(&["hw", "move", "--hand", "leap", "--port", &port, "--q", "1=0.5", "--seconds", "0.6"]);
    assert!(o.status.success(), "{}", text(&o));
    let moved: serde_json::Value = serde_json::from_str(String::from_utf8_lossy(&o.stdout).trim()).unwrap();
    assert!((moved["state"]["position"][1].as_f64().unwrap() - 0.5).abs() < 0.02, "{moved}");
    let o = dexwm(&["hw", "move", "--hand", "leap", "--port", &port, "--q", "nope=1"]);
    assert!(!o.status.success() && text(&o).contains("no joint \"nope\""), "{}", text(&o));

    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec.mcap");
    let o = dexwm(&[
        "hw",
        "read",
        "--hand",
        "leap",
        "--port",
        &port,
        "--duration",
        "0.3",
        "--rate",
        "20",
        "--record",
        rec.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let lines = String::from_utf8_lossy(&o.stdout).lines().count();
    let r = DatasetReader::open(&rec).unwrap();
    assert_eq!(r.episodes().len(), 1);
    let e = r.episode(0).unwrap();
    assert_eq!(e.info.domain, Domain::Real);
    assert_eq!(e.q.steps(), lines);

    // The wrong protocol on this port: a clear error, not a hang or a panic.
    let o = dexwm(&["hw", "ping", "--hand", "ability", "--port", &port, "--timeout-ms", "20"]);
    assert!(!o.status.success() && text(&o).contains("no reply"), "{}", text(&o));
    emu.kill().unwrap();
    emu.wait().unwrap();
}
