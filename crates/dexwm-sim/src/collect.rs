//! Episodes of random interaction, generated in parallel and written in order.

use crate::error::{Result, SimError};
use crate::pseudo_real::{PseudoRealConfig, observe};
use crate::push_sampler::PushSampler;
use crate::pushing::PushingSetup;
use crate::reshape_sampler::ReshapeSampler;
use crate::reshaping::ReshapingSetup;
use crate::skill_placement::MAX_PLACEMENT_LIFT;
use dexwm_data::{DatasetWriter, Domain, EpisodeInfo, StepRecord, Task};
use rand::SeedableRng;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// One generated episode, ready to write.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeData {
    /// The header.
    pub info: EpisodeInfo,
    /// Hand particles per step.
    pub hand: Vec<Vec<[f32; 3]>>,
    /// Object particles per step.
    pub object: Vec<Vec<[f32; 3]>>,
    /// Joint states per step.
    pub q: Vec<Vec<f32>>,
    /// Joint actions per step (zeros at the last step).
    pub u: Vec<Vec<f32>>,
    /// Particle actions per step (zeros at the last step).
    pub particle_action: Vec<Vec<[f32; 3]>>,
    /// Object poses per step, for rigid objects.
    pub object_pose: Vec<[f32; 7]>,
    /// Physics frames simulated.
    pub frames: u64,
}

impl EpisodeData {
    /// An empty episode of `hand` with room for `steps` steps.
    pub fn new(
        hand: &dexwm_kin::Hand,
        set: &dexwm_kin::ParticleSet,
        task: Task,
        n_object: usize,
        step_dt: f64,
        seed: u64,
        steps: usize,
    ) -> Self {
        Self {
            info: EpisodeInfo {
                hand: hand.name().to_string(),
                task,
                domain: Domain::Sim,
                joint_names: hand.joint_names().to_vec(),
                n_hand: set.len(),
                n_object,
                object_correspondence: true,
                step_dt,
                seed,
                params: serde_json::Value::Null,
            },
            hand: Vec::with_capacity(steps),
            object: Vec::with_capacity(steps),
            q: Vec::with_capacity(steps),
            u: Vec::with_capacity(steps),
            particle_action: Vec::with_capacity(steps),
            object_pose: Vec::new(),
            frames: 0,
        }
    }

    /// Records the state at `q` (hand particles from FK, the given object
    /// particles) and the action toward `next`; returns the action.
    pub fn record(
        &mut self,
        hand: &dexwm_kin::Hand,
        set: &dexwm_kin::ParticleSet,
        q: &[f64],
        next: &[f64],
        object: Vec<[f32; 3]>,
    ) -> Result<Vec<f64>> {
        let u: Vec<f64> = next.iter().zip(q).map(|(a, b)| a - b).collect();
        self.hand.push(hand.particles(set, q)?);
        self.object.push(object);
        self.q.push(q.iter().map(|&v| v as f32).collect());
        self.u.push(u.iter().map(|&v| v as f32).collect());
        self.particle_action.push(hand.particle_action(set, q, &u)?);
        Ok(u)
    }

    /// Writes the episode as one dataset episode.
    pub fn write(&self, w: &mut DatasetWriter) -> Result<usize> {
        w.begin_episode(self.info.clone())?;
        for t in 0..self.hand.len() {
            w.write_step(&StepRecord {
                hand: &self.hand[t],
                object: &self.object[t],
                q: &self.q[t],
                u: &self.u[t],
                particle_action: &self.particle_action[t],
                object_pose: self.object_pose.get(t).copied(),
            })?;
        }
        Ok(w.end_episode()?)
    }
}

/// The random stream of episode `episode` under `seed`: independent of the
/// thread count and of which other episodes run.
fn episode_rng(seed: u64, episode: usize) -> rand_chacha::ChaCha8Rng {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(episode as u64);
    rng
}

