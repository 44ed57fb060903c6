//! Plasticine Reshaping on hardware as a plant of the closed loop: the same
//! loop as the simulator's, with the clay observed through perception and
//! every skill carried out by a hand on an arm. What the devices are (the
//! drivers, the safety limits, the cameras) is behind [`Hardware`]; the
//! plant places skills against the observed clay, moves the hand between
//! skills at a travel height, streams each skill one model step at a time,
//! observes the clay after every step and records the skill as a
//! real-domain episode, so that deployments become training data.

use crate::closed_loop::{Execution, ExecutionContext, Plant};
use crate::cost::{closest_distance, hausdorff};
use crate::error::{PlanError, Result};
use crate::planner::PlannerConfig;
use crate::predictor::{Predictor, Timing};
use crate::reshaping::{ClayPose, ExecutedSkill, TOUCH_DISTANCE};
use crate::space::SkillSpace;
use dexwm_data::{Domain, Task};
use dexwm_sim::{EpisodeData, Obstacle, ReshapingSetup, SkillPlacement, peak_speed, place_skill};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// What the hardware plant needs of the devices. Configurations are the
/// hand model's q: its mount coordinates (the wrist pose the arm holds, in
/// the table frame) then its actuated joints, as [`dexwm_kin::Hand::joint_names`].
pub trait Hardware {
    /// The configuration measured now.
    fn q(&mut self) -> Result<Vec<f64>>;

    /// Moves to `q` within the devices' own limits and returns the
    /// configuration measured on arrival.
    fn move_to(&mut self, q: &[f64]) -> Result<Vec<f64>>;

    /// `n` object particles as perceived now; `hand` are the hand's particles
    /// at the measured configuration, for perception to mask out.
    fn observe(&mut self, hand: &[[f32; 3]], n: usize) -> Result<Vec<[f32; 3]>>;

    /// Puts the devices in their safe state at once. Called when carrying
    /// out a skill fails; must not fail itself where it can avoid it.
    fn stop(&mut self) -> Result<()>;
}

/// How the hardware plant moves between skills.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HardwareConfig {
    /// Height of the mount (`mount_z`, m) at which the hand travels between
    /// skills and from which it observes; `None`: the hand spec's rest height.
    pub travel_height: Option<f64>,
}

/// The planner cannot predict with the hardware's dynamics: plan with a world model.
#[derive(Debug, Clone, Copy)]
pub enum NoSimulator {}

impl Predictor for NoSimulator {
    type Scratch = ();
    type Placement = SkillPlacement;
    type State = ();

    fn object(&self) -> &[[f32; 3]] {
        match *self {}
    }

    fn start(&self) {
        match *self {}
    }

    fn particles<'s>(&self, _: &'s ()) -> Cow<'s, [[f32; 3]]> {
        match *self {}
    }

    fn advance(&self, _: &mut (), _: &SkillPlacement, _: usize, _: &mut (), _: &mut Timing) -> Result<bool> {
        match *self {}
    }
}

/// Reshaping on [`Hardware`].
pub struct HardwarePlant<'s, H> {
    setup: &'s ReshapingSetup,
    hardware: H,
    /// Index of `mount_z` in q, and the height the hand travels at.
    iz: usize,
    travel_height: f64,
    observed: Vec<[f32; 3]>,
    q: Vec<f64>,
    stop: Option<&'s AtomicBool>,
}

impl<'s, H: Hardware> HardwarePlant<'s, H> {
    /// A plant of `setup`'s hand and clay size on `hardware`: measures the
    /// configuration, raises the hand to the travel height and observes.
    pub fn new(setup: &'s ReshapingSetup, mut hardware: H, config: &HardwareConfig) -> Result<Self> {
        let hand = setup.hand();
        let iz = hand
            .q_index("mount_z")
            .ok_or_else(|| PlanError::Input(format!("hand {}: hardware reshaping needs mount_z in q", hand.name())))?;
        let travel_height = config.travel_height.unwrap_or(hand.rest_q()[iz]);
        if !travel_height.is_finite() {
            return Err(PlanError::Config(format!("travel_height must be a height (m), got {travel_height}")));
        }
        let q = hardware.q()?;
        hand.check_q(&q, "measured q")?;
        let mut plant = Self { setup, hardware, iz, travel_height, observed: Vec::new(), q, stop: None };
        let up = plant.at_travel_height(&plant.q);
        plant.move_to(&up)?;
        plant.observed = plant.observe_now()?;
        Ok(plant)
    }

    /// Watches `stop` (the closed loop's stop flag, set by Ctrl-C) between the
    /// model steps of a skill: once set, the devices stop where they are, the
    /// clay is observed without moving, and the skill's episode ends there, so
    /// that the loop ends as stopped with every file written.
    pub fn stopping_on(mut self, stop: &'s AtomicBool) -> Self {
        self.stop = Some(stop);
        self
    }

    fn stop_requested(&self) -> bool {
        self.stop.is_some_and(|s| s.load(Ordering::Relaxed))
    }

    /// The devices.
    pub fn hardware(&self) -> &H {
        &self.hardware
    }

