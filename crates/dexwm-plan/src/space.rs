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
/// rotation during the skill (a stroke's travel), and the amount (closing
/// fraction of a pinch, depth of a press or a stroke); each normalised to [-1, 1].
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
    /// Range of a stroke's descent from above the clay's top (m).
    pub stroke_depth: [f64; 2],
    /// Range of a stroke's travel along the table (m).
    pub travel: [f64; 2],
    /// How far a stroke curls the index before it starts, in [0, 1].
    pub stroke_curl: f64,
    /// Start height of the hand's lowest point above the clay (m).
    pub clearance: f64,
    /// Presses start where the hand first comes within the clearance of the clay
    /// ([`dexwm_sim::SkillPlacement::press_to_contact`]): set it to match the
    /// data the model was trained on (off for the embedded models).
    pub press_to_contact: bool,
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
            skills: Skill::PAPER.to_vec(),
            offset: 0.01,
            footprint_margin: None,
            yaw: 0.6,
            close: [0.3, 0.9],
            depth: [0.005, 0.02],
            stroke_depth: dexwm_sim::STROKE_DEPTH,
            travel: dexwm_sim::STROKE_TRAVEL,
            stroke_curl: dexwm_sim::STROKE_CURL,
            clearance: 0.002,
            press_to_contact: false,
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
        let finite = [
            self.offset,
            margin,
            self.yaw,
            self.close[0],
            self.close[1],
            self.depth[0],
            self.depth[1],
            self.stroke_depth[0],
            self.stroke_depth[1],
            self.travel[0],
            self.travel[1],
            self.stroke_curl,
            self.clearance,
        ];
        if self.skills.is_empty() || self.steps == 0 {
            return Err(PlanError::Config("the skill space needs at least one skill and one step".into()));
        }
        if !finite.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(PlanError::Config(format!("skill space ranges must be finite and non-negative: {self:?}")));
        }
        let increasing = [self.close, self.depth, self.stroke_depth, self.travel].iter().all(|r| r[0] <= r[1]);
        if !increasing || self.close[1] > 1.0 || self.stroke_curl > 1.0 {
            return Err(PlanError::Config(format!(
                "skill space: close, depth, stroke_depth and travel must be increasing ranges, close and stroke_curl within [0, 1]: {self:?}"
            )));
        }
        Ok(())
    }

    /// The placement a choice stands for, next to `object` (where the observed particles are).
    pub fn decode(&self, choice: &SkillChoice, object: &ClayPose) -> SkillPlacement {
        let skill = self.skills[choice.skill.min(self.skills.len() - 1)];
        let v = choice.params.map(|x| x.clamp(-1.0, 1.0));
        let lerp = |r: [f64; 2], x: f64| r[0] + (r[1] - r[0]) * (x + 1.0) / 2.0;
        let (yaw, close, depth, travel) = match skill {
            Skill::PalmPress => (self.yaw * v[3], 0.0, self.clearance + lerp(self.depth, v[4]), 0.0),
            // A stroke goes straight along its start yaw; the twist's parameter is its travel.
            Skill::FingerStroke => {
                (0.0, self.stroke_curl, self.clearance + lerp(self.stroke_depth, v[4]), lerp(self.travel, v[3]))
            }
            _ => (self.yaw * v[3], lerp(self.close, v[4]), 0.0, 0.0),
        };
        SkillPlacement {
            skill,
            yaw0: PI * v[YAW0],
            yaw,
            close,
            depth,
            travel,
            offset: match self.footprint_margin {
                None => [self.offset * v[0], self.offset * v[1]],
                Some(margin) => object.footprint_offset(margin, [v[0], v[1]]),
            },
            clearance: self.clearance,
            press_to_contact: self.press_to_contact,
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

#[cfg(test)]
mod tests {
    use super::*;

    fn pose() -> ClayPose {
        ClayPose { centroid: [0.0, 0.0, 0.02], centre: [0.0, 0.0, 0.02], extent: [0.055, 0.055, 0.04] }
    }

    #[test]
    fn a_stroke_decodes_its_travel_and_depth_and_goes_straight() {
        let space = SkillSpace { skills: Skill::ALL.to_vec(), ..SkillSpace::default() };
        let stroke = Skill::ALL.iter().position(|&s| s == Skill::FingerStroke).unwrap();
        let p = space.decode(&SkillChoice { skill: stroke, params: [0.5, -0.5, 0.25, -1.0, 1.0] }, &pose());
        assert_eq!(p.skill, Skill::FingerStroke);
        assert_eq!((p.yaw, p.close), (0.0, space.stroke_curl));
        assert!((p.travel - space.travel[0]).abs() < 1e-12, "{p:?}");
        assert!((p.depth - (space.clearance + space.stroke_depth[1])).abs() < 1e-12, "{p:?}");
        assert!((p.yaw0 - PI * 0.25).abs() < 1e-12);
        let p = space.decode(&SkillChoice { skill: stroke, params: [0.0, 0.0, 0.0, 1.0, -1.0] }, &pose());
        assert!(
            (p.travel - space.travel[1]).abs() < 1e-12
                && (p.depth - space.clearance - space.stroke_depth[0]).abs() < 1e-12
        );
        // The other skills keep no travel.
        let press = space.decode(&SkillChoice { skill: 1, params: [0.0, 0.0, 0.0, 1.0, 1.0] }, &pose());
        assert_eq!((press.skill, press.travel), (Skill::PalmPress, 0.0));
        assert!((press.yaw - space.yaw).abs() < 1e-12);
    }

    #[test]
    fn stroke_ranges_are_checked_and_parse_from_config_files() {
        let space: SkillSpace =
            serde_json::from_str(r#"{"skills": ["palm_press", "finger_stroke"], "travel": [0.02, 0.03]}"#).unwrap();
        assert_eq!(space.skills, vec![Skill::PalmPress, Skill::FingerStroke]);
        assert_eq!(space.travel, [0.02, 0.03]);
        space.validate().unwrap();
        assert_eq!(SkillSpace::default().skills, Skill::PAPER.to_vec(), "the default is what the embedded models know");
        for bad in [
            SkillSpace { travel: [0.03, 0.02], ..SkillSpace::default() },
            SkillSpace { stroke_depth: [-0.01, 0.02], ..SkillSpace::default() },
            SkillSpace { stroke_curl: 1.5, ..SkillSpace::default() },
        ] {
            assert!(bad.validate().unwrap_err().to_string().contains("skill space"), "{bad:?}");
        }
    }
}
