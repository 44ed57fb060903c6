//! `dexwm`: the command-line front of the dexwm crates. Each subcommand is a
//! thin module over library calls; errors are printed with their context and
//! turn into a non-zero exit code, never a panic.

mod collect;
mod error;
mod eval;
mod hands;
mod hw;
mod import;
mod inspect;
mod perceive;
mod plan;
mod render;
mod target;

use clap::{Parser, Subcommand};
use error::CliError;
use std::path::PathBuf;
use std::process::ExitCode;

/// Cross-embodiment particle world models for dexterous hands.
#[derive(Parser)]
#[command(name = "dexwm", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Collect a random-interaction dataset in simulation.
    Collect(collect::CollectArgs),
    /// The paper's prediction metrics (MSE, CD, EMD) of a world model on a dataset, per hand.
    Eval {
        /// World model weights (.safetensors from `python -m dexwm_py.train`).
        #[arg(long)]
        model: std::path::PathBuf,
        /// A dexwm `.mcap` dataset.
        #[arg(long)]
        data: std::path::PathBuf,
        /// Rollout horizon (the paper: 10).
        #[arg(long, default_value_t = 10)]
        horizon: usize,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Import recorded real data as a dexwm dataset.
    Import {
        #[command(subcommand)]
        command: import::ImportCommand,
    },
    /// Object particles from one frame of fixed depth cameras (back-project, fuse, crop, drop the table,
    /// remove outliers, even the density, FPS).
    Perceive(perceive::PerceiveArgs),
    /// Plan and carry out skills toward a target shape (closed loop: world model plans, simulator executes).
    Plan(plan::PlanArgs),
    /// Make target point clouds: letters of clay, or scripted skills carried out in the simulator.
    Target {
        #[command(subcommand)]
        command: target::TargetCommand,
    },
    /// Hardware: drive real hands over serial links (ability, leap; xhand experimental), or emulate them.
    Hw {
        #[command(subcommand)]
        command: hw::HwCommand,
    },
    /// List the built-in hands with DoF, joints, limits and particle counts.
    Hands {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Hand tools.
    Hand {
        #[command(subcommand)]
        command: HandCommand,
    },
    /// Print the episodes of a dataset: hands, tasks, domains, counts and step ranges.
    Inspect {
        /// A dexwm `.mcap` dataset.
        file: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Write one step of an episode as PLY.
    Export {
        /// A dexwm `.mcap` dataset.
        file: PathBuf,
        /// Episode index.
        #[arg(long, default_value_t = 0)]
        episode: usize,
        /// Step index (negative counts from the end).
        #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
        step: i64,
        /// Which particles: the object, the hand, or both (with a `group` property: 0 object, 1 hand).
        #[arg(long, value_enum, default_value_t = inspect::Which::Object)]
        which: inspect::Which,
        /// Write ASCII PLY instead of binary.
        #[arg(long)]
        ascii: bool,
        /// Output `.ply` file.
        #[arg(long)]
        out: PathBuf,
    },
    /// Draw an episode's hand and object particles (top and side views, colour by time) as PNG.
    Render {
        /// A dexwm `.mcap` dataset.
        file: PathBuf,
        /// Episode index.
        #[arg(long, default_value_t = 0)]
        episode: usize,
        /// Output `.png` file.
        #[arg(long)]
        out: PathBuf,
        /// Image width in pixels (height is half of it).
        #[arg(long, default_value_t = 1200)]
        width: u32,
    },
}

#[derive(Subcommand)]
enum HandCommand {
    /// Write a hand's particles at a configuration as PLY (and a scene as MCAP).
    Show(hands::ShowArgs),
}

fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Collect(args) => collect::collect(&args),
        Command::Eval { model, data, horizon, json } => eval::eval(&model, &data, horizon.max(1), json),
        Command::Plan(args) => plan::plan(&args),
        Command::Perceive(args) => perceive::perceive(&args),
        Command::Import { command } => import::import(&command),
        Command::Target { command } => target::run(&command),
        Command::Hw { command } => hw::run(&command),
        Command::Hands { json } => hands::list(json),
        Command::Hand { command: HandCommand::Show(args) } => hands::show(&args),
        Command::Inspect { file, json } => inspect::inspect(&file, json),
        Command::Export { file, episode, step, which, ascii, out } => {
            inspect::export(&file, episode, step, which, ascii, &out)
        }
        Command::Render { file, episode, out, width } => render::render_episode(&file, episode, &out, width),
    }
}

/// Restores the default SIGPIPE action, so `dexwm inspect x | head` ends
/// quietly like other Unix tools instead of failing on a closed pipe.
fn default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: setting a signal disposition to SIG_DFL at startup, before any thread exists.
    #[allow(unsafe_code)]
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn main() -> ExitCode {
    default_sigpipe();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("dexwm: error: {e}");
            ExitCode::FAILURE
        }
    }
}
