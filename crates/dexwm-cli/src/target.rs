//! `dexwm target`: the embedded targets' generator. Letters of clay with the
//! initial block's volume, and reachable shapes made by carrying out
//! scripted skills in the simulator.

use crate::error::CliError;
use dexwm_data::{Cloud, PlyEncoding, write_ply};
use dexwm_kin::{Hand, MeshResolver, builtin_hand};
use dexwm_plan::{
    LETTERS, LetterConfig, RandomTargets, ReachableTarget, SUCCESS_THRESHOLD, letter, letter_floor, random_reachable,
    reachable,
};
use dexwm_sim::{ReshapingConfig, ReshapingSetup};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, clap::Subcommand)]
pub enum TargetCommand {
    /// A letter (A to Z; the paper uses X, R, T and A) of clay with the default block's volume, as PLY.
    #[command(after_help = "Example:\n  dexwm target letter --letter X --out X.ply")]
    Letter {
        /// The letter.
        #[arg(long)]
        letter: char,
        /// Points of the cloud.
        #[arg(long, default_value_t = 300)]
        points: usize,
        /// Output `.ply`.
        #[arg(long)]
        out: PathBuf,
    },
    /// Every letter (or those of --only), as `<DIR>/<letter>.ply`.
    #[command(
        after_help = "Examples:\n  dexwm target letters --out-dir targets/\n  dexwm target letters --only XRTA --points 1000 --out-dir examples/targets"
    )]
    Letters {
        /// Output folder.
        #[arg(long)]
        out_dir: PathBuf,
        /// Only these letters (default: A to Z).
        #[arg(long)]
        only: Option<String>,
        /// Points of each cloud (the planner samples the object's 300 from them; more give `dexwm plan` a dense score).
        #[arg(long, default_value_t = 300)]
        points: usize,
    },
    /// Reachable targets: the skills of each `[[target]]` of a TOML script carried
    /// out in the simulator from the initial block, as `<DIR>/<name>.ply`.
    #[command(
        after_help = "Example:\n  dexwm target reachable --script examples/targets/reachable.toml --out-dir targets/"
    )]
    Reachable {
        /// TOML with `[[target]]` tables: name, hand (or urdf and hand_spec), steps, and `[[target.skills]]` placements.
        #[arg(long)]
        script: PathBuf,
        /// Output folder.
        #[arg(long)]
        out_dir: PathBuf,
    },
    /// Random reachable targets: `--skills` skills drawn from the random data's
    /// distribution (contact over the clay's footprint and 1 cm beyond) carried
    /// out by `--hand` from the initial block, as `<DIR>/<hand>_<i>.ply`, and the
    /// script that regenerates them as `<DIR>/<hand>_random.toml`.
    #[command(
        after_help = "Example:\n  dexwm target random --hand xhand --count 8 --skills 2 --seed 3 --out-dir targets/"
    )]
    Random {
        /// The hand that carries out the skills.
        #[arg(long, default_value = "ability")]
        hand: String,
        /// Targets to make.
        #[arg(long, default_value_t = 8)]
        count: usize,
        /// Skills per target.
        #[arg(long, default_value_t = 2)]
        skills: usize,
        /// Least CD+EMD from the start: nearer draws are redrawn.
        #[arg(long, default_value_t = 0.015)]
        min_start: f64,
        /// Seed of the draws.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output folder.
        #[arg(long)]
        out_dir: PathBuf,
    },
}

#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct Script {
    target: Vec<ReachableTarget>,
}

fn write(path: &Path, points: Vec<[f32; 3]>) -> Result<(), CliError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| CliError::Output { path: dir.into(), reason: e.to_string() })?;
    }
    let n = points.len();
    write_ply(path, &Cloud::from_points(points), PlyEncoding::Ascii)?;
    println!("{}: {n} points", path.display());
    Ok(())
}

