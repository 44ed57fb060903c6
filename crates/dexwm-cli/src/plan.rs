//! `dexwm plan`: closed-loop reshaping toward a target point cloud, or
//! pushing the box toward a target pose, with the world model as the
//! planner's model and the simulator as the plant.

use crate::error::CliError;
use crate::hands::HandArgs;
use dexwm_data::Task;
use dexwm_graph::{DpiNet, Precision};
use dexwm_kin::Hand;
use dexwm_plan::{
    Carried, ClosedLoopConfig, Dynamics, Optimizer, Plant, RUN_FILES, RunFiles, RunInfo, RunSummary, UpdateOf,
    closed_loop, write_run,
};
use dexwm_sim::{PushingConfig, PushingSetup, ReshapingConfig, ReshapingSetup};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// Which model predicts for the planner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DynamicsArg {
    /// The world model (--model, or the embedded default).
    Model,
    /// The simulator itself (known dynamics; slow, for reference).
    Simulator,
}

/// Options of `dexwm plan`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlanArgs {
    #[command(flatten)]
    pub hand: HandArgs,
    /// Target point cloud (PLY); resampled by FPS to the object's particle count if larger.
    /// Pushing also takes --target-yaw instead.
    #[arg(long, required_unless_present = "target_yaw")]
    pub target: Option<PathBuf>,
    /// Reshaping: also score the start and end with this many particles of the
    /// whole clay against as many points of the target (`dense` in summary.json),
    /// where the target file has that many: less noisy than the model's 300.
    /// 0: off.
    #[arg(long, default_value_t = 1000)]
    pub dense_points: usize,
    /// Pushing: the target yaw of the box (rad), at --target-xy.
    #[arg(long, allow_negative_numbers = true)]
    pub target_yaw: Option<f64>,
    /// Pushing: the target position of the box centre, `x,y` (m; default 0,0, where the box starts).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub target_xy: Option<Vec<f64>>,
    /// World model weights (default: the embedded models of the task); give it
    /// more than once for an ensemble, scored by the mean of its members'
    /// predicted costs and carried out only where every member predicts a gain.
    #[arg(long)]
    pub model: Vec<PathBuf>,
    /// What the world models' dense layers compute in: f32 (as trained), or bf16
    /// weights and activations with f32 sums, faster on CPUs with AVX512_BF16
    /// (AMD Zen 4 and later, Intel Sapphire Rapids and later; refused elsewhere).
    #[arg(long, default_value = "f32")]
    pub precision: Precision,
    /// Task: reshaping (clay toward a shape) or pushing (the box toward a pose).
    #[arg(long, default_value = "reshaping")]
    pub task: Task,
    /// Planner preset: quick (24 samples, horizon 1, 3 iterations: seconds per update on two cores; pushing: 96
    /// samples, pairs of pushes, 5 iterations, both pushes carried out), middle (160 samples, horizon 2, 6
    /// iterations, the better half predicted to the second skill: about a minute per update with one model;
    /// pushing: 192 samples, 8 iterations) or paper (500 samples,
    /// horizon 4, 10 iterations, execute 2).
    #[arg(long, default_value = "quick")]
    pub preset: String,
    /// TOML of a closed-loop configuration (`max_skills`, `success_threshold`, `[planner]`, `[planner.space]`,
    /// `[planner.optimizer]`); replaces the preset.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Optimiser (overrides the preset's): mppi or cem.
    #[arg(long)]
    pub optimizer: Option<Optimizer>,
    /// Candidates per iteration (overrides the preset's).
    #[arg(long)]
    pub samples: Option<usize>,
    /// Iterations per planning update (overrides the preset's).
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Ensemble screening (overrides the preset's): the share of the candidates
    /// that the members after the first predict, the first member's best (1: all).
    #[arg(long)]
    pub screen: Option<f64>,
    /// Reshaping: hold clay farther than this (m) from every hand particle in
    /// each predicted model step (`[planner] motion_gate`; overrides the config's).
    #[arg(long)]
    pub motion_gate: Option<f32>,
    /// Most skills (pushes) carried out.
    #[arg(long)]
    pub max_skills: Option<usize>,
    /// What the planner predicts with.
    #[arg(long, value_enum, default_value_t = DynamicsArg::Model)]
    pub dynamics: DynamicsArg,
    /// Seed of the planner's sampling.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output folder (default: `runs/<target name>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

fn closed_loop_config(args: &PlanArgs) -> Result<ClosedLoopConfig, CliError> {
    let mut config = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| CliError::Output { path: path.clone(), reason: e.to_string() })?;
            toml::from_str(&text).map_err(|e| CliError::Usage(format!("{}: {e}", path.display())))?
        }
        None => ClosedLoopConfig::preset(&args.preset, args.task)
            .ok_or_else(|| CliError::Usage(format!("unknown preset {:?}; use quick, middle or paper", args.preset)))?,
    };
    if let Some(optimizer) = &args.optimizer {
        config.planner.optimizer = optimizer.clone();
    }
    config.planner.samples = args.samples.unwrap_or(config.planner.samples);
    config.planner.iterations = args.iterations.unwrap_or(config.planner.iterations);
    config.planner.screen = args.screen.unwrap_or(config.planner.screen);
    config.planner.motion_gate = args.motion_gate.or(config.planner.motion_gate);
    config.max_skills = args.max_skills.unwrap_or(config.max_skills);
    config.planner.seed = args.seed;
    config.validate()?;
    Ok(config)
}

