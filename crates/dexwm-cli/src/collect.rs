//! `dexwm collect`: random-interaction datasets from the simulators.

use crate::error::CliError;
use crate::hands::HandArgs;
use dexwm_data::{DatasetReader, DatasetWriter, Task};
use dexwm_sim::{
    CollectReport, PushSampler, PushingConfig, PushingSetup, ReshapeSampler, ReshapingConfig, ReshapingSetup,
    collect_pushing, collect_reshaping,
};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Options of `dexwm collect`.
#[derive(Debug, Clone, clap::Args)]
pub struct CollectArgs {
    #[command(flatten)]
    pub hand: HandArgs,
    /// Task: pushing (rigid box) or reshaping (plasticine).
    #[arg(long, default_value = "pushing")]
    pub task: Task,
    /// Number of episodes.
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// Model steps per episode (default: the sampler config's, 20).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Seed; the same seed gives a byte-identical file whatever the thread count.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// TOML with `[pushing]`/`[push_sampler]` or `[reshaping]`/`[reshape_sampler]` tables (defaults otherwise).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Continue an interrupted run: keep the file's episodes and add the missing ones.
    #[arg(long)]
    pub resume: bool,
    /// Output `.mcap` dataset.
    #[arg(long)]
    pub out: PathBuf,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// The `--config` file.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct CollectConfig {
    #[serde(default)]
    pushing: PushingConfig,
    #[serde(default)]
    push_sampler: PushSampler,
    #[serde(default)]
    reshaping: ReshapingConfig,
    #[serde(default)]
    reshape_sampler: ReshapeSampler,
}

fn read_config(path: Option<&Path>) -> Result<CollectConfig, CliError> {
    let Some(path) = path else { return Ok(CollectConfig::default()) };
    let text =
        std::fs::read_to_string(path).map_err(|e| CliError::Output { path: path.into(), reason: e.to_string() })?;
    toml::from_str(&text).map_err(|e| CliError::Usage(format!("{}: {e}", path.display())))
}

pub fn collect(args: &CollectArgs) -> Result<(), CliError> {
    let hand = args.hand.load("leap")?;
    let mut config = read_config(args.config.as_deref())?;
    if let Some(steps) = args.steps {
        config.push_sampler.steps = steps;
        config.reshape_sampler.steps = steps;
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
        .map_err(|e| CliError::Usage(format!("cannot start {:?} threads: {e}", args.threads)))?;
    // Both setups check their configuration before any file is touched.
    enum Setup {
        Pushing(PushingSetup),
        Reshaping(ReshapingSetup),
    }
    let setup = match args.task {
        Task::Pushing => Setup::Pushing(PushingSetup::new(&hand, config.pushing.clone())?),
        Task::Reshaping => Setup::Reshaping(ReshapingSetup::new(&hand, config.reshaping.clone())?),
    };

    // Resuming rewrites the completed episodes into a fresh file, then continues.
    let tmp = args.out.with_extension("mcap.partial");
    let (target, mut first) = (if args.resume { tmp.clone() } else { args.out.clone() }, 0);
    let mut writer = DatasetWriter::create(&target)?;
    if args.resume && args.out.exists() {
        let old = DatasetReader::open(&args.out)?;
        for e in old.episodes() {
            if e.info.hand != hand.name() || e.info.task != args.task || e.info.seed != args.seed {
                return Err(CliError::Usage(format!(
                    "{}: episode {} is {} {} with seed {}; --resume needs the same hand, task and seed",
                    args.out.display(),
                    e.index,
                    e.info.hand,
                    e.info.task,
                    e.info.seed
                )));
            }
            writer.write_episode(&old.episode(e.index)?)?;
        }
        first = old.episodes().len();
        if let Some(why) = old.recovery() {
            eprintln!("resuming from {}: {why}", args.out.display());
        }
    }
    writer.attach_hand(hand.name(), hand.urdf_text(), &hand.spec().to_toml())?;
    let todo = args.episodes.saturating_sub(first);

    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        // A second Ctrl-C during the final write still ends the process.
        let _ = ctrlc::set_handler(move || {
            if stop.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
        });
    }
    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(todo as u64) };
    bar.set_style(
        ProgressStyle::with_template("{spinner} {pos}/{len} episodes [{elapsed_precise}<{eta_precise}] {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let started = std::time::Instant::now();
    let frames = std::sync::atomic::AtomicU64::new(0);
    let on_episode = |f: u64| {
        let total = frames.fetch_add(f, Ordering::Relaxed) + f;
        bar.inc(1);
        bar.set_message(format!("{:.0} simulator steps/s", total as f64 / started.elapsed().as_secs_f64().max(1e-9)));
    };
    let episodes = first..first + todo;
    let report: CollectReport = pool.install(|| match &setup {
        Setup::Pushing(s) => {
            collect_pushing(s, &config.push_sampler, args.seed, episodes, &mut writer, &stop, &on_episode)
        }
        Setup::Reshaping(s) => {
            collect_reshaping(s, &config.reshape_sampler, args.seed, episodes, &mut writer, &stop, &on_episode)
        }
    })?;
    bar.finish_and_clear();
    let written = writer.finish()?.episodes;
    if args.resume {
        std::fs::rename(&tmp, &args.out)
            .map_err(|e| CliError::Output { path: args.out.clone(), reason: e.to_string() })?;
    }
    let secs = started.elapsed().as_secs_f64();
    eprintln!(
        "{}: {written} episodes of {} {} ({} new, {} simulator steps in {secs:.1} s, {:.0} steps/s){}",
        args.out.display(),
        hand.name(),
        args.task,
        report.episodes,
        report.frames,
        report.frames as f64 / secs.max(1e-9),
        if report.stopped { "; interrupted, completed episodes kept (continue with --resume)" } else { "" }
    );
    Ok(())
}
