//! Ctrl-C (SIGINT) loses nothing: `plan` ends after the update in flight and
//! writes its trajectory (every executed skill) and summary; `hw read
//! --record` closes a readable recording.
#![cfg(unix)]
#![allow(clippy::unwrap_used)]

use dexwm_data::DatasetReader;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

mod common;
use common::{repo, spawn_emulator};
use std::time::{Duration, Instant};

/// Ctrl-C, as a terminal sends it: SIGINT (through kill(1), as the workspace has no unsafe code).
fn interrupt(child: &std::process::Child) {
    let status = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(status.success(), "kill -INT failed");
}

#[test]
fn ctrl_c_during_plan_keeps_every_executed_skill_and_writes_the_summary() {
    let dir = tempfile::tempdir().unwrap();
    let (out, config) = (dir.path().join("run"), dir.path().join("loop.toml"));
    // Eight skills, each carried out whatever it predicts: the run lasts far longer than the wait below.
    std::fs::write(
        &config,
        "max_skills = 8\nmin_improvement = 0.0\nmargin_from_model_error = false\ndiscount_by_realised_gain = false\nsuccess_threshold = 0.0\n",
    )
    .unwrap();
    let target = repo().join("examples/targets/X.ply");
    let mut child = Command::new(env!("CARGO_BIN_EXE_dexwm"))
        .args(["plan", "--target", target.to_str().unwrap(), "--config", config.to_str().unwrap(), "--quiet"])
        .args(["--out", out.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // One update and its skill take about 3 s on two cores; eight take far longer.
    std::thread::sleep(Duration::from_secs(8));
    interrupt(&child);
    let started = Instant::now();
    let status = child.wait().unwrap();
    assert!(started.elapsed() < Duration::from_secs(60), "the run must end after the update in flight");
    assert!(status.success(), "a stopped run is not a failure: {status:?}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["stopped"], true, "{summary}");
    assert_eq!(summary["ending"], "stopped");
    let skills = summary["skills"].as_u64().unwrap();
    assert!((1..8).contains(&skills), "stopped after a skill and before the budget: {skills} skills");
    let r = DatasetReader::open(out.join("trajectory.mcap")).unwrap();
    assert!(r.recovery().is_none(), "the trajectory is a finished file");
    assert_eq!(r.episodes().len() as u64, skills);
}

#[test]
fn ctrl_c_during_hw_read_record_keeps_a_readable_recording() {
    let (mut emu, port) = spawn_emulator("leap");
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec.mcap");
    // No --duration: it records until interrupted.
    let mut child = Command::new(env!("CARGO_BIN_EXE_dexwm"))
        .args(["hw", "read", "--hand", "leap", "--port", &port, "--rate", "20", "--record", rec.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait for a few states on stdout, then interrupt.
    let mut states = BufReader::new(child.stdout.take().unwrap());
    for _ in 0..5 {
        let mut l = String::new();
        states.read_line(&mut l).unwrap();
    }
    interrupt(&child);
    let rest: usize = states.lines().map_while(Result::ok).count();
    let status = child.wait().unwrap();
    emu.kill().unwrap();
    emu.wait().unwrap();
    assert!(status.success(), "{status:?}");
    let r = DatasetReader::open(&rec).unwrap();
    assert!(r.recovery().is_none(), "the recording is a finished file");
    assert_eq!(r.episodes().len(), 1);
    assert_eq!(r.episode(0).unwrap().q.steps(), 5 + rest, "every state printed is recorded");
}
