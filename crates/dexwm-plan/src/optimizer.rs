//! Sampling distributions over skill sequences and the two ways of refitting
//! them to scored samples: MPPI (cost-weighted average) and CEM (elite fit).

use crate::space::{PARAMS_PER_SKILL, SkillChoice, YAW0, wrap_unit};
use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// How a distribution is refitted after each iteration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Optimizer {
    /// Model-predictive path integral: the new mean is the average of the
    /// samples weighted by `exp(-(J - J_min) / λ)`, with the temperature
    /// λ = `temperature` · (mean J − min J), so the weighting does not depend on
    /// the cost's units; skill probabilities are refitted the same way. The
    /// spread stays fixed unless `update_std` (the paper's authors keep it).
    Mppi {
        /// Relative temperature: smaller trusts the best samples more.
        temperature: f64,
        /// Refit the standard deviations to the weighted samples too.
        update_std: bool,
    },
    /// Cross-entropy method: mean and spread of the `elite_fraction` best
    /// samples (at least two), blended with the old values by `smoothing`.
    Cem {
        /// Share of samples kept as elites.
        elite_fraction: f64,
        /// Weight of the old distribution in the refit, in [0, 1).
        smoothing: f64,
    },
}

impl Default for Optimizer {
    fn default() -> Self {
        Optimizer::Mppi { temperature: 0.1, update_std: false }
    }
}

impl Optimizer {
    /// Refuses parameters outside their ranges.
    pub fn validate(&self) -> Result<(), crate::PlanError> {
        match *self {
            Optimizer::Mppi { temperature, .. } if !(temperature.is_finite() && temperature > 0.0) => {
                Err(crate::PlanError::Config(format!("mppi temperature must be positive, got {temperature}")))
            }
            Optimizer::Cem { elite_fraction, smoothing }
                if !(elite_fraction > 0.0 && elite_fraction <= 1.0 && (0.0..1.0).contains(&smoothing)) =>
            {
                Err(crate::PlanError::Config(format!(
                    "cem needs elite_fraction in (0, 1] and smoothing in [0, 1), got {elite_fraction}, {smoothing}"
                )))
            }
            _ => Ok(()),
        }
    }
}

impl std::str::FromStr for Optimizer {
    type Err = crate::PlanError;

    /// `mppi` (the default MPPI) or `cem` (CEM with 10 % elites and smoothing 0.1),
    /// as `dexwm plan --optimizer` and `dexwm_py.Planner(optimizer=...)` take them.
    fn from_str(name: &str) -> Result<Self, Self::Err> {
        match name {
            "mppi" => Ok(Self::default()),
            "cem" => Ok(Self::Cem { elite_fraction: 0.1, smoothing: 0.1 }),
            other => Err(crate::PlanError::Config(format!("unknown optimizer {other:?}; use mppi or cem"))),
        }
    }
}

/// Smallest standard deviation of a normalised parameter, so refits never collapse.
pub const MIN_STD: f64 = 0.02;
/// Smallest probability of a skill, so that no skill is ruled out for good.
pub const MIN_SKILL_PROBABILITY: f64 = 0.05;

/// The sampling distribution of one skill in the sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkillDistribution {
    /// Probability of each skill of the space.
    pub probabilities: Vec<f64>,
    /// Mean of the normalised parameters.
    pub mean: [f64; PARAMS_PER_SKILL],
    /// Their standard deviations.
    pub std: [f64; PARAMS_PER_SKILL],
}

impl SkillDistribution {
    /// The broad initial distribution over `skills` skills: uniform skills, any start yaw.
    pub fn initial(skills: usize, std: [f64; PARAMS_PER_SKILL]) -> Self {
        Self { probabilities: vec![1.0 / skills as f64; skills], mean: [0.0; PARAMS_PER_SKILL], std }
    }

    /// One draw: parameters clipped to [-1, 1], the start yaw wrapped.
    pub fn sample(&self, rng: &mut impl rand::Rng) -> SkillChoice {
        let u: f64 = rng.random_range(0.0..1.0);
        let mut acc = 0.0;
        let mut skill = self.probabilities.len() - 1;
        for (k, p) in self.probabilities.iter().enumerate() {
            acc += p;
            if u < acc {
                skill = k;
                break;
            }
        }
        let mut params = [0.0; PARAMS_PER_SKILL];
        for (d, p) in params.iter_mut().enumerate() {
            let z: f64 = StandardNormal.sample(rng);
            let x = self.mean[d] + self.std[d] * z;
            *p = if d == YAW0 { wrap_unit(x) } else { x.clamp(-1.0, 1.0) };
        }
        SkillChoice { skill, params }
    }

