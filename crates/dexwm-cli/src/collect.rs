//! `dexwm collect`: random-interaction datasets from the simulators.

use crate::error::CliError;
use crate::hands::HandArgs;
use dexwm_data::Task;
use dexwm_sim::{CollectConfig, CollectJob, collect_file};
use indicatif::{ProgressBar, ProgressStyle};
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
    /// Domain: sim (tracked particles) or pseudo-real (reshaping seen through virtual depth cameras and
    /// perception, no correspondence, the pseudo-real clay; `[pseudo_real]` in --config sets it up).
    #[arg(long, default_value = "sim")]
    pub domain: String,
    /// Continue an interrupted run: keep the file's episodes and add the missing ones.
    #[arg(long)]
    pub resume: bool,
    /// Output `.mcap` dataset (default: `<hand>_<task>.mcap` in the current folder).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

fn read_config(path: Option<&Path>) -> Result<CollectConfig, CliError> {
    let Some(path) = path else { return Ok(CollectConfig::default()) };
    let text =
        std::fs::read_to_string(path).map_err(|e| CliError::Output { path: path.into(), reason: e.to_string() })?;
    toml::from_str(&text).map_err(|e| CliError::Usage(format!("{}: {e}", path.display())))
}

pub fn collect(args: &CollectArgs) -> Result<(), CliError> {
    let hand = args.hand.load("leap")?;
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from(format!("{}_{}.mcap", hand.name(), args.task)));
    let mut config = read_config(args.config.as_deref())?.with_steps(args.steps);
    match (args.domain.as_str(), args.task) {
        ("sim", _) => config.pseudo_real = None,
        ("pseudo-real", Task::Reshaping) => {
            config.pseudo_real.get_or_insert_with(Default::default);
        }
        ("pseudo-real", Task::Pushing) => {
            return Err(CliError::Usage("--domain pseudo-real observes reshaping only (use --task reshaping)".into()));
        }
        (d, _) => return Err(CliError::Usage(format!("unknown domain {d:?}; use sim or pseudo-real"))),
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
        .map_err(|e| CliError::Usage(format!("cannot start {:?} threads: {e}", args.threads)))?;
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
    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(0) };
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
    let on_start = |todo: usize| bar.set_length(todo as u64);
    let report = pool.install(|| {
        let job = CollectJob {
            hand: &hand,
            task: args.task,
            config: &config,
            seed: args.seed,
            episodes: args.episodes,
            out: &out,
            resume: args.resume,
        };
        collect_file(&job, &stop, &on_start, &on_episode)
    })?;
    bar.finish_and_clear();
    let secs = started.elapsed().as_secs_f64();
    eprintln!(
        "{}: {} episodes of {} {} ({} new, {} simulator steps in {secs:.1} s, {:.0} steps/s){}",
        out.display(),
        report.written,
        hand.name(),
        args.task,
        report.run.episodes,
        report.run.frames,
        report.run.frames as f64 / secs.max(1e-9),
        if report.run.stopped { "; interrupted, completed episodes kept (continue with --resume)" } else { "" }
    );
    Ok(())
}