/// The target with `n` points: FPS where the file has more, an error where it has fewer.
fn load_target(path: &Path, n: usize) -> Result<Vec<[f32; 3]>, CliError> {
    Ok(dexwm_plan::read_target(path, n)?)
}

fn output(path: &Path) -> impl Fn(&dyn std::fmt::Display) -> CliError + '_ {
    move |e| CliError::Output { path: path.to_path_buf(), reason: e.to_string() }
}

pub fn plan(args: &PlanArgs) -> Result<(), CliError> {
    let hand = args.hand.load("ability")?;
    let config = closed_loop_config(args)?;
    let mut models = match (args.model.as_slice(), args.task) {
        ([], Task::Reshaping) => dexwm_plan::default_reshaping_models()?,
        ([], Task::Pushing) => vec![dexwm_plan::default_pushing_model()?],
        (paths, _) => paths.iter().map(DpiNet::load).collect::<Result<_, _>>()?,
    };
    for model in &mut models {
        model.set_precision(args.precision)?;
    }
    let dynamics = match args.dynamics {
        DynamicsArg::Model => Dynamics::Model(&models),
        DynamicsArg::Simulator => Dynamics::Simulator,
    };
    match args.task {
        Task::Reshaping => {
            let setup = ReshapingSetup::new(&hand, ReshapingConfig::default())?;
            let Some(target_path) = &args.target else {
                return Err(CliError::Usage(
                    "reshaping: --target PLY is required (--target-yaw is for pushing)".into(),
                ));
            };
            let target = load_target(target_path, setup.config().n_object)?;
            let dense = dense_target(target_path, args.dense_points)?;
            let mut scene = setup.start_scene()?;
            let plan_run = PlanRun {
                args,
                hand: &hand,
                dynamics,
                target: &target,
                dense_target: dense.as_deref(),
                config: &config,
                fallback: "plan",
            };
            run(&plan_run, &mut scene, |u| {
                format!("CD+EMD {:.4} (CD {:.4}, EMD {:.4})", u.after.total, u.after.cd, u.after.emd)
            })
        }
        Task::Pushing => {
            let setup = PushingSetup::new(&hand, PushingConfig::default())?;
            let target = pushing_target(args, &setup)?;
            let mut scene = setup.start_scene()?;
            let fallback = format!("push_yaw{}", args.target_yaw.unwrap_or(0.0));
            let plan_run = PlanRun {
                args,
                hand: &hand,
                dynamics,
                target: &target,
                dense_target: None,
                config: &config,
                fallback: &fallback,
            };
            run(&plan_run, &mut scene, |u| {
                let p = u.pose;
                format!("CD+EMD {:.4}; box at ({:.3}, {:.3}) yaw {:.2}", u.after.total, p.xy[0], p.xy[1], p.yaw)
            })
        }
    }
}

/// The target with `n` points for the dense score, where the file has that many (and `n` is not 0).
fn dense_target(path: &Path, n: usize) -> Result<Option<Vec<[f32; 3]>>, CliError> {
    if n == 0 || dexwm_data::read_ply(path)?.points.len() < n {
        return Ok(None);
    }
    load_target(path, n).map(Some)
}

