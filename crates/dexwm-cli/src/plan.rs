//! `dexwm plan`: closed-loop reshaping toward a target point cloud, or
//! pushing the box toward a target pose, with the world model as the
//! planner's model and the simulator as the plant.

use crate::error::CliError;
use crate::hands::HandArgs;
use crate::render::{Layer, draw_views};
use dexwm_data::{Cloud, DatasetWriter, PlyEncoding, StepArray, Task, read_ply, write_ply};
use dexwm_graph::DpiNet;
use dexwm_kin::Hand;
use dexwm_kin::farthest_point_sampling;
use dexwm_plan::{
    ClosedLoopConfig, Distances, Dynamics, Ending, Optimizer, PushDynamics, PushSpace, closed_loop, push_closed_loop,
};
use dexwm_sim::{EpisodeData, PushingConfig, PushingSetup, ReshapingConfig, ReshapingSetup};
use indicatif::{ProgressBar, ProgressStyle};
use plotters::style::RGBColor;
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
    /// Pushing: the target yaw of the box (rad), at --target-xy.
    #[arg(long, allow_negative_numbers = true)]
    pub target_yaw: Option<f64>,
    /// Pushing: the target position of the box centre, `x,y` (m; default 0,0, where the box starts).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub target_xy: Option<Vec<f64>>,
    /// World model weights (default: the embedded model of the task).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Task: reshaping (clay toward a shape) or pushing (the box toward a pose).
    #[arg(long, default_value = "reshaping")]
    pub task: Task,
    /// Planner preset: quick (minutes on two cores; pushing: 96 samples, pairs of pushes, 5 iterations, both
    /// pushes carried out) or paper (500 samples, horizon 4, 10 iterations, execute 2).
    #[arg(long, default_value = "quick")]
    pub preset: String,
    /// TOML of a closed-loop configuration (`max_skills`, `success_threshold`, `[planner]`, `[planner.space]`,
    /// `[planner.optimizer]`); replaces the preset.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Optimiser (overrides the preset's): mppi or cem.
    #[arg(long)]
    pub optimizer: Option<String>,
    /// Candidates per iteration (overrides the preset's).
    #[arg(long)]
    pub samples: Option<usize>,
    /// Iterations per planning update (overrides the preset's).
    #[arg(long)]
    pub iterations: Option<usize>,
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
    /// Output folder (default: runs/<target name>).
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
            .ok_or_else(|| CliError::Usage(format!("unknown preset {:?}; use quick or paper", args.preset)))?,
    };
    match args.optimizer.as_deref() {
        None => {}
        Some("mppi") => config.planner.optimizer = Optimizer::default(),
        Some("cem") => config.planner.optimizer = Optimizer::Cem { elite_fraction: 0.1, smoothing: 0.1 },
        Some(other) => return Err(CliError::Usage(format!("unknown optimizer {other:?}; use mppi or cem"))),
    }
    config.planner.samples = args.samples.unwrap_or(config.planner.samples);
    config.planner.iterations = args.iterations.unwrap_or(config.planner.iterations);
    config.max_skills = args.max_skills.unwrap_or(config.max_skills);
    config.planner.seed = args.seed;
    config.planner.validate()?;
    Ok(config)
}

/// The target with `n` points: FPS where the file has more, an error where it has fewer.
fn load_target(path: &Path, n: usize) -> Result<Vec<[f32; 3]>, CliError> {
    let cloud = read_ply(path)?;
    if cloud.points.len() < n {
        return Err(CliError::Usage(format!(
            "{}: the target has {} points; the object has {n} particles (EMD needs equal sizes)",
            path.display(),
            cloud.points.len()
        )));
    }
    if cloud.points.len() == n {
        return Ok(cloud.points);
    }
    Ok(farthest_point_sampling(&cloud.points, n, 0).into_iter().map(|i| cloud.points[i]).collect())
}

fn output(path: &Path) -> impl Fn(&dyn std::fmt::Display) -> CliError + '_ {
    move |e| CliError::Output { path: path.to_path_buf(), reason: e.to_string() }
}

