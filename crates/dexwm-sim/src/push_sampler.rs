//! The paper's random pushing actions: a straight-line wrist trajectory in
//! the table plane toward the box, perturbed with Gaussian noise, with a
//! random number of fingers extended and the rest curled.

use crate::error::{Result, check_non_negative, check_range, config_err};
use crate::push_placement::push_start;
use crate::pushing::PushingSetup;
use dexwm_kin::Hand;
use rand::RngExt;
use rand::seq::SliceRandom;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// Parameters of the random pushing motions. Recorded with the data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PushSampler {
    /// Model steps per episode (the episode records `steps + 1` states).
    pub steps: usize,
    /// Range of wrist speeds along the line (m/s).
    pub speed: [f64; 2],
    /// Range of the initial gap between the hand's front and the box (m).
    pub gap: [f64; 2],
    /// Largest sideways offset of the line from the box centre (m).
    pub aim_offset: f64,
    /// Largest yaw of the hand relative to the push direction (rad).
    pub yaw_offset: f64,
    /// Range of the hand's height above the lowest allowed one (m).
    pub height: [f64; 2],
    /// Standard deviation of the wrist position noise per step (m).
    pub noise_xy: f64,
    /// Standard deviation of the wrist yaw noise per step (rad).
    pub noise_yaw: f64,
    /// Standard deviation of the finger joint noise per step (rad or m).
    pub noise_joints: f64,
    /// How far curled fingers bend, as a fraction of each flexion joint's range.
    pub curl: f64,
}

impl Default for PushSampler {
    fn default() -> Self {
        Self {
            steps: 20,
            speed: [0.04, 0.12],
            gap: [0.005, 0.03],
            aim_offset: 0.03,
            yaw_offset: 0.3,
            height: [0.0, 0.02],
            noise_xy: 0.002,
            noise_yaw: 0.02,
            noise_joints: 0.02,
            curl: 0.8,
        }
    }
}

/// One sampled episode: where things start and the wrist and joint targets of every step.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PushEpisodePlan {
    /// Box start position on the table (m).
    pub box_xy: [f64; 2],
    /// Box start yaw (rad).
    pub box_yaw: f64,
    /// Push direction in the table plane (rad).
    pub direction: f64,
    /// Wrist speed along the line (m/s).
    pub speed: f64,
    /// Fingers extended toward the box (the others are curled).
    pub extended: Vec<String>,
    /// Start configuration.
    pub q0: Vec<f64>,
    /// Target configuration of each step, already within limits and above the table.
    pub targets: Vec<Vec<f64>>,
    /// Number of configurations (of `q0` and the targets) the table clamp raised.
    pub table_clamps: usize,
}

impl PushSampler {
    /// Refuses values that make no sense.
    pub fn validate(&self) -> Result<()> {
        check_range("sampler.speed", self.speed)?;
        check_range("sampler.gap", self.gap)?;
        check_range("sampler.height", self.height)?;
        for (what, v) in [
            ("sampler.aim_offset", self.aim_offset),
            ("sampler.yaw_offset", self.yaw_offset),
            ("sampler.noise_xy", self.noise_xy),
            ("sampler.noise_yaw", self.noise_yaw),
            ("sampler.noise_joints", self.noise_joints),
        ] {
            check_non_negative(what, v)?;
        }
        if !(0.0..=1.0).contains(&self.curl) {
            return Err(config_err("sampler.curl", format!("must be within [0, 1], got {}", self.curl)));
        }
        if self.steps == 0 {
            return Err(config_err("sampler.steps", "must be at least 1"));
        }
        Ok(())
    }

    /// Samples one episode for `setup` from `rng`.
    pub fn plan(&self, setup: &PushingSetup, rng: &mut impl rand::Rng) -> Result<PushEpisodePlan> {
        let hand = setup.hand();
        let config = setup.config();
        let uniform =
            |rng: &mut dyn rand::Rng, r: [f64; 2]| if r[1] > r[0] { rng.random_range(r[0]..r[1]) } else { r[0] };
        let normal = |sd: f64| Normal::new(0.0, sd).map_err(|e| config_err("sampler noise", e.to_string()));
        let (nxy, nyaw, nj) = (normal(self.noise_xy)?, normal(self.noise_yaw)?, normal(self.noise_joints)?);

        let box_yaw = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let direction = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let yaw = direction + uniform(rng, [-self.yaw_offset, self.yaw_offset]);
        let speed = uniform(rng, self.speed);

        // Finger posture: k random fingers extended, the others curled.
        let mut fingers: Vec<_> = hand.spec().fingers.iter().collect();
        fingers.shuffle(rng);
        let k = rng.random_range(0..=fingers.len());
        let mut posture = hand.rest_q();
        let mut extended = Vec::new();
        for (i, f) in fingers.iter().enumerate() {
            if i < k {
                extended.push(format!("{:?}", f.name).to_lowercase());
                continue;
            }
            for j in &f.joints {
                if let Some(qi) = hand.q_index(j) {
                    curl_joint(hand, qi, self.curl, &mut posture);
                }
            }
        }
        extended.sort();

        let index = |name: &str| hand.q_index(name);
        let (ix, iy, iyaw) = (index("mount_x"), index("mount_y"), index("mount_yaw"));
        let set = |q: &mut [f64], i: Option<usize>, v: f64| {
            if let Some(i) = i {
                q[i] = v;
            }
        };
        let d = [direction.cos(), direction.sin()];
        let mut scratch = hand.scratch();
        let gap = uniform(rng, self.gap);
        let side = uniform(rng, [-self.aim_offset, self.aim_offset]);
        let mut q0 = push_start(setup, &posture, [0.0, 0.0], box_yaw, direction, yaw, side, gap, &mut scratch)?;
        let start = [ix.map_or(0.0, |i| q0[i]), iy.map_or(0.0, |i| q0[i])];
        // A random lift above the lowest allowed height.
        let mut table_clamps = 0;
        let iz = index("mount_z").unwrap_or(0);
        q0[iz] += uniform(rng, self.height);
        let step_dt = config.step_dt();

        let mut targets = Vec::with_capacity(self.steps);
        for t in 1..=self.steps {
            let mut q = posture.clone();
            q[iz] = q0[iz];
            let along = speed * step_dt * t as f64;
            set(&mut q, ix, start[0] + d[0] * along + nxy.sample(rng));
            set(&mut q, iy, start[1] + d[1] * along + nxy.sample(rng));
            set(&mut q, iyaw, yaw + nyaw.sample(rng));
            for v in q.iter_mut().skip(hand.mount_dof()) {
                *v += nj.sample(rng);
            }
            let mut q = hand.clamp(&q);
            if setup.clamp_above_table(&mut q, &mut scratch) {
                table_clamps += 1;
            }
            targets.push(q);
        }
        Ok(PushEpisodePlan { box_xy: [0.0, 0.0], box_yaw, direction, speed, extended, q0, targets, table_clamps })
    }
}

/// Bends joint `qi` to `curl` of the way from rest to its closed value.
fn curl_joint(hand: &Hand, qi: usize, curl: f64, q: &mut [f64]) {
    q[qi] += (dexwm_kin::closed_value(hand, qi) - q[qi]) * curl;
}