/// The box particles at the target pose: `--target PLY` or `--target-yaw` at `--target-xy`.
fn pushing_target(args: &PlanArgs, setup: &PushingSetup) -> Result<Vec<[f32; 3]>, CliError> {
    match (&args.target, args.target_yaw) {
        (Some(path), None) => load_target(path, setup.config().n_object),
        (None, Some(yaw)) => {
            let xy = match args.target_xy.as_deref() {
                None => [0.0, 0.0],
                Some(&[x, y]) if x.is_finite() && y.is_finite() => [x, y],
                Some(v) => {
                    return Err(CliError::Usage(format!("--target-xy: expected two finite numbers x,y, got {v:?}")));
                }
            };
            if !yaw.is_finite() {
                return Err(CliError::Usage(format!("--target-yaw: expected a finite angle, got {yaw}")));
            }
            Ok(setup.box_particles_at(xy, yaw))
        }
        _ => Err(CliError::Usage("pushing: give either --target PLY or --target-yaw".into())),
    }
}

fn output_dir(args: &PlanArgs, fallback: &str) -> Result<PathBuf, CliError> {
    let out = args.out.clone().unwrap_or_else(|| {
        let stem = args.target.as_ref().and_then(|t| t.file_stem()).map(|s| s.to_string_lossy().into_owned());
        PathBuf::from("runs").join(stem.unwrap_or_else(|| fallback.to_string()))
    });
    std::fs::create_dir_all(&out).map_err(|e| output(&out)(&e))?;
    Ok(out)
}

fn thread_pool(args: &PlanArgs) -> Result<rayon::ThreadPool, CliError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
        .map_err(|e| CliError::Usage(format!("cannot start {:?} threads: {e}", args.threads)))
}

/// Ctrl-C sets the flag; the run ends after the current update.
fn stop_flag() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    // A second Ctrl-C after the first one is ignored.
    let _ = ctrlc::set_handler(move || flag.store(true, std::sync::atomic::Ordering::Relaxed));
    stop
}

fn progress(args: &PlanArgs, total: usize, what: &str) -> ProgressBar {
    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(total as u64) };
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{spinner}} [{{elapsed_precise}}] {what} {{pos}}/{{len}} {{bar:30}} {{msg}}"
        ))
        .expect("static template"),
    );
    bar.set_message(format!("planning the first of the {what}"));
    bar
}

/// What one `dexwm plan` run needs besides its plant.
struct PlanRun<'a> {
    args: &'a PlanArgs,
    hand: &'a Hand,
    dynamics: Dynamics<'a>,
    target: &'a [[f32; 3]],
    /// The target at more points, for the dense score.
    dense_target: Option<&'a [[f32; 3]]>,
    config: &'a ClosedLoopConfig,
    /// The output folder's name where neither --out nor --target gives one.
    fallback: &'a str,
}

/// Runs the closed loop on `plant` and writes what both tasks write: the
/// trajectory (one episode per skill or push, the hand and the target
/// attached), target.ply, final.ply, final.png and summary.json.
fn run<P: Plant + Send>(
    run: &PlanRun<'_>,
    plant: &mut P,
    state: impl Fn(&UpdateOf<P>) -> String + Sync,
) -> Result<(), CliError> {
    let &PlanRun { args, hand, dynamics, target, dense_target, config, fallback } = run;
    let out = output_dir(args, fallback)?;
    let pool = thread_pool(args)?;
    let what = match P::TASK {
        Task::Reshaping => "skills",
        Task::Pushing => "pushes",
    };
    let start = plant.observe();
    let dense_start = dense_target.and_then(|_| plant.dense_object());
    let stop = stop_flag();
    let bar = progress(args, config.max_skills, what);
    let t0 = Instant::now();
    let report = pool.install(|| {
        closed_loop(plant, dynamics, target, config, &stop, &mut |u| {
            bar.inc(u.executed.len() as u64);
            bar.set_message(format!("{}; predicted {:.4}; {:.1} s/update", state(u), u.plan.cost, u.plan.seconds));
        })
    })?;
    bar.finish_and_clear();
    let info = RunInfo {
        hand: hand.name(),
        model: &args.model,
        dynamics,
        target: args.target.as_deref(),
        seconds: t0.elapsed().as_secs_f64(),
        threads: pool.current_num_threads(),
    };
    let mut summary = RunSummary::of(plant, &report, target, config, &info)?;
    if let (Some(dense), Some(start), Some(end)) = (dense_target, &dense_start, plant.dense_object()) {
        summary = summary.with_dense(start, &end, dense)?;
    }
    let end = plant.observe();
    let files = RunFiles { hand, target, start: &start, end: &end, episodes: &report.episodes };
    write_run(&out, &files, &summary)?;
    println!("{}: {}", out.display(), summary.line());
    for skill in report.updates.iter().flat_map(|u| &u.executed) {
        println!("  {}", skill.describe());
    }
    println!("  {RUN_FILES}");
    Ok(())
}
