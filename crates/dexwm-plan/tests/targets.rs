//! Letter targets keep the block's volume; scripted targets come from the
//! simulator; the closed loop lowers the cost toward a reachable target.
#![allow(clippy::unwrap_used)]

mod common;
use common::small_setup;

use dexwm_data::{DatasetReader, DatasetWriter};
use dexwm_kin::Skill;
use dexwm_plan::{
    ClosedLoopConfig, Dynamics, LETTERS, LetterConfig, PlannerConfig, ReachableTarget, SkillSpace, closed_loop, letter,
    reachable,
};
use dexwm_sim::SkillPlacement;
use std::sync::atomic::AtomicBool;

#[test]
fn letters_have_the_block_volume_and_the_requested_points() {
    let c = LetterConfig::default();
    for l in LETTERS {
        let x = letter(l, &c).unwrap();
        assert_eq!(x.len(), 300);
        let half = (c.size / 2.0) as f32 + 1e-6;
        assert!(x.iter().all(|p| p[0].abs() <= half && p[1].abs() <= half && p[2] >= 0.0), "{l}");
    }
    // T by hand: a capsule bar of length size − stroke plus the stem below it.
    let (s, w) = (c.size - c.stroke, c.stroke);
    let bar = s * w + std::f64::consts::PI * (w / 2.0).powi(2);
    let stem = w * (s - w / 2.0) + std::f64::consts::PI * (w / 2.0).powi(2) / 2.0;
    let height = c.volume / (bar + stem);
    let top = letter('T', &c).unwrap().iter().map(|p| p[2] as f64).fold(0.0, f64::max);
    assert!((top - height).abs() < 0.05 * height, "T is {top:.4} m tall, expected {height:.4}");
    let e = letter('Q', &c).unwrap_err().to_string();
    assert!(e.contains("'Q'") && e.contains("XRTA"), "{e}");
    assert!(letter('X', &LetterConfig { stroke: 1.0, ..c }).is_err());
}

#[test]
fn a_closed_loop_on_known_dynamics_approaches_a_reachable_target_and_records_it() {
    let setup = small_setup();
    let mut q0 = setup.hand().rest_q();
    q0[setup.hand().q_index("mount_z").unwrap()] += 0.2;
    let fresh = || {
        let mut s = setup.scene(&q0).unwrap();
        s.settle(1).unwrap();
        s
    };
    let script = ReachableTarget {
        name: "pinch".into(),
        hand: "ability".into(),
        skills: vec![SkillPlacement {
            skill: Skill::FingersPinch,
            yaw0: 0.5,
            yaw: 0.0,
            close: 0.8,
            depth: 0.0,
            offset: [0.0, 0.0],
            clearance: 0.002,
        }],
        steps: 4,
    };
    let target = reachable(&mut fresh(), &script).unwrap();
    assert_eq!(target, reachable(&mut fresh(), &script).unwrap(), "scripted targets are deterministic");
    let config = ClosedLoopConfig {
        planner: PlannerConfig {
            samples: 10,
            iterations: 2,
            space: SkillSpace { steps: 4, ..SkillSpace::default() },
            ..PlannerConfig::default()
        },
        max_skills: 2,
        ..ClosedLoopConfig::default()
    };
    let mut scene = fresh();
    let mut seen = 0;
    let report =
        closed_loop(&mut scene, Dynamics::Simulator, &target, &config, &AtomicBool::new(false), &mut |_| seen += 1)
            .unwrap();
    assert!(report.end.total < 0.7 * report.start.total, "{:?} -> {:?}", report.start, report.end);
    assert_eq!(seen, report.updates.len());
    assert_eq!(report.steps, 4 * report.episodes.len());
    // The trajectory is a valid dataset: one episode per executed skill.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.mcap");
    let mut w = DatasetWriter::create(&path).unwrap();
    for e in &report.episodes {
        e.write(&mut w).unwrap();
    }
    w.finish().unwrap();
    let r = DatasetReader::open(&path).unwrap();
    assert_eq!(r.episodes().len(), report.episodes.len());
    let last = r.episode(r.episodes().len() - 1).unwrap();
    assert_eq!(last.object.points(last.object.steps() - 1).unwrap(), scene.object_particles().as_slice());
    assert!(!report.episodes.is_empty());
    // A stop request ends the run before the first update.
    let stopped =
        closed_loop(&mut fresh(), Dynamics::Simulator, &target, &config, &AtomicBool::new(true), &mut |_| {}).unwrap();
    assert!(stopped.stopped && stopped.updates.is_empty());
}
