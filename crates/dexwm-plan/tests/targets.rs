//! Letter targets keep the block's volume; scripted targets come from the
//! simulator; the closed loop lowers the cost toward a reachable target.
#![allow(clippy::unwrap_used)]

mod common;
use common::small_setup;

use dexwm_data::{DatasetReader, DatasetWriter};
use dexwm_kin::Skill;
use dexwm_plan::{
    ClosedLoopConfig, Dynamics, FLOOR_SPACINGS, LETTERS, LetterConfig, PlannerConfig, ReachableTarget, SkillSpace,
    closed_loop, letter, letter_floor, reachable,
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
    let e = letter('7', &c).unwrap_err().to_string();
    assert!(e.contains("'7'") && e.contains("A to Z"), "{e}");
    assert!(letter('X', &LetterConfig { stroke: 1.0, ..c }).is_err());
}

#[test]
fn a_closed_loop_on_known_dynamics_approaches_a_reachable_target_and_records_it() {
    let setup = small_setup();
    let fresh = || setup.start_scene().unwrap();
    let script = ReachableTarget {
        name: "pinch".into(),
        hand: "ability".into(),
        urdf: None,
        hand_spec: None,
        skills: vec![SkillPlacement {
            skill: Skill::FingersPinch,
            yaw0: 0.5,
            yaw: 0.0,
            close: 0.8,
            depth: 0.0,
            travel: 0.0,
            offset: [0.0, 0.0],
            clearance: 0.002,
            press_to_contact: false,
        }],
        steps: 4,
    };
    let target = reachable(&mut fresh(), &script).unwrap();
    assert_eq!(target, reachable(&mut fresh(), &script).unwrap(), "scripted targets are deterministic");
    let config = ClosedLoopConfig {
        planner: PlannerConfig {
            samples: 16,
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

/// The same-shape floor of the metric: CD + EMD between two independent
/// samplings of one shape at the project's particle counts. The simulator's
/// 300 tracked particles of the default block against 300 chosen by FPS from
/// lattices of the same block (1.3 to 1.7 mm spacing): what a perfect
/// reshaping toward a target sampled independently of the clay scores.
/// `cargo test --release -p dexwm-plan --test targets same_shape_floor -- --nocapture`
#[test]
fn same_shape_floor_of_the_block_is_just_under_the_success_threshold() {
    let hand = dexwm_kin::builtin_hand("ability").unwrap();
    let setup = dexwm_sim::ReshapingSetup::new(&hand, dexwm_sim::ReshapingConfig::default()).unwrap();
    let clay = setup.scene(&dexwm_sim::start_q(&hand)).unwrap().object_particles();
    let [bx, by, bz] = setup.config().block_size;
    let mut floors = Vec::new();
    for spacing in [0.0013, 0.0015, 0.0017] {
        let n = |edge: f64| (edge / spacing).round() as usize;
        let (nx, ny, nz) = (n(bx), n(by), n(bz));
        let lattice: Vec<[f32; 3]> = (0..=nx)
            .flat_map(|i| (0..=ny).flat_map(move |j| (0..=nz).map(move |k| (i, j, k))))
            .map(|(i, j, k)| {
                let at = |m: usize, of: usize, edge: f64| m as f64 / of as f64 * edge;
                [(at(i, nx, bx) - bx / 2.0) as f32, (at(j, ny, by) - by / 2.0) as f32, at(k, nz, bz) as f32]
            })
            .collect();
        let sampled: Vec<[f32; 3]> =
            dexwm_kin::farthest_point_sampling(&lattice, clay.len(), 0).into_iter().map(|i| lattice[i]).collect();
        let d = dexwm_plan::Distances::between(&clay, &sampled).unwrap();
        println!(
            "same-shape floor, lattice {:.1} mm: CD {:.4} + EMD {:.4} = {:.4}",
            spacing * 1e3,
            d.cd,
            d.emd,
            d.total
        );
        floors.push(d.total);
    }
    // Independent samplings of one block sit about a millimetre under the paper's threshold.
    for f in floors {
        assert!(f > 0.008 && f < dexwm_plan::SUCCESS_THRESHOLD, "{f}");
    }
}

/// A letter's own floor sits at the success threshold: the paper's letters
/// sampled again from other lattices (`letter_floor`) score 0.0115 to 0.0129
/// against themselves, so clay of exactly the letter's shape passes or fails
/// 0.0125 by how its 300 particles fall.
/// `cargo test --release -p dexwm-plan --test targets letter_floor -- --nocapture`
#[test]
fn letter_floor_straddles_the_success_threshold() {
    let config = LetterConfig::default();
    let mut all = Vec::new();
    for l in ['X', 'R', 'T', 'A'] {
        let floors = letter_floor(l, &config).unwrap();
        assert_eq!(floors.len(), FLOOR_SPACINGS.len());
        let line: Vec<String> = FLOOR_SPACINGS
            .iter()
            .zip(&floors)
            .map(|(s, d)| format!("{:.1} mm: CD {:.4} + EMD {:.4} = {:.4}", s * 1e3, d.cd, d.emd, d.total))
            .collect();
        println!("{l}: {}", line.join(", "));
        all.extend(floors.iter().map(|d| d.total));
    }
    let mean = all.iter().sum::<f64>() / all.len() as f64;
    // Above the block's floor (thin strokes have more surface per particle) and
    // within a millimetre of the threshold on either side.
    assert!(all.iter().all(|f| *f > 0.010 && *f < 0.015), "{all:?}");
    assert!((mean - dexwm_plan::SUCCESS_THRESHOLD).abs() < 0.001, "mean floor {mean:.4}");
    assert!(letter_floor('7', &config).is_err());
}

/// With the contact point over the whole footprint (`footprint_margin`), the
/// planner predicting with the simulator reaches a target made by a pinch
/// across the clay's edge. (The ±1 cm default reaches this one too, 0.0214 ->
/// 0.0084: a pinch is placed by where its fingertips meet, so an edge pinch has
/// equivalents near the centre.)
/// `cargo test --release -p dexwm-plan --test targets edge -- --nocapture`
#[test]
fn a_target_made_at_the_clay_edge_is_reached_with_the_footprint_space() {
    let setup = small_setup();
    let fresh = || setup.start_scene().unwrap();
    // A pinch closing across the block's +x edge (the block is 4 cm wide).
    let pinch = SkillPlacement {
        skill: Skill::FingersPinch,
        yaw0: 0.0,
        yaw: 0.0,
        close: 0.8,
        depth: 0.0,
        travel: 0.0,
        offset: [0.018, 0.0],
        clearance: 0.002,
        press_to_contact: false,
    };
    let script = ReachableTarget {
        name: "edge".into(),
        hand: "ability".into(),
        urdf: None,
        hand_spec: None,
        skills: vec![pinch],
        steps: 4,
    };
    let target = reachable(&mut fresh(), &script).unwrap();
    let space = SkillSpace {
        steps: 4,
        skills: vec![Skill::FingersPinch],
        footprint_margin: Some(0.005),
        ..SkillSpace::default()
    };
    let config = ClosedLoopConfig {
        planner: PlannerConfig {
            samples: 32,
            iterations: 6,
            optimizer: dexwm_plan::Optimizer::Cem { elite_fraction: 0.2, smoothing: 0.1 },
            space,
            seed: 2,
            ..PlannerConfig::default()
        },
        max_skills: 3,
        ..ClosedLoopConfig::default()
    };
    let stop = AtomicBool::new(false);
    let report = closed_loop(&mut fresh(), Dynamics::Simulator, &target, &config, &stop, &mut |_| {}).unwrap();
    println!(
        "edge pinch: CD+EMD {:.4} -> {:.4} in {} skills ({:?}); contact offsets {:?}",
        report.start.total,
        report.end.total,
        report.skills(),
        report.ending,
        report.updates.iter().flat_map(|u| &u.executed).map(|e| e.placement.offset).collect::<Vec<_>>()
    );
    assert!(report.start.total > dexwm_plan::SUCCESS_THRESHOLD, "the target must start unreached: {:?}", report.start);
    assert!(
        report.success && report.end.total < dexwm_plan::SUCCESS_THRESHOLD,
        "{:?} -> {:?}",
        report.start,
        report.end
    );
}
