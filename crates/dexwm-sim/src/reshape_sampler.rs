//! Random reshaping interactions: skills with random parameters, started
//! from a random wrist pose over the clay, one after another on the same clay.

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
    /// Range of a stroke's depth: how far the curled index descends from its
    /// start above the clay's top (m).
    pub stroke_depth: [f64; 2],
    /// Range of how far a stroke draws the finger along the table (m).
    pub travel: [f64; 2],
    /// How far a stroke curls the index before it starts, in [0, 1] (of the way to closed).
    pub stroke_curl: f64,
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
    /// Presses start where the hand first comes within the clearance of the clay
    /// ([`SkillPlacement::press_to_contact`]); off for the data of the embedded models.
    pub press_to_contact: bool,
    /// Model steps the scene settles (hand still) before the first recorded state.
    pub settle_steps: usize,
    /// Skills carried out one after the other on the same clay, each recorded
    /// as its own episode: the first starts from the block, the others from
    /// the clay the one before left, placed against its tracked particles as
    /// the planner places skills against the observed clay. With 1 every
    /// episode starts from the block, and a model trained on such data never
    /// sees the worked clay a closed loop plans from after its first skill.
    pub skills_per_clay: usize,
}

/// Where a skill's contact point may lie: the clay's extent in the table
/// plane, relative to the point skills are placed from (the block's centre,
/// or the centroid of the observed particles).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// Lowest x and y of the clay, relative to the placement centre (m).
    pub lo: [f64; 2],
    /// Highest x and y (m).
    pub hi: [f64; 2],
}

impl Footprint {
    /// Of a block of edge lengths `block` centred at the origin.
    pub fn block(block: [f64; 3]) -> Self {
        Self { lo: [-block[0] / 2.0, -block[1] / 2.0], hi: [block[0] / 2.0, block[1] / 2.0] }
    }

    /// Of particles, relative to their centroid (where [`Obstacle::Cloud`] places skills from);
    /// `None` where there are none or one is not finite.
    pub fn cloud(particles: &[[f32; 3]]) -> Option<Self> {
        CloudBounds::of(particles).map(|b| b.footprint())
    }
}

/// The centroid and the axis-aligned bounding box of a cloud of particles
/// (m): where observed clay is, for placing skills next to it (the sampler's
/// chained skills and the planner's alike).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CloudBounds {
    /// Mean particle position.
    pub centroid: [f64; 3],
    /// Lowest coordinates.
    pub lo: [f64; 3],
    /// Highest coordinates.
    pub hi: [f64; 3],
}

impl CloudBounds {
    /// Of `particles`; `None` where there are none or one is not finite.
    pub fn of(particles: &[[f32; 3]]) -> Option<Self> {
        if particles.is_empty() || particles.iter().flatten().any(|v| !v.is_finite()) {
            return None;
        }
        let (mut lo, mut hi, mut sum) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3], [0.0; 3]);
        for p in particles {
            for k in 0..3 {
                let v = p[k] as f64;
                lo[k] = lo[k].min(v);
                hi[k] = hi[k].max(v);
                sum[k] += v;
            }
        }
        let n = particles.len() as f64;
        Some(Self { centroid: sum.map(|s| s / n), lo, hi })
    }

    /// Centre of the bounding box.
    pub fn centre(&self) -> [f64; 3] {
        [0, 1, 2].map(|k| (self.lo[k] + self.hi[k]) / 2.0)
    }

    /// Edge lengths of the bounding box.
    pub fn extent(&self) -> [f64; 3] {
        [0, 1, 2].map(|k| self.hi[k] - self.lo[k])
    }

    /// The footprint in the table plane, relative to the centroid.
    pub fn footprint(&self) -> Footprint {
        Footprint {
            lo: [self.lo[0] - self.centroid[0], self.lo[1] - self.centroid[1]],
            hi: [self.hi[0] - self.centroid[0], self.hi[1] - self.centroid[1]],
        }
    }
}

/// The sampler's default `footprint_margin` (m), for the planner's skill space
/// too with a model trained on such data: contact points over the whole clay
/// and 1 cm beyond its edges, so that pinches work across edges and corners
/// and presses one part only.
pub const FOOTPRINT_MARGIN: f64 = 0.01;

/// The default range of a stroke's descent from above the clay's top (m):
/// from the top centimetre of a 4 cm block to its bottom half.
pub const STROKE_DEPTH: [f64; 2] = [0.01, 0.035];

/// The default range of a stroke's travel along the table (m): up to most of
/// a 5.5 cm block's width.
pub const STROKE_TRAVEL: [f64; 2] = [0.01, 0.04];

/// How far a stroke curls the index by default: enough that the index leads,
/// the hand's lowest part on every built-in hand (its distal link; the LEAP
/// Hand's middle one).
pub const STROKE_CURL: f64 = 0.6;