/// Simulates pushing episode `episode` of a run seeded with `seed`.
pub fn pushing_episode(setup: &PushingSetup, sampler: &PushSampler, seed: u64, episode: usize) -> Result<EpisodeData> {
    check_travel(setup, sampler)?;
    let hand = setup.hand();
    let mut rng = episode_rng(seed, episode);
    let plan = sampler.plan(setup, &mut rng)?;
    let mut scene = setup.scene(&plan.q0, plan.box_xy, plan.box_yaw)?;
    let steps = plan.targets.len() + 1;
    let set = &setup.hand_particles;
    let mut data =
        EpisodeData::new(hand, set, Task::Pushing, setup.config().n_object, setup.config().step_dt(), seed, steps);
    // Let the box settle on the table before the first recorded state.
    let q0 = plan.q0.clone();
    for _ in 0..setup.config().frames_per_step {
        scene.frame(&q0);
    }
    for t in 0..steps {
        let q = scene.q().to_vec();
        let next = plan.targets.get(t).cloned().unwrap_or_else(|| q.clone());
        let pose = scene.box_pose();
        if pose.iter().any(|v| !v.is_finite()) {
            return Err(SimError::Diverged { episode, step: t, what: "box pose".into() });
        }
        data.record(hand, set, &q, &next, scene.object_particles())?;
        data.object_pose.push(pose);
        if t + 1 < steps {
            scene.step_to(&next);
        }
    }
    data.frames = scene.frames();
    data.info.params = serde_json::json!({
        "simulator": "dexwm-sim pushing (rapier3d 0.36.1, kinematic hand links)",
        "pushing": setup.config(),
        "sampler": sampler,
        "episode": {
            "index": episode,
            "box_xy": plan.box_xy,
            "box_yaw": plan.box_yaw,
            "direction": plan.direction,
            "speed": plan.speed,
            "extended_fingers": plan.extended,
            "table_clamps": plan.table_clamps,
            "frames": data.frames,
            "final_step_has_no_action": true,
        },
    });
    Ok(data)
}

/// Fingers are a few millimetres thick and the box has no CCD against
/// kinematic bodies' sweeps: keep the wrist's travel per physics frame well
/// below the thinnest link.
const MAX_TRAVEL_PER_FRAME: f64 = 0.002;

fn check_travel(setup: &PushingSetup, sampler: &PushSampler) -> Result<()> {
    sampler.validate()?;
    let travel = sampler.speed[1] * setup.config().dt;
    if travel > MAX_TRAVEL_PER_FRAME {
        return Err(crate::error::config_err(
            "sampler.speed",
            format!(
                "{} m/s moves the hand {:.1} mm per physics frame; keep it under {} mm (lower the speed or dt)",
                sampler.speed[1],
                travel * 1e3,
                MAX_TRAVEL_PER_FRAME * 1e3
            ),
        ));
    }
    Ok(())
}

/// What [`collect_pushing`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CollectReport {
    /// Episodes written.
    pub episodes: usize,
    /// Physics frames simulated.
    pub frames: u64,
    /// Whether `stop` ended the run early.
    pub stopped: bool,
}

/// Generates `episodes` (indices, e.g. `0..100`) in parallel (on the current
/// rayon pool) and writes them in order, so the file is identical whatever
/// the thread count. Episodes come in units of `per_unit` (the skills of one
/// clay): `generate(u)` returns episodes `u * per_unit ..` of unit `u`, and
/// only those in `episodes` are written, so a run resumed mid-unit
/// regenerates the unit and writes its missing episodes. `stop` is checked
/// between batches: completed episodes are kept. `on_episode(frames)` is
/// called after each written episode.
pub fn collect_episodes(
    episodes: std::ops::Range<usize>,
    per_unit: usize,
    generate: &(dyn Fn(usize) -> Result<Vec<EpisodeData>> + Sync),
    writer: &mut DatasetWriter,
    stop: &AtomicBool,
    on_episode: &(dyn Fn(u64) + Sync),
) -> Result<CollectReport> {
    let per_unit = per_unit.max(1);
    let batch = (rayon::current_num_threads() * 2).max(1);
    let mut report = CollectReport { episodes: 0, frames: 0, stopped: false };
    let units = episodes.start / per_unit..episodes.end.div_ceil(per_unit);
    let mut next = units.start;
    while next < units.end {
        if stop.load(Ordering::Relaxed) {
            report.stopped = true;
            break;
        }
        let end = (next + batch).min(units.end);
        let done: Vec<Result<Vec<EpisodeData>>> = (next..end).into_par_iter().map(generate).collect();
        for (unit, unit_episodes) in (next..end).zip(done) {
            for (k, episode) in unit_episodes?.into_iter().enumerate() {
                if !episodes.contains(&(unit * per_unit + k)) {
                    continue;
                }
                episode.write(writer)?;
                report.episodes += 1;
                report.frames += episode.frames;
                on_episode(episode.frames);
            }
        }
        next = end;
    }
    Ok(report)
}