pub fn plan(args: &PlanArgs) -> Result<(), CliError> {
    match args.task {
        Task::Reshaping => plan_reshaping(args),
        Task::Pushing => plan_pushing(args),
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

/// What both tasks write: the trajectory (one episode per skill or push, the
/// target attached), target.ply, final.ply, final.png and summary.json.
#[allow(clippy::too_many_arguments)]
fn write_outputs(
    out: &Path,
    hand: &Hand,
    target: &[[f32; 3]],
    start: &[[f32; 3]],
    end: &[[f32; 3]],
    episodes: &[EpisodeData],
    summary: &serde_json::Value,
    ending: Ending,
    (from, to): (Distances, Distances),
    what: &str,
) -> Result<(), CliError> {
    let mcap = out.join("trajectory.mcap");
    let mut writer = DatasetWriter::create(&mcap)?;
    writer.attach_hand(hand.name(), hand.urdf_text(), &hand.spec().to_toml())?;
    let target_ply = out.join("target.ply");
    write_ply(&target_ply, &Cloud::from_points(target.to_vec()), PlyEncoding::BinaryLittleEndian)?;
    let target_bytes = std::fs::read(&target_ply).map_err(|e| output(&target_ply)(&e))?;
    writer.attach("target.ply", "application/x-ply", &target_bytes)?;
    for e in episodes {
        e.write(&mut writer)?;
    }
    writer.finish()?;
    write_ply(out.join("final.ply"), &Cloud::from_points(end.to_vec()), PlyEncoding::BinaryLittleEndian)?;
    let one = |p: &[[f32; 3]]| StepArray::from_vec(1, p.len(), 3, p.iter().flatten().copied().collect());
    if let (Some(tgt), Some(st), Some(en)) = (one(target), one(start), one(end)) {
        let layers = [
            Layer { points: &tgt, early: RGBColor(120, 200, 120), late: RGBColor(120, 200, 120), radius: 4 },
            Layer { points: &st, early: RGBColor(200, 210, 230), late: RGBColor(200, 210, 230), radius: 2 },
            Layer { points: &en, early: RGBColor(10, 50, 140), late: RGBColor(10, 50, 140), radius: 2 },
        ];
        draw_views(&out.join("final.png"), 1200, &layers)?;
    }
    let summary_path = out.join("summary.json");
    std::fs::write(&summary_path, serde_json::to_string_pretty(summary).map_err(|e| output(&summary_path)(&e))?)
        .map_err(|e| output(&summary_path)(&e))?;
    let ending = match ending {
        Ending::Success => "success".to_string(),
        Ending::Budget => format!("not reached within the budget of {what}"),
        Ending::NoImprovement => format!("not reached: none of the {what} was predicted to improve on doing nothing"),
        Ending::Stopped => "stopped".to_string(),
    };
    println!(
        "{}: CD+EMD {:.4} -> {:.4} (CD {:.4}, EMD {:.4}) in {} {what}, {:.0} s; {ending}",
        out.display(),
        from.total,
        to.total,
        to.cd,
        to.emd,
        summary["skills"],
        summary["seconds"].as_f64().unwrap_or(0.0),
    );
    println!("  trajectory.mcap (Foxglove), final.ply, final.png (green target, light start, dark end), summary.json");
    Ok(())
}

fn plan_pushing(args: &PlanArgs) -> Result<(), CliError> {
    let hand = args.hand.load("ability")?;
    let config = closed_loop_config(args)?;
    let model = match &args.model {
        Some(path) => DpiNet::load(path)?,
        None => dexwm_plan::default_pushing_model()?,
    };
    let setup = PushingSetup::new(&hand, PushingConfig::default())?;
    let target = match (&args.target, args.target_yaw) {
        (Some(path), None) => load_target(path, setup.config().n_object)?,
        (None, Some(yaw)) => {
            let xy = match args.target_xy.as_deref() {
                None => [0.0, 0.0],
                Some(&[x, y]) if x.is_finite() && y.is_finite() && yaw.is_finite() => [x, y],
                Some(v) => {
                    return Err(CliError::Usage(format!("--target-xy: expected two finite numbers x,y, got {v:?}")));
                }
            };
            if !yaw.is_finite() {
                return Err(CliError::Usage(format!("--target-yaw: expected a finite angle, got {yaw}")));
            }
            setup.box_particles_at(xy, yaw)
        }
        _ => return Err(CliError::Usage("pushing: give either --target PLY or --target-yaw".into())),
    };
    let out = output_dir(args, &format!("push_yaw{}", args.target_yaw.unwrap_or(0.0)))?;
    let pool = thread_pool(args)?;
    // The box rests at the origin; the hand starts well above it.
    let mut q0 = hand.rest_q();
    if let Some(iz) = hand.q_index("mount_z") {
        q0[iz] += 0.2;
    }
    let mut scene = setup.scene(&q0, [0.0, 0.0], 0.0)?;
    let start = scene.object_particles();
    let stop = stop_flag();
    let bar = progress(args, config.max_skills, "pushes");
    let dynamics = match args.dynamics {
        DynamicsArg::Model => PushDynamics::Model(&model),
        DynamicsArg::Simulator => PushDynamics::Simulator,
    };
    let space = PushSpace::default();
    let t0 = Instant::now();
    let report = pool.install(|| {
        push_closed_loop(&mut scene, dynamics, &space, &target, &config, &stop, &mut |u| {
            bar.inc(u.executed.len() as u64);
            bar.set_message(format!(
                "CD+EMD {:.4}; box at ({:.3}, {:.3}) yaw {:.2}; predicted {:.4}; {:.1} s/update",
                u.after.total, u.pose.xy[0], u.pose.xy[1], u.pose.yaw, u.plan.cost, u.plan.seconds
            ));
        })
    })?;
    bar.finish_and_clear();
    let seconds = t0.elapsed().as_secs_f64();
    let target_pose = dexwm_plan::fit_box_pose(&setup, &target).ok();
    let summary = serde_json::json!({
        "task": "pushing",
        "target": args.target,
        "target_pose": target_pose,
        "hand": hand.name(),
        "model": args.model.as_ref().map(|p| p.display().to_string()).unwrap_or("embedded default".into()),
        "dynamics": format!("{:?}", args.dynamics).to_lowercase(),
        "start": report.start,
        "end": report.end,
        "box_start": report.poses[0],
        "box_end": report.poses[1],
        "success": report.success,
        "success_threshold": config.success_threshold,
        "skills": report.updates.iter().map(|u| u.executed.len()).sum::<usize>(),
        "steps": report.steps,
        "ending": report.ending,
        "seconds": seconds,
        "seconds_per_update": report.updates.iter().map(|u| u.plan.seconds).collect::<Vec<_>>(),
        "threads": pool.current_num_threads(),
        "config": config,
        "space": space,
        "updates": report.updates,
    });
    let end = scene.object_particles();
    write_outputs(
        &out,
        &hand,
        &target,
        &start,
        &end,
        &report.episodes,
        &summary,
        report.ending,
        (report.start, report.end),
        "pushes",
    )
}

fn plan_reshaping(args: &PlanArgs) -> Result<(), CliError> {
    let hand = args.hand.load("ability")?;
    let config = closed_loop_config(args)?;
    let model = match &args.model {
        Some(path) => DpiNet::load(path)?,
        None => dexwm_plan::default_reshaping_model()?,
    };
    let setup = ReshapingSetup::new(&hand, ReshapingConfig::default())?;
    let Some(target_path) = &args.target else {
        return Err(CliError::Usage("reshaping: --target PLY is required (--target-yaw is for pushing)".into()));
    };
    let target = load_target(target_path, setup.config().n_object)?;
    let out = output_dir(args, "plan")?;
    let pool = thread_pool(args)?;

    // The hand starts well above the clay; the first skill places it.
    let mut q0 = hand.rest_q();
    if let Some(iz) = hand.q_index("mount_z") {
        q0[iz] += 0.2;
    }
    let mut scene = setup.scene(&q0)?;
    scene.settle(1)?;
    let start = scene.object_particles();
    let stop = stop_flag();
    let bar = progress(args, config.max_skills, "skills");
    let dynamics = match args.dynamics {
        DynamicsArg::Model => Dynamics::Model(&model),
        DynamicsArg::Simulator => Dynamics::Simulator,
    };
    let t0 = Instant::now();
    let report = pool.install(|| {
        closed_loop(&mut scene, dynamics, &target, &config, &stop, &mut |u| {
            bar.inc(u.executed.len() as u64);
            bar.set_message(format!(
                "CD+EMD {:.4} (CD {:.4}, EMD {:.4}); predicted {:.4}; {:.1} s/update",
                u.after.total, u.after.cd, u.after.emd, u.plan.cost, u.plan.seconds
            ));
        })
    })?;
    bar.finish_and_clear();
    let seconds = t0.elapsed().as_secs_f64();
    let per_update: Vec<f64> = report.updates.iter().map(|u| u.plan.seconds).collect();
    let summary = serde_json::json!({
        "task": "reshaping",
        "target": args.target,
        "hand": hand.name(),
        "model": args.model.as_ref().map(|p| p.display().to_string()).unwrap_or("embedded default".into()),
        "dynamics": format!("{:?}", args.dynamics).to_lowercase(),
        "start": report.start,
        "end": report.end,
        "cd": report.end.cd,
        "emd": report.end.emd,
        "success": report.success,
        "success_threshold": config.success_threshold,
        "skills": report.updates.iter().map(|u| u.executed.len()).sum::<usize>(),
        "steps": report.steps,
        "stopped": report.stopped,
        "ending": report.ending,
        "seconds": seconds,
        "seconds_per_update": per_update,
        "threads": pool.current_num_threads(),
        "config": config,
        "updates": report.updates,
    });
    let end = scene.object_particles();
    write_outputs(
        &out,
        &hand,
        &target,
        &start,
        &end,
        &report.episodes,
        &summary,
        report.ending,
        (report.start, report.end),
        "skills",
    )
}
