//! The hardware plant against a double of the devices whose world is the
//! simulator: a skill carried out through the plant leaves the clay where the
//! simulator's own plant leaves it, is recorded as a real-domain episode of
//! what was observed, and a device fault stops the devices and ends the loop.
#![allow(clippy::unwrap_used)]

mod common;
use common::{press, small_setup};

use dexwm_data::Domain;
use dexwm_plan::{
    ClosedLoopConfig, Dynamics, ExecutionContext, Hardware, HardwareConfig, HardwarePlant, PlanError, PlannerConfig,
    Plant, SkillSpace, closed_loop,
};
use dexwm_sim::ReshapingScene;
use std::sync::atomic::AtomicBool;

const STEPS: usize = 4;

/// Devices whose world is a reshaping scene: moves within one model step's
/// travel are simulated, longer ones go through the air (as the simulator's
/// own plant places the hand); the clay is observed exactly.
struct SimDevices<'a> {
    world: ReshapingScene<'a>,
    moves: Vec<Vec<f64>>,
    /// The object seen at every observation.
    seen: Vec<Vec<[f32; 3]>>,
    stops: usize,
    /// The move (0-based) that fails, for fault injection.
    fail_move: Option<usize>,
    /// The move at which the stop flag is set, as Ctrl-C would.
    stop_at_move: Option<(usize, &'a AtomicBool)>,
}

impl<'a> SimDevices<'a> {
    fn new(world: ReshapingScene<'a>) -> Self {
        Self { world, moves: Vec::new(), seen: Vec::new(), stops: 0, fail_move: None, stop_at_move: None }
    }
}

impl Hardware for SimDevices<'_> {
    fn q(&mut self) -> dexwm_plan::Result<Vec<f64>> {
        Ok(self.world.q().to_vec())
    }

    fn move_to(&mut self, q: &[f64]) -> dexwm_plan::Result<Vec<f64>> {
        if self.fail_move == Some(self.moves.len()) {
            return Err(PlanError::Hardware("injected fault: the arm does not answer".into()));
        }
        if let Some((at, stop)) = self.stop_at_move
            && at == self.moves.len()
        {
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
        }
        self.moves.push(q.to_vec());
        self.world.move_hand(q, 0.03)?;
        Ok(self.world.q().to_vec())
    }

    fn observe(&mut self, _hand: &[[f32; 3]], _n: usize) -> dexwm_plan::Result<Vec<[f32; 3]>> {
        let seen = self.world.object_particles();
        self.seen.push(seen.clone());
        Ok(seen)
    }

    fn stop(&mut self) -> dexwm_plan::Result<()> {
        self.stops += 1;
        Ok(())
    }
}

fn context() -> ExecutionContext {
    ExecutionContext { steps: STEPS, update: 0, seed: 3 }
}

#[test]
fn a_skill_on_hardware_moves_the_clay_as_the_simulator_does_and_is_recorded_as_seen() {
    let setup = small_setup();
    let start = setup.scene(&dexwm_sim::start_q(setup.hand())).unwrap();
    // The reference: the simulator's own plant carries out the press.
    let mut reference = start.clone();
    let expected = Plant::execute(&mut reference, &press(), &context()).unwrap();
    assert!(expected.record.done && expected.record.lift == 0.0);

    let mut plant = HardwarePlant::new(&setup, SimDevices::new(start.clone()), &HardwareConfig::default()).unwrap();
    let travel = setup.hand().rest_q()[setup.hand().q_index("mount_z").unwrap()];
    let done = plant.execute(&press(), &context()).unwrap();
    let devices = plant.hardware();
    let worst = devices
        .world
        .object_particles()
        .iter()
        .zip(reference.object_particles())
        .map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f32::max))
        .fold(0.0, f32::max);
    assert!(worst < 1e-6, "the clay differs from the simulator's plant by {worst} m");
    assert!(done.record.clay_moved > 0.003, "the press moved the clay: {}", done.record.clay_moved);
    assert!(done.record.closest_approach < 0.003, "the hand touched the clay: {}", done.record.closest_approach);
    assert_eq!(done.steps, STEPS);

    // Between skills the hand travels at the travel height: over the start, then down to it.
    let iz = setup.hand().q_index("mount_z").unwrap();
    assert!(devices.moves[0][iz] >= travel && devices.moves[1][iz] < travel);
    assert!(devices.moves.last().unwrap()[iz] >= travel, "the hand rises before the last observation");

    // The episode is what the devices measured and saw, step by step.
    let episode = done.episode.unwrap();
    assert_eq!(episode.info.domain, Domain::Real);
    assert!(!episode.info.object_correspondence);
    assert_eq!(episode.object.len(), STEPS + 1);
    // Observations: the start, after each step, after rising.
    assert_eq!(devices.seen.len(), 1 + STEPS + 1);
    assert_eq!(episode.object[0], devices.seen[0]);
    for t in 1..=STEPS {
        assert_eq!(episode.object[t], devices.seen[t]);
    }
    assert_eq!(plant.observe(), *devices.seen.last().unwrap());
    assert_eq!(devices.stops, 0);
}

