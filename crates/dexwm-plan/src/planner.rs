//! Sampling-based MPC over skill sequences: sample candidates from per-skill
//! distributions, predict each with the model (in parallel), score the
//! predicted object against the target with J = CD + EMD, refit (MPPI or
//! CEM), repeat; keep the best candidate seen. With an ensemble of models a
//! candidate's score is the mean of its members' costs, and the best plan
//! carries every member's cost, of the whole plan and of the skills the loop
//! carries out, so the loop can act on the least optimistic of them.

use crate::assignment::Assignment;
use crate::cost::{chamfer, emd};
use crate::error::{PlanError, Result};
use crate::optimizer::{Optimizer, SkillDistribution, refit};
use crate::predictor::{Predictor, Timing};
use crate::reshaping::ClayPose;
use crate::space::{ActionSpace, PARAMS_PER_SKILL, PushSpace, SkillChoice, SkillSpace};
use dexwm_data::Task;
use dexwm_sim::SkillPlacement;
use rand::SeedableRng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Parameters of the planner. Recorded with every run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// Candidate skill sequences per iteration.
    pub samples: usize,
    /// Skills per candidate (the planning horizon).
    pub horizon: usize,
    /// Refits per planning update.
    pub iterations: usize,
    /// Skills executed before replanning.
    pub execute: usize,
    /// How the distributions are refitted.
    pub optimizer: Optimizer,
    /// Initial standard deviation of each normalised parameter
    /// (offset x, offset y, start yaw, rotation, amount).
    pub init_std: [f64; PARAMS_PER_SKILL],
    /// The search space of reshaping (`[planner.space]`).
    pub space: SkillSpace,
    /// The search space of pushing (`[planner.push_space]`).
    pub push_space: PushSpace,
    /// Seed of the sampling; the same seed gives the same plans for any thread count.
    pub seed: u64,
    /// Share of the candidates kept after each skill but the last (successive
    /// halving): after skill k < horizon the candidates are scored on the
    /// predicted object so far and only the best `keep` of them (at least two)
    /// are predicted further; the dropped ones count as infeasible in the
    /// refit. 1 predicts every candidate's whole sequence.
    pub keep: f64,
    /// Ensemble screening: of each skill, the first member of an ensemble
    /// predicts every candidate still in the running, and the other members only
    /// the best `screen` share of them (at least two) by the first member's
    /// cost; the rest count as infeasible in the refit. 1 has every member
    /// predict every candidate. One model: no effect.
    pub screen: f64,
    /// Reshaping: in the world model's predictions, clay particles farther than
    /// this (m) from every hand particle at the start of a model step keep their
    /// place in that step. The models move clay the hand cannot be moving (their
    /// drift: predicted skills that leave the clay as it was change its cost by
    /// up to 0.001, the size of the gains toward a letter); `None` keeps every
    /// predicted motion. The pushing models' box moves as one rigid body and
    /// refuses it.
    pub motion_gate: Option<f32>,
}

impl Default for PlannerConfig {
    /// The quick preset: a closed loop finishes in minutes on two cores. An
    /// ensemble's members after the first predict the better half of its candidates.
    fn default() -> Self {
        Self {
            samples: 24,
            horizon: 1,
            iterations: 3,
            execute: 1,
            optimizer: Optimizer::default(),
            init_std: [0.6, 0.6, 1.0, 0.6, 0.6],
            space: SkillSpace::default(),
            push_space: PushSpace::default(),
            seed: 0,
            keep: 1.0,
            // With the default ensemble of four, 1.6× less model work and plans as good
            // (docs/benchmarks.md, "Ensemble screening").
            screen: 0.5,
            motion_gate: None,
        }
    }
}

impl PlannerConfig {
    /// The paper's setting: 500 samples, horizon 4, 10 iterations, execute 2,
    /// every candidate predicted by every model.
    pub fn paper() -> Self {
        Self { samples: 500, horizon: 4, iterations: 10, execute: 2, screen: 1.0, ..Self::default() }
    }

    /// The quick preset of pushing: pairs of pushes, both carried out before
    /// replanning. Turning the box in place takes two: the first turns it about
    /// the pusher and moves it, the second turns it on and brings it back.
    pub fn pushing() -> Self {
        Self { samples: 96, horizon: 2, iterations: 5, execute: 2, ..Self::default() }
    }

