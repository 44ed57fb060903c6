//! Random reshaping interactions: one of the three skills with random
//! parameters, started from a random wrist pose over the clay.

use crate::error::{Result, check_non_negative, check_range, config_err};
use crate::reshaping::ReshapingSetup;
use crate::skill_placement::{Obstacle, ReshapePlan, SkillPlacement, place_skill};
use dexwm_kin::Skill;
use rand::RngExt;
use serde::{Deserialize, Serialize};

/// Parameters of the random reshaping interactions. Recorded with the data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReshapeSampler {
    /// Model steps of the skill (the episode records `steps + 1` states).
    pub steps: usize,
    /// Skills to draw from, uniformly.
    pub skills: Vec<Skill>,
    /// Largest twist of the hand about the contact point (rad), drawn uniformly in ±yaw.
    pub yaw: f64,
    /// Range of the closing fraction of pinches.
    pub close: [f64; 2],
    /// Range of the press depth below the first contact (m).
    pub depth: [f64; 2],
    /// Largest offset of the skill's contact point from the clay centre (m), where
    /// `footprint_margin` is not set.
    pub offset: f64,
    /// Where set, the contact point is drawn over the whole block and this far
    /// beyond its edges (m), as the planner's `SkillSpace::footprint_margin`;
    /// `offset` is then not used. `false` in a config file: offsets about the centre.
    #[serde(with = "crate::number_or_false")]
    pub footprint_margin: Option<f64>,
    /// Range of the start height of the hand's lowest point above the clay top (m).
    pub clearance: [f64; 2],
    /// Model steps the scene settles (hand still) before the first recorded state.
    pub settle_steps: usize,
}

/// The sampler's default `footprint_margin` (m), for the planner's skill space
/// too with a model trained on such data: contact points over the whole clay
/// and 1 cm beyond its edges, so that pinches work across edges and corners
/// and presses one part only.
pub const FOOTPRINT_MARGIN: f64 = 0.01;

impl Default for ReshapeSampler {
    fn default() -> Self {
        Self {
            steps: 8,
            skills: Skill::ALL.to_vec(),
            yaw: 0.6,
            close: [0.3, 0.9],
            depth: [0.005, 0.02],
            offset: 0.01,
            footprint_margin: Some(FOOTPRINT_MARGIN),
            clearance: [0.0, 0.005],
            settle_steps: 1,
        }
    }
}

impl ReshapeSampler {
    /// Refuses values that make no sense.
    pub fn validate(&self) -> Result<()> {
        check_range("sampler.close", self.close)?;
        check_range("sampler.depth", self.depth)?;
        check_range("sampler.clearance", self.clearance)?;
        if self.close[1] > 1.0 {
            return Err(config_err("sampler.close", "closing fractions are at most 1"));
        }
        check_non_negative("sampler.yaw", self.yaw)?;
        check_non_negative("sampler.offset", self.offset)?;
        check_non_negative("sampler.footprint_margin", self.footprint_margin.unwrap_or(0.0))?;
        if self.steps == 0 || self.skills.is_empty() {
            return Err(config_err("sampler", "needs at least one step and one skill"));
        }
        Ok(())
    }

    /// Samples one episode: a [`placement`](Self::placement) next to the initial block.
    pub fn plan(&self, setup: &ReshapingSetup, rng: &mut impl rand::Rng) -> Result<ReshapePlan> {
        let block = setup.config().block_size;
        let placement = self.placement(block, rng)?;
        place_skill(setup, &Obstacle::Block(block), &placement, self.steps)
    }

    /// Draws one skill placement: the skill, start yaw, twist, amount and
    /// contact offset, the offset over a footprint of `block`'s size (x, y)
    /// and `footprint_margin` beyond it (or within `offset` of the centre).
    /// Random reachable targets draw their skills here too, so that they are
    /// what the random data and the planner can do.
    pub fn placement(&self, block: [f64; 3], rng: &mut impl rand::Rng) -> Result<SkillPlacement> {
        self.validate()?;
        let uniform =
            |rng: &mut dyn rand::Rng, r: [f64; 2]| if r[1] > r[0] { rng.random_range(r[0]..r[1]) } else { r[0] };
        let skill = self.skills[rng.random_range(0..self.skills.len())];
        let yaw0 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let yaw = uniform(rng, [-self.yaw, self.yaw]);
        let close = uniform(rng, self.close);
        let reach = |k: usize| self.footprint_margin.map_or(self.offset, |m| block[k] / 2.0 + m);
        let offset = [uniform(rng, [-reach(0), reach(0)]), uniform(rng, [-reach(1), reach(1)])];
        let clearance = uniform(rng, self.clearance);
        let (close, depth) = match skill {
            Skill::PalmPress => (0.0, clearance + uniform(rng, self.depth)),
            _ => (close, 0.0),
        };
        Ok(SkillPlacement { skill, yaw0, yaw, close, depth, offset, clearance })
    }
}
