//! Plasticine Reshaping as a plant of the closed loop: skills placed next to
//! the observed clay, the MPM simulator as the plant and as the
//! known-dynamics predictor, and where the clay is.

use crate::closed_loop::{Carried, Execution, ExecutionContext, Plant};
use crate::cost::closest_distance;
use crate::error::{PlanError, Result};
use crate::planner::PlannerConfig;
use crate::predictor::{JointMotion, Placer, Predictor, Timing};
use crate::space::SkillSpace;
use dexwm_data::Task;
use dexwm_kin::{Hand, ParticleSet, SkillParams};
use dexwm_sim::{
    CloudBounds, EpisodeData, Obstacle, ReshapingScene, ReshapingSetup, SkillPlacement, peak_speed, place_skill,
};
use serde::Serialize;
use std::borrow::Cow;
use std::time::Instant;

impl Placer for ReshapingSetup {
    type Placement = SkillPlacement;

    fn hand(&self) -> &Hand {
        ReshapingSetup::hand(self)
    }

    fn hand_particles(&self) -> &ParticleSet {
        &self.hand_particles
    }

    fn place(&self, object: &[[f32; 3]], placement: &SkillPlacement, steps: usize) -> Result<JointMotion> {
        let plan = place_skill(self, &Obstacle::Cloud(object), placement, steps)?;
        Ok(JointMotion { q0: plan.q0, targets: plan.targets })
    }
}

/// Where the clay is: the centroid, the bounding-box centre and the extent
/// (bounding-box edges) of its particles (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ClayPose {
    /// Mean particle position.
    pub centroid: [f64; 3],
    /// Centre of the particles' axis-aligned bounding box.
    pub centre: [f64; 3],
    /// Edge lengths of that box.
    pub extent: [f64; 3],
}

impl ClayPose {
    /// Of `particles`; refuses an empty or non-finite cloud.
    pub fn of(particles: &[[f32; 3]]) -> Result<Self> {
        let b = CloudBounds::of(particles).ok_or_else(|| {
            PlanError::Input(format!(
                "clay particles: expected a non-empty finite cloud, got {} points",
                particles.len()
            ))
        })?;
        Ok(Self { centroid: b.centroid, centre: b.centre(), extent: b.extent() })
    }

    /// The offset from the centroid (where skills are placed from) of the point
    /// `v` ∈ [-1, 1]² over the footprint (the bounding box in the table plane)
    /// grown by `margin`: -1 and 1 are `margin` beyond the edges.
    pub fn footprint_offset(&self, margin: f64, v: [f64; 2]) -> [f64; 2] {
        [0, 1].map(|k| self.centre[k] + v[k].clamp(-1.0, 1.0) * (self.extent[k] / 2.0 + margin) - self.centroid[k])
    }
}

/// One skill carried out in the plant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExecutedSkill {
    /// As planned.
    pub placement: SkillPlacement,
    /// As carried out (slowed down where the simulator needs it).
    pub params: SkillParams,
    /// How far the hand was raised over clay the observation missed (m).
    pub lift: f64,
    /// False where the hand could not be placed at all (skipped).
    pub done: bool,
    /// The fastest any hand particle moved in one model step, over the step's duration (m/s).
    pub peak_speed: f64,
    /// How far the clay moved over the skill (m): the largest displacement of a
    /// tracked particle in the simulator; on hardware, where observed particles do
    /// not correspond, the Hausdorff distance between the observations before and
    /// after (perception noise included). Near 0 where the hand did not touch the clay.
    pub clay_moved: f64,
    /// The closest any hand particle came to an object particle at a model step of
    /// the skill (m; on hardware, to the clay as observed before the skill): within
    /// about the particles' spacing where the hand touched the clay.
    pub closest_approach: f64,
    /// Whether the hand touched the clay: `closest_approach` below [`TOUCH_DISTANCE`].
    pub touched: bool,
}

impl Carried for ExecutedSkill {
    fn carried_out(&self) -> bool {
        self.done
    }

    fn describe(&self) -> String {
        let name = self.placement.skill.name();
        if !self.done {
            return format!("{name}: skipped (the hand could not be placed over the clay)");
        }
        let touch = if self.touched { "touched the clay" } else { "missed the clay" };
        format!(
            "{name}: {touch} (hand within {:.1} mm of it), clay moved {:.1} mm",
            self.closest_approach * 1e3,
            self.clay_moved * 1e3
        )
    }
}

/// A hand closer than this to the clay (m) touched it: about the spacing of the
/// object's particles (300 in a 5.5 cm block are 6 mm apart, half of that to the
/// nearest one from a surface).
pub const TOUCH_DISTANCE: f64 = 0.004;

/// The reshaping simulator itself as a predictor: each query branches the scene.
pub struct ReshapingSimPredictor<'s, 'a> {
    scene: &'s ReshapingScene<'a>,
    object: Vec<[f32; 3]>,
}

