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
    #[command(
        after_help = "Examples:\n  dexwm collect --hand leap                    (100 pushing episodes into ./leap_pushing.mcap)\n  dexwm collect --hand ability --task reshaping --episodes 20 --seed 3 --out ability_reshape.mcap"
    )]
    Collect(collect::CollectArgs),
    /// The paper's prediction metrics (MSE, CD, EMD) of a world model on a dataset, per hand.
    #[command(
        after_help = "Examples:\n  dexwm eval --model models/reshaping.safetensors --data ability_reshape.mcap --horizon 8"
    )]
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
        /// What the dense layers compute in: f32, or bf16 (CPUs with AVX512_BF16).
        #[arg(long, default_value = "f32")]
        precision: dexwm_graph::Precision,
        /// Only the reshaping episodes of this skill (as their header records it:
        /// fingers_pinch, palm_press, thumb_pinch, finger_stroke).
        #[arg(long)]
        skill: Option<dexwm_kin::Skill>,
        /// Predict as the planner does with `--motion-gate M`: at each step, object
        /// particles farther than M (m) from every hand particle keep their place.
        #[arg(long)]
        motion_gate: Option<f32>,
    },
    /// Import recorded real data as a dexwm dataset.
    #[command(
        after_help = "Examples:\n  dexwm import human --hand-meshes meshes/ --frames frames/ --cameras cams.json --out human.mcap"
    )]
    Import {
        #[command(subcommand)]
        command: import::ImportCommand,
    },
    /// Object particles from one frame of fixed depth cameras (back-project, fuse, crop, drop the table,
    /// remove outliers, even the density, FPS).
    #[command(
        after_help = "Examples:\n  dexwm perceive --frames frames/0042 --cameras cams.json --n 300 --out clay.ply"
    )]
    Perceive(perceive::PerceiveArgs),
    /// Plan and carry out skills toward a target shape (closed loop: world model plans, simulator executes).
    #[command(
        after_help = "Examples:\n  dexwm plan --target examples/targets/X.ply --out runs/X\n  dexwm plan --task pushing --target-yaw 0.6 --target-xy -0.04,0.03\n  dexwm plan --target examples/targets/R.ply --dynamics simulator --max-skills 6"
    )]
    Plan(plan::PlanArgs),
    /// Make target point clouds: letters of clay, or scripted skills carried out in the simulator.
    #[command(
        after_help = "Examples:\n  dexwm target letter --letter X --out X.ply\n  dexwm target reachable --script examples/targets/reachable.toml --out-dir targets/"
    )]
    Target {
        #[command(subcommand)]
        command: target::TargetCommand,
    },
    /// Hardware: drive real hands over serial links (ability, leap; xhand experimental), or emulate them.
    #[command(
        after_help = "Examples:\n  dexwm hw emulate --hand leap         (prints a pseudo-terminal path)\n  dexwm hw ping --hand leap --port /dev/pts/5"
    )]
    Hw {
        #[command(subcommand)]
        command: hw::HwCommand,
    },
    /// List the built-in hands with DoF, joints, limits and particle counts.
    #[command(after_help = "Examples:\n  dexwm hands --json")]
    Hands {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Hand tools.
    #[command(
        after_help = "Examples:\n  dexwm hand show --hand xhand --random --seed 1 --out xhand.ply --mcap xhand.mcap"
    )]
    Hand {
        #[command(subcommand)]
        command: HandCommand,
    },
    /// Print the episodes of a dataset: hands, tasks, domains, counts and step ranges.
    #[command(after_help = "Examples:\n  dexwm inspect leap_pushing.mcap")]
    Inspect {
        /// A dexwm `.mcap` dataset.
        file: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Write one step of an episode as PLY.
    #[command(
        after_help = "Examples:\n  dexwm export leap_pushing.mcap --episode 0 --step -1 --which both --out last.ply"
    )]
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
    #[command(after_help = "Examples:\n  dexwm render leap_pushing.mcap --episode 0 --out episode0.png")]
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
    #[command(
        after_help = "Example:\n  dexwm hand show --hand xhand --random --seed 1 --out xhand.ply --mcap xhand.mcap"
    )]
    Show(hands::ShowArgs),
}

fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Collect(args) => collect::collect(&args),
        Command::Eval { model, data, horizon, json, precision, skill, motion_gate } => {
            eval::eval(&model, &data, horizon.max(1), json, precision, skill, motion_gate)
        }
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

#[cfg(test)]
mod tests {
    use super::Cli;
    use clap::{CommandFactory, Parser};

    /// Every subcommand's help shows an example, and every example parses.
    #[test]
    fn every_subcommand_has_an_example_that_parses() {
        fn visit(cmd: &clap::Command, path: &mut Vec<String>, seen: &mut usize) {
            for sub in cmd.get_subcommands().filter(|s| s.get_name() != "help") {
                path.push(sub.get_name().to_string());
                if sub.has_subcommands() {
                    visit(sub, path, seen);
                } else {
                    let help = sub.get_after_help().map(|h| h.to_string()).unwrap_or_default();
                    let examples: Vec<&str> = help.lines().map(str::trim).filter(|l| l.starts_with("dexwm ")).collect();
                    assert!(!examples.is_empty(), "`dexwm {}` has no example in its help", path.join(" "));
                    for example in examples {
                        // Drop a trailing comment in parentheses.
                        let line = example.split("  (").next().unwrap_or(example);
                        let words: Vec<&str> = line.split_whitespace().collect();
                        if let Err(e) = Cli::try_parse_from(&words) {
                            panic!("example `{line}` does not parse: {e}");
                        }
                        *seen += 1;
                    }
                }
                path.pop();
            }
        }
        let mut seen = 0;
        visit(&Cli::command(), &mut Vec::new(), &mut seen);
        assert!(seen >= 20, "{seen} examples");
    }
}
