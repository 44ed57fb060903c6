//! `dexwm target`: the embedded targets' generator. Letters of clay with the
//! initial block's volume, and reachable shapes made by carrying out
//! scripted skills in the simulator.

use crate::error::CliError;
use dexwm_data::{Cloud, PlyEncoding, write_ply};
use dexwm_kin::builtin_hand;
use dexwm_plan::{LETTERS, LetterConfig, ReachableTarget, letter, reachable};
use dexwm_sim::{ReshapingConfig, ReshapingSetup};
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, clap::Subcommand)]
pub enum TargetCommand {
    /// A letter (X, R, T or A) of clay with the default block's volume, as PLY.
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
    /// Every letter, as `<DIR>/<letter>.ply`.
    Letters {
        /// Output folder.
        #[arg(long)]
        out_dir: PathBuf,
    },
    /// Reachable targets: the skills of each `[[target]]` of a TOML script carried
    /// out in the simulator from the initial block, as `<DIR>/<name>.ply`.
    Reachable {
        /// TOML with `[[target]]` tables: name, hand, steps, and `[[target.skills]]` placements.
        #[arg(long)]
        script: PathBuf,
        /// Output folder.
        #[arg(long)]
        out_dir: PathBuf,
    },
}

#[derive(Deserialize)]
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

pub fn run(command: &TargetCommand) -> Result<(), CliError> {
    match command {
        TargetCommand::Letter { letter: c, points, out } => {
            write(out, letter(*c, &LetterConfig { points: *points, ..Default::default() })?)
        }
        TargetCommand::Letters { out_dir } => {
            for c in LETTERS {
                write(&out_dir.join(format!("{c}.ply")), letter(c, &LetterConfig::default())?)?;
            }
            Ok(())
        }
        TargetCommand::Reachable { script, out_dir } => {
            let text = std::fs::read_to_string(script)
                .map_err(|e| CliError::Output { path: script.clone(), reason: e.to_string() })?;
            let script_data: Script =
                toml::from_str(&text).map_err(|e| CliError::Usage(format!("{}: {e}", script.display())))?;
            for t in &script_data.target {
                let hand = builtin_hand(&t.hand)?;
                let setup = ReshapingSetup::new(&hand, ReshapingConfig::default())?;
                let mut q0 = hand.rest_q();
                if let Some(iz) = hand.q_index("mount_z") {
                    q0[iz] += 0.2;
                }
                let mut scene = setup.scene(&q0)?;
                scene.settle(1)?;
                let points = reachable(&mut scene, t)?;
                write(&out_dir.join(format!("{}.ply", t.name)), points)?;
            }
            Ok(())
        }
    }
}
