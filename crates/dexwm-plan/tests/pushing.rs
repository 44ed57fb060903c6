//! Pushing: the box pose read off its particles, pushes placed against the
//! box, and the planner with the simulator as its own model turning and
//! moving the box toward a target pose.
#![allow(clippy::unwrap_used)]

use dexwm_data::Task;
use dexwm_kin::builtin_hand;
use dexwm_plan::{ClosedLoopConfig, Dynamics, PlannerConfig, PushingReport, closed_loop, fit_box_pose};
use dexwm_sim::{PushPlacement, PushingConfig, PushingSetup, place_push};
use std::sync::atomic::AtomicBool;

fn setup(hand: &str) -> PushingSetup {
    PushingSetup::new(&builtin_hand(hand).unwrap(), PushingConfig::default()).unwrap()
}

#[test]
fn the_box_pose_is_recovered_from_its_particles() {
    let s = setup("leap");
    for (xy, yaw) in [([0.0, 0.0], 0.0), ([0.12, -0.3], 2.5), ([-0.05, 0.07], -1.2)] {
        let pose = fit_box_pose(&s, &s.box_particles_at(xy, yaw)).unwrap();
        assert!((pose.xy[0] - xy[0]).abs() < 1e-5 && (pose.xy[1] - xy[1]).abs() < 1e-5, "{pose:?}");
        assert!((pose.yaw - yaw).abs() < 1e-5, "{pose:?} vs {yaw}");
    }
    assert!(fit_box_pose(&s, &s.box_particles_at([0.0, 0.0], 0.0)[..10]).is_err());
    let mut bad = s.box_particles_at([0.0, 0.0], 0.0);
    bad[3][1] = f32::NAN;
    assert!(fit_box_pose(&s, &bad).is_err());
}

#[test]
fn a_placed_push_starts_clear_of_the_box_and_moves_it_along_its_direction() {
    let s = setup("ability");
    let (xy, yaw) = ([0.1, 0.05], 0.3);
    let push = PushPlacement { direction: 2.0, offset: 0.0, yaw: 0.0, distance: 0.1, gap: 0.01 };
    let plan = place_push(&s, xy, yaw, &push, 10).unwrap();
    assert_eq!(plan.targets.len(), 10);
    let mut scene = s.scene(&plan.q0, xy, yaw).unwrap();
    // At the start the hand is at least the gap away from the box (no particle inside it).
    let half = s.config().box_size[0] / 2.0;
    let inside = scene.hand_particles().iter().any(|p| {
        let (dx, dy) = (p[0] as f64 - xy[0], p[1] as f64 - xy[1]);
        let (lx, ly) = (yaw.cos() * dx + yaw.sin() * dy, -yaw.sin() * dx + yaw.cos() * dy);
        lx.abs() < half && ly.abs() < half && (p[2] as f64) < s.config().box_size[2]
    });
    assert!(!inside);
    for t in &plan.targets {
        scene.step_to(t);
    }
    let end = fit_box_pose(&s, &scene.object_particles()).unwrap();
    let moved = [end.xy[0] - xy[0], end.xy[1] - xy[1]];
    let along = moved[0] * push.direction.cos() + moved[1] * push.direction.sin();
    assert!(along > 0.02, "the box moved {moved:?}");
    assert!(place_push(&s, xy, f64::NAN, &push, 10).is_err());
    assert!(place_push(&s, xy, yaw, &push, 0).is_err());
}

/// A closed loop of the Ability Hand toward `target` from the box at rest at
/// the origin, with the simulator as the planner's model.
fn push_with_known_dynamics(target: &[[f32; 3]], config: &ClosedLoopConfig) -> PushingReport {
    let s = setup("ability");
    let mut scene = s.start_scene().unwrap();
    let stop = AtomicBool::new(false);
    closed_loop(&mut scene, Dynamics::Simulator, target, config, &stop, &mut |_| {}).unwrap()
}

#[test]
fn the_planner_with_known_dynamics_pushes_the_box_toward_a_target_pose() {
    let target = setup("ability").box_particles_at([0.06, 0.02], 0.35);
    let config = ClosedLoopConfig {
        planner: PlannerConfig { samples: 16, iterations: 3, horizon: 1, execute: 1, seed: 1, ..Default::default() },
        max_skills: 3,
        ..Default::default()
    };
    let report = push_with_known_dynamics(&target, &config);
    let first = &report.updates[0].plan;
    println!(
        "push planning: J {:.4} -> {:.4} in {} pushes; first update: best random {:.4}, planned {:.4}; box {:?} -> {:?}",
        report.start.total,
        report.end.total,
        report.episodes.len(),
        first.iterations[0].best,
        first.cost,
        report.poses[0],
        report.poses[1]
    );
    // The first plan is predicted to beat leaving the box where it is, and is the best candidate seen.
    assert!(first.cost < first.current_cost, "{:.4} vs doing nothing {:.4}", first.cost, first.current_cost);
    assert_eq!(first.cost, first.iterations.iter().map(|i| i.best).fold(f64::INFINITY, f64::min));
    assert!(report.end.total < 0.6 * report.start.total, "{:?} -> {:?}", report.start, report.end);
    assert_eq!(report.episodes.len(), report.updates.iter().map(|u| u.executed.len()).sum::<usize>());
    for e in &report.episodes {
        assert_eq!(e.object.len(), 11);
    }
}

#[test]
fn the_pushing_preset_turns_the_box_in_place_with_known_dynamics() {
    let target = setup("ability").box_particles_at([0.0, 0.0], 0.5);
    let config = ClosedLoopConfig::preset("quick", Task::Pushing).unwrap();
    assert_eq!((config.planner.horizon, config.planner.execute), (2, 2), "pairs of pushes");
    let report = push_with_known_dynamics(&target, &config);
    let end = report.poses[1];
    println!(
        "turn in place: J {:.4} -> {:.4} in {} pushes; box ends at {:?}",
        report.start.total,
        report.end.total,
        report.episodes.len(),
        end
    );
    // A single push cannot do it: every push that turns the box also moves it.
    assert!(report.success, "{:?} -> {:?}", report.start, report.end);
    assert!((end.yaw - 0.5).abs() < 0.1 && end.xy[0].hypot(end.xy[1]) < 0.01, "{end:?}");
}