/// [`collect_episodes`] of [`pushing_episode`].
pub fn collect_pushing(
    setup: &PushingSetup,
    sampler: &PushSampler,
    seed: u64,
    episodes: std::ops::Range<usize>,
    writer: &mut DatasetWriter,
    stop: &AtomicBool,
    on_episode: &(dyn Fn(u64) + Sync),
) -> Result<CollectReport> {
    check_travel(setup, sampler)?;
    collect_episodes(episodes, 1, &|e| Ok(vec![pushing_episode(setup, sampler, seed, e)?]), writer, stop, on_episode)
}

/// [`collect_episodes`] of [`reshaping_clay`]: `sampler.skills_per_clay` episodes a clay.
#[allow(clippy::too_many_arguments)]
pub fn collect_reshaping(
    setup: &ReshapingSetup,
    sampler: &ReshapeSampler,
    observer: Option<&PseudoRealConfig>,
    seed: u64,
    episodes: std::ops::Range<usize>,
    writer: &mut DatasetWriter,
    stop: &AtomicBool,
    on_episode: &(dyn Fn(u64) + Sync),
) -> Result<CollectReport> {
    sampler.validate()?;
    collect_episodes(
        episodes,
        sampler.skills_per_clay,
        &|clay| reshaping_clay(setup, sampler, observer, seed, clay),
        writer,
        stop,
        on_episode,
    )
}

/// Simulates reshaping episode `episode` of a run seeded with `seed`: skill
/// `episode % skills_per_clay` of clay `episode / skills_per_clay`.
pub fn reshaping_episode(
    setup: &ReshapingSetup,
    sampler: &ReshapeSampler,
    seed: u64,
    episode: usize,
) -> Result<EpisodeData> {
    reshaping_episode_observed(setup, sampler, None, seed, episode)
}

/// [`reshaping_episode`], the clay recorded through `observer`'s cameras
/// where one is given (see [`reshaping_clay`]).
pub fn reshaping_episode_observed(
    setup: &ReshapingSetup,
    sampler: &ReshapeSampler,
    observer: Option<&PseudoRealConfig>,
    seed: u64,
    episode: usize,
) -> Result<EpisodeData> {
    sampler.validate()?;
    let k = sampler.skills_per_clay;
    let mut chain = reshaping_clay(setup, sampler, observer, seed, episode / k)?;
    Ok(chain.swap_remove(episode % k))
}

/// How many placements a skill on worked clay may draw before the clay is
/// given up on: the hand cannot always be set down over clay that rose.
const PLACEMENT_TRIES: usize = 16;