/// Prints what clay of exactly the letter's shape scores against the target
/// (`letter_floor`): the closest a closed loop can end.
fn print_floor(c: char, config: &LetterConfig) -> Result<(), CliError> {
    let totals: Vec<f64> = letter_floor(c, config)?.iter().map(|d| d.total).collect();
    let (lo, hi) = totals.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), t| (l.min(*t), h.max(*t)));
    println!(
        "  same-shape floor of {c} at {} points: CD+EMD {lo:.4}-{hi:.4} (the letter sampled again from other lattices; the success threshold, at the model's 300 particles, is {SUCCESS_THRESHOLD})",
        config.points
    );
    Ok(())
}

pub fn run(command: &TargetCommand) -> Result<(), CliError> {
    match command {
        TargetCommand::Letter { letter: c, points, out } => {
            let config = LetterConfig { points: *points, ..Default::default() };
            write(out, letter(*c, &config)?)?;
            print_floor(*c, &config)
        }
        TargetCommand::Letters { out_dir, only, points } => {
            let config = LetterConfig { points: *points, ..Default::default() };
            let chosen: Vec<char> = match only {
                Some(s) => s.chars().map(|c| c.to_ascii_uppercase()).collect(),
                None => LETTERS.to_vec(),
            };
            for c in chosen {
                write(&out_dir.join(format!("{c}.ply")), letter(c, &config)?)?;
                print_floor(c, &config)?;
            }
            Ok(())
        }
        TargetCommand::Reachable { script, out_dir } => {
            let text = std::fs::read_to_string(script)
                .map_err(|e| CliError::Output { path: script.clone(), reason: e.to_string() })?;
            let script_data: Script =
                toml::from_str(&text).map_err(|e| CliError::Usage(format!("{}: {e}", script.display())))?;
            let folder = script.parent().unwrap_or(Path::new("."));
            for t in &script_data.target {
                let hand = match &t.urdf {
                    Some(urdf) => {
                        let spec = t.hand_spec.as_ref().map(|s| folder.join(s));
                        Hand::from_files(folder.join(urdf), spec.as_deref(), &MeshResolver::default())?
                    }
                    None => builtin_hand(&t.hand)?,
                };
                let setup = ReshapingSetup::new(&hand, ReshapingConfig::default())?;
                let mut scene = setup.start_scene()?;
                let points = reachable(&mut scene, t)?;
                write(&out_dir.join(format!("{}.ply", t.name)), points)?;
            }
            Ok(())
        }
        TargetCommand::Random { hand, count, skills, min_start, seed, out_dir } => {
            let config = RandomTargets {
                count: *count,
                skills: *skills,
                min_start: *min_start,
                seed: *seed,
                ..Default::default()
            };
            let setup = ReshapingSetup::new(&builtin_hand(hand)?, ReshapingConfig::default())?;
            let made = random_reachable(&setup, hand, &config)?;
            std::fs::create_dir_all(out_dir)
                .map_err(|e| CliError::Output { path: out_dir.clone(), reason: e.to_string() })?;
            let script = out_dir.join(format!("{hand}_random.toml"));
            let mut text = format!(
                "# {count} random reachable targets of the {hand} hand, {skills} skills each (seed {seed}, at least {min_start} from the start).\n# Regenerate with: dexwm target reachable --script {} --out-dir DIR\n\n",
                script.display()
            );
            let targets: Vec<ReachableTarget> = made.iter().map(|m| m.target.clone()).collect();
            text += &toml::to_string(&Script { target: targets })
                .map_err(|e| CliError::Output { path: script.clone(), reason: e.to_string() })?;
            for m in made {
                write(&out_dir.join(format!("{}.ply", m.target.name)), m.points)?;
                println!("  CD+EMD from the start: {:.4}", m.from_start);
            }
            std::fs::write(&script, text)
                .map_err(|e| CliError::Output { path: script.clone(), reason: e.to_string() })?;
            println!("{}: the script", script.display());
            Ok(())
        }
    }
}