    /// Between quick and paper, about a minute per update on two cores with one
    /// model: reshaping 160 samples, horizon 2, 6 iterations, execute 1, the
    /// better half of the candidates predicted to their second skill (1,440
    /// skill rollouts, as many as 120 samples without halving and better plans
    /// toward T: `benches/plan_halving.py`; 75 s per update on the Ice Lake
    /// Xeon); pushing 192 samples, pairs of pushes, 8 iterations, both carried out.
    pub fn middle(task: Task) -> Self {
        match task {
            Task::Reshaping => {
                Self { samples: 160, horizon: 2, iterations: 6, execute: 1, keep: 0.5, ..Self::default() }
            }
            Task::Pushing => Self { samples: 192, iterations: 8, ..Self::pushing() },
        }
    }

    /// The preset names, from the smallest budget to the largest.
    pub const PRESETS: [&str; 3] = ["quick", "middle", "paper"];

    /// A preset by name for `task`: `quick` ([`Self::default`] for reshaping,
    /// [`Self::pushing`] for pushing), `middle` ([`Self::middle`]) or `paper`
    /// (both tasks).
    pub fn preset_for(name: &str, task: Task) -> Option<Self> {
        match (name, task) {
            ("quick", Task::Reshaping) => Some(Self::default()),
            ("quick", Task::Pushing) => Some(Self::pushing()),
            ("middle", _) => Some(Self::middle(task)),
            ("paper", _) => Some(Self::paper()),
            _ => None,
        }
    }

    /// Skills the first model predicts in one update (every model's where
    /// [`Self::screen`] is 1): every candidate's first, then those of the
    /// candidates [`Self::keep`] keeps.
    pub fn predicted_skills(&self) -> usize {
        let (mut alive, mut total) = (self.samples, 0);
        for k in 0..self.horizon {
            total += alive;
            if k + 1 < self.horizon && self.keep < 1.0 {
                alive = kept(self.keep, alive);
            }
        }
        total * self.iterations
    }

    /// Refuses settings that cannot plan.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(PlanError::Config(m));
        if self.samples < 2 || self.horizon == 0 || self.iterations == 0 {
            return bad(format!(
                "planner needs at least 2 samples, horizon 1 and 1 iteration (got {}, {}, {})",
                self.samples, self.horizon, self.iterations
            ));
        }
        if self.execute == 0 || self.execute > self.horizon {
            return bad(format!("execute must be in 1..={} (the horizon), got {}", self.horizon, self.execute));
        }
        if !(self.keep > 0.0 && self.keep <= 1.0) {
            return bad(format!("keep must be in (0, 1], got {}", self.keep));
        }
        if !(self.screen > 0.0 && self.screen <= 1.0) {
            return bad(format!("screen must be in (0, 1], got {}", self.screen));
        }
        if let Some(g) = self.motion_gate
            && !(g.is_finite() && g > 0.0)
        {
            return bad(format!("motion_gate must be a positive distance in metres, got {g}"));
        }
        if !self.init_std.iter().all(|s| s.is_finite() && *s > 0.0) {
            return bad(format!("init_std must be positive: {:?}", self.init_std));
        }
        self.optimizer.validate()?;
        self.space.validate()?;
        self.push_space.validate()
    }
}

/// What carries over from one planning update to the next: the
/// distributions and best sequence after the executed skills.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WarmStart {
    /// Distributions of the skills not yet executed.
    pub distributions: Vec<SkillDistribution>,
    /// The rest of the best sequence.
    pub best: Vec<SkillChoice>,
}

/// Statistics of one iteration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct IterationStats {
    /// Lowest cost among the samples.
    pub best: f64,
    /// Mean cost of the feasible samples.
    pub mean: f64,
    /// Samples the predictor could carry out to the end (not dropped after
    /// their first skills by [`PlannerConfig::keep`]).
    pub feasible: usize,
}

