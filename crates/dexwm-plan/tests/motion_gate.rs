//! `PlannerConfig::motion_gate`: the model's predicted motion of clay far from the hand is dropped.
#![allow(clippy::unwrap_used)]

mod common;
use common::{press, small_setup};

use dexwm_plan::{ModelPredictor, ModelScratch, PlannerConfig, Predictor, Timing};

const STEPS: usize = 4;

fn predict(p: &ModelPredictor<'_, dexwm_sim::ReshapingSetup>) -> Vec<[f32; 3]> {
    let skills = [press(), press()];
    p.predict(&skills, STEPS, &mut ModelScratch::default(), &mut Timing::default()).unwrap().unwrap()
}

fn moved(a: &[[f32; 3]], b: &[[f32; 3]]) -> Vec<f32> {
    a.iter()
        .zip(b)
        .map(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt())
        .collect()
}

#[test]
fn a_gate_holds_the_clay_beyond_it_and_one_wider_than_the_scene_changes_nothing() {
    let setup = small_setup();
    let object = setup.start_scene().unwrap().object_particles();
    let model = dexwm_plan::default_reshaping_model().unwrap();
    let gated = |gate| ModelPredictor::new(&setup, &model, object.clone()).with_motion_gate(gate).unwrap();
    let plain = predict(&gated(None));
    let largest = moved(&plain, &object).into_iter().fold(0.0, f32::max);
    assert!(largest > 1e-3, "the presses move the clay ({largest} m)");
    // Step by step (the gated path) is the batched rollout bit for bit where nothing is held.
    assert_eq!(predict(&gated(Some(10.0))), plain);
    // No hand particle is within a micrometre of the clay: every particle keeps its place.
    assert_eq!(predict(&gated(Some(1e-6))), object);
    // In between, the clay far from the presses stays and the clay under them moves.
    let mid = moved(&predict(&gated(Some(0.01))), &object);
    let held = mid.iter().filter(|&&d| d == 0.0).count();
    assert!(held > 0 && held < object.len(), "{held} of {} held", object.len());
    assert!(mid.iter().any(|&d| d > 1e-3));
}

#[test]
fn gates_that_are_no_distance_and_gates_on_a_rigid_box_are_refused() {
    for bad in [-0.01, 0.0, f32::NAN, f32::INFINITY] {
        let config = PlannerConfig { motion_gate: Some(bad), ..PlannerConfig::default() };
        let e = config.validate().unwrap_err().to_string();
        assert!(e.contains("motion_gate"), "{e}");
    }
    let setup = small_setup();
    let object = setup.start_scene().unwrap().object_particles();
    let rigid = dexwm_graph::DpiNet::random(dexwm_graph::DpiConfig::pushing(), 0);
    let e = ModelPredictor::new(&setup, &rigid, object).with_motion_gate(Some(0.03)).err().unwrap().to_string();
    assert!(e.contains("rigid"), "{e}");
}