#[test]
fn the_closed_loop_runs_on_hardware_with_a_model_and_refuses_known_dynamics() {
    let setup = small_setup();
    let start = setup.scene(&dexwm_sim::start_q(setup.hand())).unwrap();
    let model = dexwm_plan::default_reshaping_model().unwrap();
    let target = {
        let mut s = start.clone();
        Plant::execute(&mut s, &press(), &context()).unwrap();
        s.object_particles()
    };
    let config = ClosedLoopConfig {
        planner: PlannerConfig {
            samples: 16,
            iterations: 2,
            space: SkillSpace { steps: STEPS, ..SkillSpace::default() },
            ..PlannerConfig::default()
        },
        max_skills: 1,
        success_threshold: 0.0,
        // Carry out the plan whatever it predicts: this test is about the plant.
        min_improvement: 0.0,
        margin_from_model_error: false,
        discount_by_realised_gain: false,
        ..ClosedLoopConfig::default()
    };
    let stop = AtomicBool::new(false);
    let mut plant = HardwarePlant::new(&setup, SimDevices::new(start.clone()), &HardwareConfig::default()).unwrap();
    let report =
        closed_loop(&mut plant, Dynamics::Model(std::slice::from_ref(&model)), &target, &config, &stop, &mut |_| {})
            .unwrap();
    let u = &report.updates[0];
    assert_eq!(report.skills(), 1, "predicted {} from {}", u.plan.cost, u.plan.current_cost);
    assert_eq!(report.episodes.len(), 1);
    assert_eq!(report.steps, STEPS);
    assert_eq!(report.end, dexwm_plan::Distances::between(&plant.observe(), &target).unwrap());

    let mut plant = HardwarePlant::new(&setup, SimDevices::new(start), &HardwareConfig::default()).unwrap();
    let err = closed_loop(&mut plant, Dynamics::Simulator, &target, &config, &stop, &mut |_| {}).unwrap_err();
    assert!(err.to_string().contains("no simulator"), "{err}");
}

#[test]
fn a_device_fault_stops_the_devices_and_is_reported() {
    let setup = small_setup();
    let start = setup.scene(&dexwm_sim::start_q(setup.hand())).unwrap();
    let mut devices = SimDevices::new(start);
    // The first move raises the hand (new); the fault comes on the descent to the skill's start.
    devices.fail_move = Some(3);
    let mut plant = HardwarePlant::new(&setup, devices, &HardwareConfig::default()).unwrap();
    let err = plant.execute(&press(), &context()).unwrap_err();
    assert!(err.to_string().contains("hardware: injected fault"), "{err}");
    assert_eq!(plant.hardware().stops, 1);
}

#[test]
fn a_stop_request_stops_the_devices_between_steps_and_the_loop_ends_stopped() {
    let setup = small_setup();
    let start = setup.scene(&dexwm_sim::start_q(setup.hand())).unwrap();
    let stop = AtomicBool::new(false);
    let mut devices = SimDevices::new(start);
    // Ctrl-C arrives while the skill's second model step is under way.
    devices.stop_at_move = Some((4, &stop));
    let mut plant = HardwarePlant::new(&setup, devices, &HardwareConfig::default()).unwrap().stopping_on(&stop);
    let done = plant.execute(&press(), &context()).unwrap();
    assert!(done.steps < STEPS && done.steps >= 1, "{} steps", done.steps);
    let episode = done.episode.unwrap();
    assert_eq!(episode.object.len(), done.steps + 1, "the episode ends where the hand stopped");
    let devices = plant.hardware();
    assert_eq!(devices.stops, 1);
    let iz = setup.hand().q_index("mount_z").unwrap();
    assert!(devices.moves.last().unwrap()[iz] < setup.hand().rest_q()[iz], "no move after the stop");
    // A further skill of the same update is skipped, nothing sent.
    let moves = plant.hardware().moves.len();
    let skipped = plant.execute(&press(), &context()).unwrap();
    assert!(!skipped.record.done && skipped.episode.is_none());
    assert_eq!(plant.hardware().moves.len(), moves);
}

/// Devices that see the wrong number of particles, or NaN.
struct BadEyes(usize, f32);

impl Hardware for BadEyes {
    fn q(&mut self) -> dexwm_plan::Result<Vec<f64>> {
        Ok(dexwm_sim::start_q(&dexwm_kin::builtin_hand("ability").unwrap()))
    }
    fn move_to(&mut self, q: &[f64]) -> dexwm_plan::Result<Vec<f64>> {
        Ok(q.to_vec())
    }
    fn observe(&mut self, _: &[[f32; 3]], _: usize) -> dexwm_plan::Result<Vec<[f32; 3]>> {
        Ok(vec![[0.0, 0.0, self.1]; self.0])
    }
    fn stop(&mut self) -> dexwm_plan::Result<()> {
        Ok(())
    }
}

#[test]
fn observations_of_the_wrong_size_or_not_finite_are_refused() {
    let setup = small_setup();
    let n = setup.config().n_object;
    for (bad, what) in [(BadEyes(n - 1, 0.0), "got 99 points"), (BadEyes(n, f32::NAN), "finite")] {
        let err = HardwarePlant::new(&setup, bad, &HardwareConfig::default()).err().unwrap();
        assert!(err.to_string().contains(what), "{err}");
    }
    let bad_height = HardwareConfig { travel_height: Some(f64::NAN) };
    let err = HardwarePlant::new(&setup, BadEyes(n, 0.0), &bad_height).err().unwrap();
    assert!(err.to_string().contains("travel_height"), "{err}");
}