/// The result of one planning update.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanUpdate<T = SkillPlacement> {
    /// The best skill sequence found.
    pub choices: Vec<SkillChoice>,
    /// The same, decoded.
    pub placements: Vec<T>,
    /// Its predicted cost J = CD + EMD against the target (with an ensemble,
    /// the mean of [`Self::member_costs`]).
    pub cost: f64,
    /// Each ensemble member's predicted cost of the best sequence (one entry
    /// for a single model).
    pub member_costs: Vec<f64>,
    /// Each member's predicted cost after the first `execute` skills, the
    /// ones the loop carries out before replanning (equal to
    /// [`Self::member_costs`] where the whole sequence is carried out).
    pub executed_costs: Vec<f64>,
    /// Predicted cost of doing nothing (the current state against the target).
    pub current_cost: f64,
    /// Per iteration; `iterations[0].best` is the best of the first (random) samples.
    pub iterations: Vec<IterationStats>,
    /// CPU time per stage, summed over threads.
    pub timing: Timing,
    /// Wall-clock seconds of the update.
    pub seconds: f64,
}

impl<T> PlanUpdate<T> {
    /// The least optimistic member's predicted cost of the whole sequence.
    pub fn worst_cost(&self) -> f64 {
        self.member_costs.iter().copied().fold(self.cost, f64::max)
    }

    /// The least optimistic member's predicted cost after the executed skills.
    pub fn worst_executed_cost(&self) -> f64 {
        self.executed_costs.iter().copied().fold(f64::NEG_INFINITY, f64::max)
    }
}

/// J = CD + EMD of `prediction` against `target`, with a previous assignment as warm start.
pub fn cost(prediction: &[[f32; 3]], target: &[[f32; 3]], warm: Option<&Assignment>) -> Result<(f64, Assignment)> {
    let cd = chamfer(prediction, target)?;
    let (e, a) = emd(prediction, target, warm)?;
    Ok((cd as f64 + e as f64, a))
}

/// One planning update of reshaping toward `target` from the predictor's
/// current state, in the config's [`SkillSpace`]. `update` numbers the
/// updates of a run (its own random stream), `warm` is the previous update's carry-over.
pub fn plan_update<P: Predictor<Placement = SkillPlacement>>(
    config: &PlannerConfig,
    predictor: &P,
    target: &[[f32; 3]],
    warm: Option<&WarmStart>,
    update: u64,
) -> Result<(PlanUpdate, WarmStart)> {
    plan_update_in(config, &config.space, predictor, target, warm, update)
}

/// [`plan_update`] in any action space (`config.space` is not used).
pub fn plan_update_in<S: ActionSpace, P: Predictor<Placement = S::Placement>>(
    config: &PlannerConfig,
    space: &S,
    predictor: &P,
    target: &[[f32; 3]],
    warm: Option<&WarmStart>,
    update: u64,
) -> Result<(PlanUpdate<S::Placement>, WarmStart)> {
    plan_update_ensemble(config, space, std::slice::from_ref(predictor), target, warm, update)
}