impl Default for ReshapeSampler {
    fn default() -> Self {
        Self {
            steps: 8,
            skills: Skill::PAPER.to_vec(),
            yaw: 0.6,
            close: [0.3, 0.9],
            depth: [0.005, 0.02],
            stroke_depth: STROKE_DEPTH,
            travel: STROKE_TRAVEL,
            stroke_curl: STROKE_CURL,
            offset: 0.01,
            footprint_margin: Some(FOOTPRINT_MARGIN),
            clearance: [0.0, 0.005],
            press_to_contact: false,
            settle_steps: 1,
            skills_per_clay: 4,
        }
    }
}

impl ReshapeSampler {
    /// Refuses values that make no sense.
    pub fn validate(&self) -> Result<()> {
        check_range("sampler.close", self.close)?;
        check_range("sampler.depth", self.depth)?;
        check_range("sampler.clearance", self.clearance)?;
        check_range("sampler.stroke_depth", self.stroke_depth)?;
        check_range("sampler.travel", self.travel)?;
        if !(0.0..=1.0).contains(&self.stroke_curl) {
            return Err(config_err(
                "sampler.stroke_curl",
                format!("expected a fraction in [0, 1], found {}", self.stroke_curl),
            ));
        }
        if self.close[1] > 1.0 {
            return Err(config_err("sampler.close", "closing fractions are at most 1"));
        }
        check_non_negative("sampler.yaw", self.yaw)?;
        check_non_negative("sampler.offset", self.offset)?;
        check_non_negative("sampler.footprint_margin", self.footprint_margin.unwrap_or(0.0))?;
        if self.steps == 0 || self.skills.is_empty() || self.skills_per_clay == 0 {
            return Err(config_err("sampler", "needs at least one step, one skill and one skill per clay"));
        }
        Ok(())
    }

    /// Samples one skill next to the initial block: a [`placement`](Self::placement).
    pub fn plan(&self, setup: &ReshapingSetup, rng: &mut impl rand::Rng) -> Result<ReshapePlan> {
        let block = setup.config().block_size;
        let placement = self.placement(block, rng)?;
        place_skill(setup, &Obstacle::Block(block), &placement, self.steps)
    }

    /// Samples one skill next to the clay as `particles` show it (world
    /// coordinates): a [`placement_over`](Self::placement_over) their footprint.
    pub fn plan_next_to(
        &self,
        setup: &ReshapingSetup,
        particles: &[[f32; 3]],
        rng: &mut impl rand::Rng,
    ) -> Result<ReshapePlan> {
        let footprint = Footprint::cloud(particles)
            .ok_or_else(|| config_err("clay particles", "expected a non-empty finite cloud"))?;
        let placement = self.placement_over(footprint, rng)?;
        place_skill(setup, &Obstacle::Cloud(particles), &placement, self.steps)
    }

    /// Draws one skill placement next to a block of edge lengths `block`
    /// centred at the origin ([`placement_over`](Self::placement_over) its footprint).
    /// Random reachable targets draw their skills here too, so that they are
    /// what the random data and the planner can do.
    pub fn placement(&self, block: [f64; 3], rng: &mut impl rand::Rng) -> Result<SkillPlacement> {
        self.placement_over(Footprint::block(block), rng)
    }

    /// Draws one skill placement: the skill, start yaw, twist, amount and
    /// contact offset, the offset over `footprint` and `footprint_margin`
    /// beyond it (or within `offset` of the centre).
    pub fn placement_over(&self, footprint: Footprint, rng: &mut impl rand::Rng) -> Result<SkillPlacement> {
        self.validate()?;
        let uniform =
            |rng: &mut dyn rand::Rng, r: [f64; 2]| if r[1] > r[0] { rng.random_range(r[0]..r[1]) } else { r[0] };
        let skill = self.skills[rng.random_range(0..self.skills.len())];
        let yaw0 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let yaw = uniform(rng, [-self.yaw, self.yaw]);
        let close = uniform(rng, self.close);
        let reach = |k: usize| match self.footprint_margin {
            Some(m) => [footprint.lo[k] - m, footprint.hi[k] + m],
            None => [-self.offset, self.offset],
        };
        let offset = [uniform(rng, reach(0)), uniform(rng, reach(1))];
        let clearance = uniform(rng, self.clearance);
        let (yaw, close, depth, travel) = match skill {
            Skill::PalmPress => (yaw, 0.0, clearance + uniform(rng, self.depth), 0.0),
            // A stroke goes straight: its start yaw is its direction.
            Skill::FingerStroke => {
                (0.0, self.stroke_curl, clearance + uniform(rng, self.stroke_depth), uniform(rng, self.travel))
            }
            _ => (yaw, close, 0.0, 0.0),
        };
        Ok(SkillPlacement {
            skill,
            yaw0,
            yaw,
            close,
            depth,
            travel,
            offset,
            clearance,
            press_to_contact: self.press_to_contact,
        })
    }
}