    /// Refits to `samples` with weights (summing to 1); `keep` is the weight of the old values.
    fn refit(&mut self, samples: &[&SkillChoice], weights: &[f64], keep: f64, fit_std: bool) {
        let mut freq = vec![0.0; self.probabilities.len()];
        for (s, w) in samples.iter().zip(weights) {
            freq[s.skill] += w;
        }
        for (p, f) in self.probabilities.iter_mut().zip(&freq) {
            *p = (keep * *p + (1.0 - keep) * f).max(MIN_SKILL_PROBABILITY);
        }
        let total: f64 = self.probabilities.iter().sum();
        self.probabilities.iter_mut().for_each(|p| *p /= total);
        for d in 0..PARAMS_PER_SKILL {
            let (mean, var) = if d == YAW0 {
                // Circular mean and spread of the start yaw (normalised by π).
                let (mut s, mut c) = (0.0, 0.0);
                for (x, w) in samples.iter().zip(weights) {
                    let a = std::f64::consts::PI * x.params[d];
                    s += w * a.sin();
                    c += w * a.cos();
                }
                let m = s.atan2(c) / std::f64::consts::PI;
                let var: f64 = samples.iter().zip(weights).map(|(x, w)| w * wrap_unit(x.params[d] - m).powi(2)).sum();
                // Blend on the circle: move from the old mean toward the new by (1 - keep).
                (wrap_unit(self.mean[d] + (1.0 - keep) * wrap_unit(m - self.mean[d])), var)
            } else {
                let m: f64 = samples.iter().zip(weights).map(|(x, w)| w * x.params[d]).sum();
                let var: f64 = samples.iter().zip(weights).map(|(x, w)| w * (x.params[d] - m).powi(2)).sum();
                (keep * self.mean[d] + (1.0 - keep) * m, var)
            };
            self.mean[d] = mean;
            if fit_std {
                self.std[d] = (keep * self.std[d] + (1.0 - keep) * var.sqrt()).max(MIN_STD);
            }
        }
    }
}

/// Refits `dists` (one per skill in the sequence) to scored `samples`
/// (each a sequence of `dists.len()` choices); infinite costs mark infeasible samples.
pub fn refit(optimizer: &Optimizer, dists: &mut [SkillDistribution], samples: &[Vec<SkillChoice>], costs: &[f64]) {
    let feasible: Vec<usize> = (0..samples.len()).filter(|&i| costs[i].is_finite()).collect();
    if feasible.is_empty() {
        return;
    }
    let (chosen, weights, keep, fit_std): (Vec<usize>, Vec<f64>, f64, bool) = match *optimizer {
        Optimizer::Mppi { temperature, update_std } => {
            let min = feasible.iter().map(|&i| costs[i]).fold(f64::INFINITY, f64::min);
            let mean = feasible.iter().map(|&i| costs[i]).sum::<f64>() / feasible.len() as f64;
            let lambda = (temperature * (mean - min)).max(1e-12);
            let w: Vec<f64> = feasible.iter().map(|&i| (-(costs[i] - min) / lambda).exp()).collect();
            let total: f64 = w.iter().sum();
            (feasible, w.iter().map(|x| x / total).collect(), 0.0, update_std)
        }
        Optimizer::Cem { elite_fraction, smoothing } => {
            let mut order = feasible;
            order.sort_by(|&a, &b| costs[a].total_cmp(&costs[b]).then(a.cmp(&b)));
            let n = ((elite_fraction * samples.len() as f64).ceil() as usize).clamp(2.min(order.len()), order.len());
            order.truncate(n);
            (order, vec![1.0 / n as f64; n], smoothing, true)
        }
    };
    for (k, dist) in dists.iter_mut().enumerate() {
        let picked: Vec<&SkillChoice> = chosen.iter().map(|&i| &samples[i][k]).collect();
        dist.refit(&picked, &weights, keep, fit_std);
    }
}
