//! The planner's search spaces: a candidate is a sequence of skills, each
//! with five normalised continuous parameters that decode to a placement
//! relative to the object: a [`SkillPlacement`] on clay ([`SkillSpace`]) or a
//! straight-line [`PushPlacement`] against the box ([`PushSpace`]).

use crate::error::PlanError;
use crate::reshaping::ClayPose;
use dexwm_kin::Skill;
use dexwm_sim::{PushPlacement, SkillPlacement};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Continuous parameters per skill: contact offset x and y, start yaw,
/// rotation during the skill, and the amount (closing fraction of a pinch or
/// depth of a press); each normalised to [-1, 1].
pub const PARAMS_PER_SKILL: usize = 5;

/// Index of the start yaw among the parameters: it wraps around instead of clipping.
pub const YAW0: usize = 2;

/// The ranges the normalised parameters map to. Recorded with every plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SkillSpace {
    /// Skills the planner may choose.
    pub skills: Vec<Skill>,
    /// Largest offset of the contact point from the object's centre, per axis (m),
    /// where `footprint_margin` is not set.
    pub offset: f64,
    /// Where set, the contact point ranges over the observed object's footprint
    /// (its bounding box in the table plane) and this far beyond its edges (m),
    /// so that pinches can work across an edge or a corner and presses one part
    /// only; `offset` is then not used. `false` in a config file: offsets about the centre.
    #[serde(with = "dexwm_sim::number_or_false")]
    pub footprint_margin: Option<f64>,
    /// Largest twist during a skill (rad), about the vertical axis through its contact point.
    pub yaw: f64,
    /// Range of the closing fraction of pinches.
    pub close: [f64; 2],
    /// Range of the press depth below the clay top (m).
    pub depth: [f64; 2],
    /// Start height of the hand's lowest point above the clay (m).
    pub clearance: f64,
    /// Model steps per skill: match the data the model was trained on.
    pub steps: usize,
}

impl Default for SkillSpace {
    /// The ranges of the random data the embedded model was trained on: contact
    /// points within ±1 cm of the clay's centre. For a model trained on the
    /// sampler's current default, set `footprint_margin` to
    /// [`dexwm_sim::FOOTPRINT_MARGIN`] (with the embedded model the footprint
    /// space ended T farther from its target, docs/planning.md).
    fn default() -> Self {
        Self {
            skills: Skill::ALL.to_vec(),
            offset: 0.01,
            footprint_margin: None,
            yaw: 0.6,
            close: [0.3, 0.9],
            depth: [0.005, 0.02],
            clearance: 0.002,
            steps: 8,
        }
    }
}

/// One skill of a candidate: which skill and its normalised parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SkillChoice {
    /// Index into [`SkillSpace::skills`].
    pub skill: usize,
    /// Normalised parameters in [-1, 1].
    pub params: [f64; PARAMS_PER_SKILL],
}

impl SkillSpace {
    /// Refuses empty or reversed ranges.
    pub fn validate(&self) -> Result<(), PlanError> {
        let margin = self.footprint_margin.unwrap_or(0.0);
        let finite =
            [self.offset, margin, self.yaw, self.close[0], self.close[1], self.depth[0], self.depth[1], self.clearance];
        if self.skills.is_empty() || self.steps == 0 {
            return Err(PlanError::Config("the skill space needs at least one skill and one step".into()));
        }
        if !finite.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(PlanError::Config(format!("skill space ranges must be finite and non-negative: {self:?}")));
        }
        if self.close[0] > self.close[1] || self.close[1] > 1.0 || self.depth[0] > self.depth[1] {
            return Err(PlanError::Config(format!(
                "close must be an increasing range within [0, 1] and depth increasing: {self:?}"
            )));
        }
        Ok(())
    }

    /// The placement a choice stands for, next to `object` (where the observed particles are).
    pub fn decode(&self, choice: &SkillChoice, object: &ClayPose) -> SkillPlacement {
        let skill = self.skills[choice.skill.min(self.skills.len() - 1)];
        let v = choice.params.map(|x| x.clamp(-1.0, 1.0));
        let lerp = |r: [f64; 2], x: f64| r[0] + (r[1] - r[0]) * (x + 1.0) / 2.0;
        let (close, depth) = match skill {
            Skill::PalmPress => (0.0, self.clearance + lerp(self.depth, v[4])),
            _ => (lerp(self.close, v[4]), 0.0),
        };
        SkillPlacement {
            skill,
            yaw0: PI * v[YAW0],
            yaw: self.yaw * v[3],
            close,
            depth,
            offset: match self.footprint_margin {
                None => [self.offset * v[0], self.offset * v[1]],
                Some(margin) => object.footprint_offset(margin, [v[0], v[1]]),
            },
            clearance: self.clearance,
        }
    }
}

