//! A whole collection run into one dataset file, as `dexwm collect` and
//! `dexwm_py.collect` do it: checked configuration, resume, attachments.

use crate::collect::{CollectReport, collect_pushing, collect_reshaping};
use crate::error::{Result, SimError};
use crate::{PushSampler, PushingConfig, PushingSetup, ReshapeSampler, ReshapingConfig, ReshapingSetup};
use dexwm_data::{DatasetReader, DatasetWriter, Task};
use dexwm_kin::Hand;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// Every parameter of a collection run (the `--config` TOML of `dexwm collect`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CollectConfig {
    /// Pushing scene and physics.
    #[serde(default)]
    pub pushing: PushingConfig,
    /// Random pushing motions.
    #[serde(default)]
    pub push_sampler: PushSampler,
    /// Reshaping scene, material and solver.
    #[serde(default)]
    pub reshaping: ReshapingConfig,
    /// Random reshaping skills.
    #[serde(default)]
    pub reshape_sampler: ReshapeSampler,
    /// Reshaping only: observe the clay through the pseudo-real domain's
    /// cameras and give it that domain's material (episodes are `real`).
    #[serde(default)]
    pub pseudo_real: Option<crate::pseudo_real::PseudoRealConfig>,
}

impl CollectConfig {
    /// Sets the steps per episode of both samplers.
    pub fn with_steps(mut self, steps: Option<usize>) -> Self {
        if let Some(s) = steps {
            self.push_sampler.steps = s;
            self.reshape_sampler.steps = s;
        }
        self
    }
}

/// What a run wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FileReport {
    /// Episodes in the file at the end (kept ones included).
    pub written: usize,
    /// What this run simulated.
    pub run: CollectReport,
}

/// What [`collect_file`] writes: `episodes` episodes of `task` with `hand` into `out`.
#[derive(Debug, Clone, Copy)]
pub struct CollectJob<'a> {
    /// The hand.
    pub hand: &'a Hand,
    /// The task.
    pub task: Task,
    /// Physics, sampler and observer settings.
    pub config: &'a CollectConfig,
    /// Seed of the run; episode `e` is seeded by (seed, e).
    pub seed: u64,
    /// Episodes the file ends with.
    pub episodes: usize,
    /// The dataset file.
    pub out: &'a Path,
    /// Keep the episodes already in `out` (same hand, task, seed and parameters) and add the missing ones.
    pub resume: bool,
}

/// Collects `job` on the current rayon pool. With `resume`, the episodes
/// already in the file (same hand, task and seed) are kept and only the
/// missing ones simulated; the file is replaced atomically at the end.
/// `on_start(todo)` is called once the number of episodes to simulate is
/// known, `on_episode(frames)` after each; `stop` ends the run between
/// batches with finished episodes kept.
pub fn collect_file(
    job: &CollectJob<'_>,
    stop: &AtomicBool,
    on_start: &dyn Fn(usize),
    on_episode: &(dyn Fn(u64) + Sync),
) -> Result<FileReport> {
    let &CollectJob { hand, task, config, seed, episodes, out, resume } = job;
    // Both setups check their configuration before any file is touched.
    enum Setup {
        Pushing(PushingSetup),
        Reshaping(ReshapingSetup),
    }
    let setup = match task {
        Task::Pushing => Setup::Pushing(PushingSetup::new(hand, config.pushing.clone())?),
        Task::Reshaping => {
            let mut reshaping = config.reshaping.clone();
            if let Some(pr) = &config.pseudo_real {
                reshaping.material.youngs_modulus *= pr.youngs_modulus_scale;
                reshaping.material.yield_stress *= pr.yield_stress_scale;
            }
            Setup::Reshaping(ReshapingSetup::new(hand, reshaping)?)
        }
    };
    let tmp: PathBuf = out.with_extension("mcap.partial");
    let target = if resume { tmp.as_path() } else { out };
    let mut writer = DatasetWriter::create(target)?;
    let mut first = 0;
    if resume && out.exists() {
        let resume_err = |reason: String| SimError::Resume { path: out.to_path_buf(), reason };
        // The physics and the sampler the kept episodes were recorded with must be this run's:
        // a file of the slip table resumed on the glued one would mix two plants.
        let json = |v: serde_json::Result<serde_json::Value>| v.map_err(|e| resume_err(e.to_string()));
        let expected: Vec<(&str, serde_json::Value)> = match &setup {
            Setup::Pushing(s) => vec![
                ("pushing", json(serde_json::to_value(s.config()))?),
                ("sampler", json(serde_json::to_value(&config.push_sampler))?),
            ],
            Setup::Reshaping(s) => vec![
                ("reshaping", json(serde_json::to_value(s.config()))?),
                ("sampler", json(serde_json::to_value(&config.reshape_sampler))?),
                ("pseudo_real", json(serde_json::to_value(&config.pseudo_real))?),
            ],
        };
        let old = DatasetReader::open(out)?;
        for e in old.episodes() {
            if e.info.hand != hand.name() || e.info.task != task || e.info.seed != seed {
                return Err(resume_err(format!(
                    "episode {} is {} {} with seed {}; --resume needs the same hand, task and seed",
                    e.index, e.info.hand, e.info.task, e.info.seed
                )));
            }
            for (key, want) in &expected {
                let found = e.info.params.get(key).unwrap_or(&serde_json::Value::Null);
                if let Some((path, was, now)) = first_difference(found, want, key) {
                    return Err(resume_err(format!(
                        "episode {} was recorded with other parameters: {path} is {was} in the file, {now} now; \
                         --resume needs the same configuration",
                        e.index
                    )));
                }
            }
            writer.write_episode(&old.episode(e.index)?)?;
        }
        first = old.episodes().len();
    }
    writer.attach_hand(hand.name(), hand.urdf_text(), &hand.spec().to_toml())?;
    let todo = episodes.saturating_sub(first);
    on_start(todo);
    let range = first..first + todo;
    let run = match &setup {
        Setup::Pushing(s) => collect_pushing(s, &config.push_sampler, seed, range, &mut writer, stop, on_episode)?,
        Setup::Reshaping(s) => {
            let observer = config.pseudo_real.as_ref();
            collect_reshaping(s, &config.reshape_sampler, observer, seed, range, &mut writer, stop, on_episode)?
        }
    };
    let written = writer.finish()?.episodes;
    if resume {
        std::fs::rename(&tmp, out).map_err(|e| SimError::Resume { path: out.to_path_buf(), reason: e.to_string() })?;
    }
    Ok(FileReport { written, run })
}

/// The first entry where `a` and `b` differ, if any: its dotted path (from `root`) and both values
/// (`null` where absent).
fn first_difference(a: &serde_json::Value, b: &serde_json::Value, root: &str) -> Option<(String, String, String)> {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| {
                let (u, v) = (x.get(k).unwrap_or(&Value::Null), y.get(k).unwrap_or(&Value::Null));
                first_difference(u, v, &format!("{root}.{k}"))
            })
        }
        _ => (a != b).then(|| (root.to_string(), a.to_string(), b.to_string())),
    }
}
