//! When the closed loop acts and what it learns from acting, with the
//! embedded ensemble predicting and the simulator carrying out.
#![allow(clippy::unwrap_used)]

mod common;
use common::{press, small_setup};

use dexwm_plan::{ClosedLoopConfig, Dynamics, PlannerConfig, Plant, SkillSpace, closed_loop};
use std::sync::atomic::AtomicBool;

const STEPS: usize = 4;

/// Plans of two skills with one carried out: the loop compares what the
/// models predicted of that one skill, not of the whole plan, with what it gave.
#[test]
fn the_loop_learns_from_the_skills_it_carried_out_not_from_the_whole_plan() {
    let setup = small_setup();
    let target = {
        let mut s = setup.start_scene().unwrap();
        let context = dexwm_plan::ExecutionContext { steps: STEPS, update: 0, seed: 0 };
        Plant::execute(&mut s, &press(), &context).unwrap();
        s.object_particles()
    };
    let models = dexwm_plan::default_reshaping_models().unwrap();
    assert!(models.len() > 1, "the default is an ensemble");
    let config = ClosedLoopConfig {
        planner: PlannerConfig {
            // Wide enough to find a plan that every member of the default ensemble predicts to gain.
            samples: 32,
            iterations: 3,
            horizon: 2,
            execute: 1,
            space: SkillSpace { steps: STEPS, footprint_margin: None, ..SkillSpace::default() },
            ..PlannerConfig::default()
        },
        max_skills: 1,
        success_threshold: 0.0,
        // Act on any plan every member predicts to gain; the margin then is the error alone.
        min_improvement: 0.0,
        discount_by_realised_gain: false,
        ..ClosedLoopConfig::default()
    };
    let mut scene = setup.start_scene().unwrap();
    let report =
        closed_loop(&mut scene, Dynamics::Model(&models), &target, &config, &AtomicBool::new(false), &mut |_| {})
            .unwrap();
    let u = &report.updates[0];
    assert_eq!(u.plan.member_costs.len(), models.len());
    assert!(
        u.plan.worst_cost() < u.plan.current_cost,
        "every member predicts a gain: {:?} from {}",
        u.plan.member_costs,
        u.plan.current_cost
    );
    assert_eq!(report.skills(), 1);
    // The loop learnt from the carried-out skill's prediction, not from the whole plan's (two
    // skills predicted, one carried out), which predicted another gain.
    let (current, skill) = (u.plan.current_cost, u.plan.worst_executed_cost());
    assert!((u.plan.worst_cost() - skill).abs() > 1e-4, "the plan's prediction tells nothing apart here");
    assert!((u.acceptance.predicted_gain - (current - skill)).abs() < 1e-12, "{:?}", u.acceptance);
    assert!((u.acceptance.realised_gain - (current - u.after.total)).abs() < 1e-12);
    let error = (u.after.total - skill).abs();
    assert!(error > 0.0);
    assert_eq!(u.acceptance.model_error, error);
    assert_eq!(u.margin, Some(error), "the margin is the error of the carried-out skill's prediction");
}