/// Simulates the `sampler.skills_per_clay` episodes of clay `clay` of a run
/// seeded with `seed`, each one skill: the first next to the block, each
/// next one next to the clay the one before left (placed against its tracked
/// particles; the hand moves there through the air, the clay does not see
/// the move). Episode `clay * skills_per_clay + k` is the `k`-th. The clay is
/// recorded through `observer`'s cameras where one is given (domain `real`,
/// no correspondence; its noise has its own random stream, so the simulation
/// is the same as without it).
pub fn reshaping_clay(
    setup: &ReshapingSetup,
    sampler: &ReshapeSampler,
    observer: Option<&PseudoRealConfig>,
    seed: u64,
    clay: usize,
) -> Result<Vec<EpisodeData>> {
    sampler.validate()?;
    let hand = setup.hand();
    let per_clay = sampler.skills_per_clay;
    let first_episode = clay * per_clay;
    let mut rng = episode_rng(seed, clay);
    let mut noise = episode_rng(seed ^ 0x5eed_0b5e, clay);
    // The cameras see the hand's whole surface (it occludes, and is masked out): a dense sample of it.
    let dense_hand = match observer {
        Some(o) => Some(dexwm_kin::ParticleSet::sample(hand, o.hand_points)?),
        None => None,
    };
    let first = sampler.plan(setup, &mut rng)?;
    let mut scene = setup.scene(&first.q0)?;
    scene.settle(sampler.settle_steps)?;
    // Observed demonstrations take their hand particles as recordings do: by FPS on the
    // first frame's vertices of the hand's surface mesh, tracked by vertex.
    let from_vertices = match observer {
        Some(_) => {
            let mesh = dexwm_kin::HandMesh::new(hand)?;
            Some(mesh.vertex_particles(hand, scene.q(), setup.hand_particles.len())?.1)
        }
        None => None,
    };
    let set = from_vertices.as_ref().unwrap_or(&setup.hand_particles);
    let c = setup.config();
    let step_dt = c.solver.dt * c.substeps_per_step as f64;
    let mut out = Vec::with_capacity(per_clay);
    let mut plan = first;
    for k in 0..per_clay {
        let episode = first_episode + k;
        let mut lift = 0.0;
        if k > 0 {
            // Draw until the hand can be set down over the clay as it now is.
            let mut placed = None;
            for _ in 0..PLACEMENT_TRIES {
                let next = sampler.plan_next_to(setup, &scene.object_particles(), &mut rng)?;
                if let Ok(l) = scene.place_hand_above(&next.q0, MAX_PLACEMENT_LIFT) {
                    placed = Some((next, l));
                    break;
                }
            }
            let Some((next, l)) = placed else {
                return Err(SimError::Config {
                    what: format!("reshaping clay {clay}, skill {k}"),
                    reason: format!("the hand could not be set down over the clay in {PLACEMENT_TRIES} placements"),
                });
            };
            (plan, lift) = (next, l);
        }
        let targets = plan.lifted_targets(setup, lift);
        // The first episode's simulated work includes the settling before it.
        let substeps_before = if k == 0 { 0 } else { scene.substeps() };
        let steps = targets.len() + 1;
        let mut data = EpisodeData::new(hand, set, Task::Reshaping, c.n_object, step_dt, seed, steps);
        for t in 0..steps {
            let q = scene.q().to_vec();
            let next = targets.get(t).cloned().unwrap_or_else(|| q.clone());
            let object = scene.object_particles();
            if object.iter().flatten().any(|v| !v.is_finite()) {
                return Err(SimError::Diverged { episode, step: t, what: "clay particles".into() });
            }
            let object = match (observer, &dense_hand) {
                (Some(o), Some(dense)) => {
                    let hand_surface = hand.particles(dense, scene.q())?;
                    observe(o, &scene.clay_world(), &hand_surface, c.n_object, &mut noise)?
                }
                _ => object,
            };
            data.record(hand, set, &q, &next, object)?;
            if t + 1 < steps {
                scene.step_to(&next)?;
            }
        }
        data.frames = scene.substeps() - substeps_before;
        if observer.is_some() {
            data.info.domain = Domain::Real;
            data.info.object_correspondence = false;
        }
        data.info.params = serde_json::json!({
            "pseudo_real": observer,
            "simulator": "dexwm-sim reshaping (MLS-MPM, corotated + von Mises in Hencky strain, kinematic hand colliders)",
            "units": "positions in metres; MPM time, material and gravity in PlasticineLab's unit-cube units (step_dt is MPM time)",
            "reshaping": c,
            "clay_particles": scene.clay.len(),
            "sampler": sampler,
            "episode": {
                "index": episode,
                "clay": clay,
                "skill_on_clay": k,
                "skill": plan.params.skill,
                "yaw": plan.params.yaw,
                "close": plan.params.close,
                "depth": plan.params.depth,
                "travel": plan.params.travel,
                "lift": lift,
                "table_clamps": plan.table_clamps,
                "substeps": data.frames,
                "final_step_has_no_action": true,
            },
        });
        out.push(data);
    }
    Ok(out)
}