/// [`plan_update_in`] with an ensemble of predictors of the same state: each
/// candidate is predicted by every member and scored by the mean of their
/// costs. Picking the lowest of many noisy predictions picks the model's
/// errors in its favour; the mean of models trained apart shares fewer of them.
pub fn plan_update_ensemble<S: ActionSpace, P: Predictor<Placement = S::Placement>>(
    config: &PlannerConfig,
    space: &S,
    members: &[P],
    target: &[[f32; 3]],
    warm: Option<&WarmStart>,
    update: u64,
) -> Result<(PlanUpdate<S::Placement>, WarmStart)> {
    config.validate()?;
    space.validate()?;
    let Some(predictor) = members.first() else {
        return Err(PlanError::Config("an ensemble needs at least one model".into()));
    };
    if let Some(other) = members.iter().find(|m| m.object() != predictor.object()) {
        return Err(PlanError::Input(format!(
            "the ensemble's members predict from different states ({} and {} object points)",
            predictor.object().len(),
            other.object().len()
        )));
    }
    if predictor.object().len() != target.len() {
        return Err(PlanError::Input(format!(
            "the target has {} points and the object {}; EMD needs equal sizes (resample the target)",
            target.len(),
            predictor.object().len()
        )));
    }
    let started = Instant::now();
    let h = config.horizon;
    let fresh = || SkillDistribution::initial(space.skills(), config.init_std);
    let mut dists: Vec<SkillDistribution> = (0..h)
        .map(|k| warm.and_then(|w| w.distributions.get(k)).filter(|d| d.probabilities.len() == space.skills()))
        .map(|d| d.cloned().unwrap_or_else(fresh))
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(config.seed);
    rng.set_stream(update);
    let mut timing = Timing::default();
    let (current_cost, _) = cost(predictor.object(), target, None)?;
    // Where the observed object is, once per update: skills are decoded against it.
    let observed = ClayPose::of(predictor.object())?;
    let mut best: Option<(f64, Vec<f64>, Vec<SkillChoice>)> = None;
    let mut iterations = Vec::with_capacity(config.iterations);
    // Each candidate's last EMD assignment per scored skill and member: the warm start of its next solve.
    let mut assignments: Vec<Vec<Vec<Option<Assignment>>>> = vec![vec![vec![None; members.len()]; h]; config.samples];
    for it in 0..config.iterations {
        // Sampled in order on this thread, so the plan does not depend on the thread count.
        let mut samples: Vec<Vec<SkillChoice>> =
            (0..config.samples).map(|_| dists.iter().map(|d| d.sample(&mut rng)).collect()).collect();
        if it == 0
            && let Some(w) = warm.filter(|w| w.best.iter().all(|c| c.skill < space.skills()))
        {
            // The previous plan's remainder competes, padded with fresh draws.
            for (k, c) in w.best.iter().take(h).enumerate() {
                samples[0][k] = *c;
            }
        }
        let mut candidates: Vec<Candidate<S::Placement, P::State>> = samples
            .iter()
            .map(|choices| Candidate {
                placements: choices.iter().map(|c| space.decode(c, &observed)).collect(),
                states: None,
                costs: Vec::new(),
                alive: true,
            })
            .collect();
        // Candidates are scored where the scores decide which go on: after every
        // skill when halving, else once at the end (then each candidate's states
        // live only while its thread predicts it: a simulator's are whole scenes).
        let segments: Vec<std::ops::Range<usize>> =
            if config.keep < 1.0 { (0..h).map(|k| k..k + 1).collect() } else { std::iter::once(0..h).collect() };
        // Ensemble screening: the first member predicts first, the others only what it ranks best.
        let passes: Vec<std::ops::Range<usize>> = if config.screen < 1.0 && members.len() > 1 {
            vec![0..1, 1..members.len()]
        } else {
            std::iter::once(0..members.len()).collect()
        };
        for (k, skills) in segments.iter().enumerate() {
            let last = skills.end == h;
            // Halving keeps its share of the candidates the first member carried through
            // the skill, screened or not.
            let mut carried = 0;
            for (pass, predicting) in passes.iter().enumerate() {
                let final_pass = pass + 1 == passes.len();
                let steps: Vec<Result<Timing>> = candidates
                    .par_iter_mut()
                    .zip(assignments.par_iter_mut())
                    .filter(|(c, _)| c.alive)
                    .map_init(P::Scratch::default, |scratch, (candidate, warm_assignments)| {
                        let mut t = Timing::default();
                        let Candidate { placements, states: slot, costs, alive } = candidate;
                        let states = slot.get_or_insert_with(|| members.iter().map(|m| m.start()).collect());
                        costs.resize(members.len(), f64::NAN);
                        'members: for m in predicting.clone() {
                            for placement in &placements[skills.clone()] {
                                if !members[m].advance(&mut states[m], placement, space.steps(), scratch, &mut t)? {
                                    *alive = false;
                                    break 'members;
                                }
                            }
                            let warm_assignment = &mut warm_assignments[k][m];
                            let c0 = Instant::now();
                            let (j, a) = cost(&members[m].particles(&states[m]), target, warm_assignment.as_ref())?;
                            t.cost += c0.elapsed();
                            *warm_assignment = Some(a);
                            costs[m] = j;
                        }
                        if (last && final_pass) || !*alive {
                            *slot = None;
                        }
                        Ok(t)
                    })
                    .collect();
                for t in steps {
                    timing += t?;
                }
                if pass == 0 {
                    carried = candidates.iter().filter(|c| c.alive).count();
                }
                if !final_pass {
                    // Only the first member's best go on to the others.
                    drop_all_but_best(&mut candidates, kept(config.screen, carried), |c| c.costs[0]);
                }
            }
            if !last {
                // Successive halving: only the best prefixes are predicted further.
                drop_all_but_best(&mut candidates, kept(config.keep, carried), Candidate::mean_cost);
            }
        }
        let costs: Vec<f64> = candidates.iter().map(|c| if c.alive { c.mean_cost() } else { f64::INFINITY }).collect();
        let member_costs: Vec<Vec<f64>> = candidates.into_iter().map(|c| c.costs).collect();
        let feasible: Vec<f64> = costs.iter().copied().filter(|c| c.is_finite()).collect();
        let it_best = feasible.iter().copied().fold(f64::INFINITY, f64::min);
        iterations.push(IterationStats {
            best: it_best,
            mean: if feasible.is_empty() {
                f64::INFINITY
            } else {
                feasible.iter().sum::<f64>() / feasible.len() as f64
            },
            feasible: feasible.len(),
        });
        if let Some(i) =
            (0..costs.len()).filter(|&i| costs[i].is_finite()).min_by(|&a, &b| costs[a].total_cmp(&costs[b]))
            && best.as_ref().is_none_or(|(b, _, _)| costs[i] < *b)
        {
            best = Some((costs[i], member_costs[i].clone(), samples[i].clone()));
        }
        refit(&config.optimizer, &mut dists, &samples, &costs);
    }
    let Some((best_cost, best_member_costs, choices)) = best else {
        return Err(PlanError::Infeasible(format!(
            "none of {} × {} candidates could be carried out",
            config.samples, config.iterations
        )));
    };
    let e = config.execute;
    let carry = WarmStart {
        distributions: dists[e..]
            .iter()
            .cloned()
            .map(|mut d| {
                // Reopen the spread the refits narrowed: the next state is new evidence.
                for (s, i) in d.std.iter_mut().zip(config.init_std) {
                    *s = s.max(i / 2.0);
                }
                d
            })
            .collect(),
        best: choices[e..].to_vec(),
    };
    let placements: Vec<S::Placement> = choices.iter().map(|c| space.decode(c, &observed)).collect();
    let executed_costs = if e == h {
        best_member_costs.clone()
    } else {
        // What each member predicts of the skills carried out before replanning:
        // the loop compares it with what it observes.
        members_cost(members, &placements[..e], space.steps(), target, &mut timing)?
    };
    let result = PlanUpdate {
        choices,
        placements,
        cost: best_cost,
        member_costs: best_member_costs,
        executed_costs,
        current_cost,
        iterations,
        timing,
        seconds: started.elapsed().as_secs_f64(),
    };
    Ok((result, carry))
}