    /// The hand and clay the plant was built for.
    pub fn setup(&self) -> &'s ReshapingSetup {
        self.setup
    }

    /// The devices, given back.
    pub fn into_hardware(self) -> H {
        self.hardware
    }

    /// `q` with the mount raised to the travel height (never lowered).
    fn at_travel_height(&self, q: &[f64]) -> Vec<f64> {
        let mut q = q.to_vec();
        q[self.iz] = q[self.iz].max(self.travel_height);
        q
    }

    fn move_to(&mut self, q: &[f64]) -> Result<()> {
        // A waypoint where the hand already is needs no command.
        if q.len() == self.q.len() && q.iter().zip(&self.q).all(|(a, b)| (a - b).abs() < 1e-9) {
            return Ok(());
        }
        let measured = self.hardware.move_to(q)?;
        self.setup.hand().check_q(&measured, "measured q")?;
        self.q = measured;
        Ok(())
    }

    fn observe_now(&mut self) -> Result<Vec<[f32; 3]>> {
        let hand = self.setup.hand().particles(&self.setup.hand_particles, &self.q)?;
        let n = self.setup.config().n_object;
        let seen = self.hardware.observe(&hand, n)?;
        if seen.len() != n || seen.iter().flatten().any(|v| !v.is_finite()) {
            return Err(PlanError::Input(format!(
                "hardware observation: expected {n} finite object particles, got {} points",
                seen.len()
            )));
        }
        Ok(seen)
    }

    /// Carries out one placed skill: travel over its start, descend, stream
    /// its steps (observing after each), rise; the episode of what was seen.
    fn carry_out(
        &mut self,
        placement: &SkillPlacement,
        context: &ExecutionContext,
    ) -> Result<Execution<ExecutedSkill>> {
        let before = self.observed.clone();
        let placed = place_skill(self.setup, &Obstacle::Cloud(&before), placement, context.steps)?;
        if self.stop_requested() {
            // Stopped during an earlier skill of this update: this one is skipped.
            let record = ExecutedSkill {
                placement: *placement,
                params: placed.params,
                lift: 0.0,
                done: false,
                peak_speed: 0.0,
                clay_moved: 0.0,
                closest_approach: f64::INFINITY,
                touched: false,
            };
            return Ok(Execution { record, episode: None, steps: 0 });
        }
        // Over the start at the travel height, then down to it.
        let from = self.at_travel_height(&self.q);
        let over = self.at_travel_height(&placed.q0);
        for waypoint in [from, over, placed.q0.clone()] {
            self.move_to(&waypoint)?;
        }
        let (hand, set, c) = (self.setup.hand(), &self.setup.hand_particles, self.setup.config());
        let step_dt = c.solver.dt * c.substeps_per_step as f64;
        let mut episode =
            EpisodeData::new(hand, set, Task::Reshaping, c.n_object, step_dt, context.seed, placed.targets.len() + 1);
        episode.info.domain = Domain::Real;
        episode.info.object_correspondence = false;
        let started = Instant::now();
        let mut object = before.clone();
        let mut steps = 0;
        for target in &placed.targets {
            if self.stop_requested() {
                break;
            }
            episode.record(self.setup.hand(), &self.setup.hand_particles, &self.q, target, object)?;
            self.move_to(target)?;
            object = self.observe_now()?;
            steps += 1;
        }
        episode.record(self.setup.hand(), &self.setup.hand_particles, &self.q, &self.q, object.clone())?;
        let seconds = started.elapsed().as_secs_f64();
        let stopped = self.stop_requested();
        if stopped {
            // Stop where the hand is; the last observation stands.
            self.hardware.stop()?;
            self.observed = object;
        } else {
            // Rise clear of the clay and look again, unoccluded.
            let up = self.at_travel_height(&self.q);
            self.move_to(&up)?;
            self.observed = self.observe_now()?;
        }
        episode.info.params = serde_json::json!({
            "source": "dexwm deploy (closed loop on hardware)",
            "update": context.update,
            "placement": placement,
            "skill": placed.params,
            "seconds": seconds,
            "stopped_after_step": stopped.then_some(steps),
            "final_step_has_no_action": true,
        });
        // Against the clay as seen before the skill: later observations mask the
        // hand's surroundings out, so they cannot show a touch.
        let closest_approach = episode.hand.iter().map(|h| closest_distance(h, &before)).fold(f64::INFINITY, f64::min);
        let record = ExecutedSkill {
            placement: *placement,
            params: placed.params,
            lift: 0.0,
            done: true,
            peak_speed: peak_speed(self.setup, &placed.q0, &placed.targets)?,
            clay_moved: hausdorff(&before, &self.observed),
            closest_approach,
            touched: closest_approach < TOUCH_DISTANCE,
        };
        Ok(Execution { record, episode: Some(episode), steps })
    }
}

impl<H: Hardware> Plant for HardwarePlant<'_, H> {
    type Space = SkillSpace;
    type Placer = ReshapingSetup;
    type Simulator<'s>
        = NoSimulator
    where
        Self: 's;
    type Executed = ExecutedSkill;
    type Pose = ClayPose;

    const TASK: Task = Task::Reshaping;

    fn space(config: &PlannerConfig) -> &SkillSpace {
        &config.space
    }

    fn placer(&self) -> &ReshapingSetup {
        self.setup
    }

    fn observe(&self) -> Vec<[f32; 3]> {
        self.observed.clone()
    }

    fn pose(&self, object: &[[f32; 3]]) -> Result<ClayPose> {
        ClayPose::of(object)
    }

    fn simulator(&self) -> Result<NoSimulator> {
        Err(PlanError::Config("hardware has no simulator to predict with: plan with a world model".into()))
    }

    fn execute(&mut self, placement: &SkillPlacement, context: &ExecutionContext) -> Result<Execution<ExecutedSkill>> {
        let done = self.carry_out(placement, context);
        if done.is_err() {
            // The skill failed part way: the devices stop where they are. The
            // skill's error is the one reported.
            let _ = self.hardware.stop();
        }
        done
    }
}