/// What the optimiser searches: discrete skills, each with
/// [`PARAMS_PER_SKILL`] normalised parameters, decoded to a placement.
pub trait ActionSpace: Sync + Serialize {
    /// What one decoded skill is.
    type Placement: Clone + Send + Sync + Serialize + std::fmt::Debug;

    /// Number of discrete skills.
    fn skills(&self) -> usize;

    /// Model steps per skill.
    fn steps(&self) -> usize;

    /// The placement a choice stands for, next to `object` (where the observed particles are).
    fn decode(&self, choice: &SkillChoice, object: &ClayPose) -> Self::Placement;

    /// Refuses empty or reversed ranges.
    fn validate(&self) -> Result<(), PlanError>;
}

impl ActionSpace for SkillSpace {
    type Placement = SkillPlacement;

    fn skills(&self) -> usize {
        self.skills.len()
    }

    fn steps(&self) -> usize {
        self.steps
    }

    fn decode(&self, choice: &SkillChoice, object: &ClayPose) -> SkillPlacement {
        SkillSpace::decode(self, choice, object)
    }

    fn validate(&self) -> Result<(), PlanError> {
        SkillSpace::validate(self)
    }
}

/// Straight-line pushes of the box (one skill). Parameters: sideways offset
/// of the line, (unused), push direction (wraps: any side of the box), hand
/// yaw relative to the direction, push distance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PushSpace {
    /// Largest sideways offset of the line from the box centre (m).
    pub offset: f64,
    /// Largest hand yaw relative to the direction (rad).
    pub yaw: f64,
    /// Range of the push distance (m).
    pub distance: [f64; 2],
    /// Start gap between the hand's front and the box (m).
    pub gap: f64,
    /// Model steps per push: match the data the model was trained on.
    pub steps: usize,
}

impl Default for PushSpace {
    /// The ranges of the random data collection (`dexwm_sim::PushSampler`: 4 to 12 mm per
    /// 0.1 s step), with pushes of 10 steps and a line offset reaching the box's corners.
    fn default() -> Self {
        Self { offset: 0.04, yaw: 0.3, distance: [0.04, 0.12], gap: 0.01, steps: 10 }
    }
}

impl ActionSpace for PushSpace {
    type Placement = PushPlacement;

    fn skills(&self) -> usize {
        1
    }

    fn steps(&self) -> usize {
        self.steps
    }

    fn decode(&self, choice: &SkillChoice, _: &ClayPose) -> PushPlacement {
        let v = choice.params.map(|x| x.clamp(-1.0, 1.0));
        let lerp = |r: [f64; 2], x: f64| r[0] + (r[1] - r[0]) * (x + 1.0) / 2.0;
        PushPlacement {
            direction: PI * v[YAW0],
            offset: self.offset * v[0],
            yaw: self.yaw * v[3],
            distance: lerp(self.distance, v[4]),
            gap: self.gap,
        }
    }

    fn validate(&self) -> Result<(), PlanError> {
        let values = [self.offset, self.yaw, self.distance[0], self.distance[1], self.gap];
        if self.steps == 0 || !values.iter().all(|v| v.is_finite() && *v >= 0.0) || self.distance[0] > self.distance[1]
        {
            return Err(PlanError::Config(format!(
                "push space: ranges must be finite, non-negative and increasing, steps >= 1: {self:?}"
            )));
        }
        Ok(())
    }
}

/// Wraps a normalised angle into [-1, 1).
pub fn wrap_unit(x: f64) -> f64 {
    (x + 1.0).rem_euclid(2.0) - 1.0
}