/// How many of `alive` candidates halving keeps: the best `keep` of them, at least two.
fn kept(keep: f64, alive: usize) -> usize {
    ((keep * alive as f64).ceil() as usize).max(2).min(alive)
}

/// Drops all but the best `count` of the candidates still alive, by `score`
/// (ties by index, so the plan does not depend on the thread count).
fn drop_all_but_best<L, S>(candidates: &mut [Candidate<L, S>], count: usize, score: impl Fn(&Candidate<L, S>) -> f64) {
    let mut alive: Vec<usize> = (0..candidates.len()).filter(|&i| candidates[i].alive).collect();
    alive.sort_by(|&a, &b| score(&candidates[a]).total_cmp(&score(&candidates[b])).then(a.cmp(&b)));
    for &i in alive.iter().skip(count) {
        candidates[i].alive = false;
        candidates[i].states = None;
    }
}

/// One candidate of an iteration on its way through its skills.
struct Candidate<L, S> {
    placements: Vec<L>,
    /// Each member's predicted state after the skills so far (from the first
    /// skill until the last is scored).
    states: Option<Vec<S>>,
    /// Each member's cost after the last scored skill.
    costs: Vec<f64>,
    /// Not yet infeasible or dropped.
    alive: bool,
}

impl<L, S> Candidate<L, S> {
    fn mean_cost(&self) -> f64 {
        self.costs.iter().sum::<f64>() / self.costs.len() as f64
    }
}

/// Each member's cost of `placements` carried out from its state.
fn members_cost<P: Predictor>(
    members: &[P],
    placements: &[P::Placement],
    steps: usize,
    target: &[[f32; 3]],
    timing: &mut Timing,
) -> Result<Vec<f64>> {
    let mut scratch = P::Scratch::default();
    members
        .iter()
        .map(|member| match member.predict(placements, steps, &mut scratch, timing)? {
            Some(prediction) => Ok(cost(&prediction, target, None)?.0),
            None => Ok(f64::INFINITY),
        })
        .collect()
}