impl<'s, 'a> ReshapingSimPredictor<'s, 'a> {
    /// Predicts from the state of `scene`.
    pub fn new(scene: &'s ReshapingScene<'a>) -> Self {
        Self { object: scene.object_particles(), scene }
    }
}

impl<'a> Predictor for ReshapingSimPredictor<'_, 'a> {
    type Scratch = ();
    type Placement = SkillPlacement;
    type State = ReshapingScene<'a>;

    fn object(&self) -> &[[f32; 3]] {
        &self.object
    }

    fn start(&self) -> ReshapingScene<'a> {
        self.scene.clone()
    }

    fn particles<'s>(&self, scene: &'s ReshapingScene<'a>) -> Cow<'s, [[f32; 3]]> {
        Cow::Owned(scene.object_particles())
    }

    fn advance(
        &self,
        scene: &mut ReshapingScene<'a>,
        placement: &SkillPlacement,
        steps: usize,
        _: &mut (),
        timing: &mut Timing,
    ) -> Result<bool> {
        let t = Instant::now();
        let plan = place_skill(scene.setup(), &Obstacle::Cloud(&scene.object_particles()), placement, steps)?;
        timing.placement += t.elapsed();
        let t = Instant::now();
        let done = scene.execute_skill::<PlanError>(&plan, &mut |_, _| Ok(()))?;
        timing.model += t.elapsed();
        Ok(done.is_some())
    }
}

impl<'a> Plant for ReshapingScene<'a> {
    type Space = SkillSpace;
    type Placer = ReshapingSetup;
    type Simulator<'s>
        = ReshapingSimPredictor<'s, 'a>
    where
        Self: 's;
    type Executed = ExecutedSkill;
    type Pose = ClayPose;

    const TASK: Task = Task::Reshaping;

    fn space(config: &PlannerConfig) -> &SkillSpace {
        &config.space
    }

    fn placer(&self) -> &ReshapingSetup {
        self.setup()
    }

    fn observe(&self) -> Vec<[f32; 3]> {
        self.object_particles()
    }

    fn dense_object(&self) -> Option<Vec<[f32; 3]>> {
        Some(self.clay_world())
    }

    fn pose(&self, object: &[[f32; 3]]) -> Result<ClayPose> {
        ClayPose::of(object)
    }

    fn simulator(&self) -> Result<ReshapingSimPredictor<'_, 'a>> {
        Ok(ReshapingSimPredictor::new(self))
    }

    fn execute(&mut self, placement: &SkillPlacement, context: &ExecutionContext) -> Result<Execution<ExecutedSkill>> {
        let setup = self.setup();
        let observed = self.object_particles();
        let substeps0 = self.substeps();
        let placed = place_skill(setup, &Obstacle::Cloud(&observed), placement, context.steps)?;
        let (hand, set, c) = (setup.hand(), &setup.hand_particles, setup.config());
        // The nominal step; a step with a fast hand lasts longer (`max_hand_speed`).
        let step_dt = c.solver.dt * c.substeps_per_step as f64;
        let mut episode =
            EpisodeData::new(hand, set, Task::Reshaping, c.n_object, step_dt, context.seed, placed.targets.len() + 1);
        let mut closest_approach = f64::INFINITY;
        let lift = self.execute_skill::<PlanError>(&placed, &mut |s, target| {
            episode.record(hand, set, s.q(), target, s.object_particles())?;
            let t = episode.hand.len() - 1;
            closest_approach = closest_approach.min(closest_distance(&episode.hand[t], &episode.object[t]));
            Ok(())
        })?;
        let after = self.object_particles();
        let clay_moved = observed
            .iter()
            .zip(&after)
            .map(|(a, b)| (0..3).map(|k| ((a[k] - b[k]) as f64).powi(2)).sum::<f64>().sqrt())
            .fold(0.0, f64::max);
        let record = ExecutedSkill {
            placement: *placement,
            params: placed.params,
            lift: lift.unwrap_or(0.0),
            done: lift.is_some(),
            peak_speed: peak_speed(setup, &placed.q0, &placed.targets)?,
            clay_moved,
            closest_approach,
            touched: closest_approach < TOUCH_DISTANCE,
        };
        let Some(lift) = lift else {
            return Ok(Execution { record, episode: None, steps: 0 });
        };
        let q = self.q().to_vec();
        episode.record(hand, set, &q, &q, self.object_particles())?;
        episode.frames = self.substeps() - substeps0;
        episode.info.params = serde_json::json!({
            "source": "dexwm plan (closed loop)",
            "update": context.update,
            "placement": placement,
            "skill": placed.params,
            "lift": lift,
            "final_step_has_no_action": true,
        });
        Ok(Execution { record, episode: Some(episode), steps: placed.targets.len() })
    }
}
