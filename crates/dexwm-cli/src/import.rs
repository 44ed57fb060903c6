//! `dexwm import human`: a recorded human demonstration (a hand-mesh sequence
//! plus depth frames of the object) as a real-domain dataset episode.

use crate::error::CliError;
use dexwm_data::perception::{PerceptionConfig, read_cameras, read_depth_png};
use dexwm_data::{DatasetWriter, Domain, EpisodeInfo, StepRecord, Task, perception};
use dexwm_kin::MeshSequence;
use std::path::PathBuf;

/// What `dexwm import` reads.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum ImportCommand {
    /// A human demonstration: one hand mesh per frame (fixed topology, OBJ or PLY) and one folder of
    /// depth images per frame (`<camera>.png`, sorted by name like the meshes).
    #[command(
        after_help = "Example:\n  dexwm import human --hand-meshes meshes/ --frames frames/ --cameras cams.json --out human.mcap"
    )]
    Human {
        /// Folder of hand meshes, one per frame.
        #[arg(long)]
        hand_meshes: PathBuf,
        /// Folder with one subfolder of depth images per frame.
        #[arg(long)]
        frames: PathBuf,
        /// Cameras JSON (see `dexwm perceive`).
        #[arg(long)]
        cameras: PathBuf,
        /// Task of the episode.
        #[arg(long, default_value = "reshaping")]
        task: Task,
        /// Hand particles (FPS on the first frame's vertices, tracked by vertex).
        #[arg(long, default_value_t = 200)]
        n_hand: usize,
        /// Object particles perceived per frame.
        #[arg(long, default_value_t = 300)]
        n_object: usize,
        /// Seconds between frames.
        #[arg(long, default_value_t = 0.1)]
        step_dt: f64,
        /// TOML of the perception parameters.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output `.mcap` dataset (one episode).
        #[arg(long)]
        out: PathBuf,
    },
}

pub fn import(command: &ImportCommand) -> Result<(), CliError> {
    let ImportCommand::Human { hand_meshes, frames, cameras, task, n_hand, n_object, step_dt, config, out } = command;
    let config: PerceptionConfig = match config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| CliError::Output { path: path.clone(), reason: e.to_string() })?;
            toml::from_str(&text).map_err(|e| CliError::Usage(format!("{}: {e}", path.display())))?
        }
        None => PerceptionConfig::default(),
    };
    let meshes = MeshSequence::load(hand_meshes)?;
    let cams = read_cameras(cameras)?;
    let mut frame_dirs: Vec<PathBuf> = std::fs::read_dir(frames)
        .map_err(|e| CliError::Output { path: frames.clone(), reason: e.to_string() })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    frame_dirs.sort();
    if frame_dirs.len() != meshes.files.len() {
        return Err(CliError::Usage(format!(
            "{}: {} frame folders, {}: {} hand meshes; every frame needs both",
            frames.display(),
            frame_dirs.len(),
            hand_meshes.display(),
            meshes.files.len()
        )));
    }
    let chosen = meshes.particle_vertices(*n_hand);
    let mut writer = DatasetWriter::create(out)?;
    writer.begin_episode(EpisodeInfo {
        hand: "human".into(),
        task: *task,
        domain: Domain::Real,
        joint_names: Vec::new(),
        n_hand: chosen.len(),
        n_object: *n_object,
        object_correspondence: false,
        step_dt: *step_dt,
        seed: 0,
        params: serde_json::json!({
            "source": "dexwm import human",
            "hand_meshes": hand_meshes,
            "frames": frames,
            "hand_vertices": chosen,
            "perception": config,
            "final_step_has_no_action": true,
        }),
    })?;
    let steps = meshes.files.len();
    for (t, dir) in frame_dirs.iter().enumerate() {
        let images =
            cams.iter().map(|c| read_depth_png(dir.join(format!("{}.png", c.name)))).collect::<Result<Vec<_>, _>>()?;
        // The hand's own vertices mask it out of the object cloud.
        let object =
            perception::perceive(&cams, &images, *n_object, &config, dir, None, &meshes.vertices[t])?.particles;
        let hand = meshes.particles(&chosen, t);
        let next = if t + 1 < steps { meshes.particles(&chosen, t + 1) } else { hand.clone() };
        let action: Vec<[f32; 3]> =
            hand.iter().zip(&next).map(|(a, b)| [b[0] - a[0], b[1] - a[1], b[2] - a[2]]).collect();
        writer.write_step(&StepRecord {
            hand: &hand,
            object: &object,
            q: &[],
            u: &[],
            particle_action: &action,
            object_pose: None,
        })?;
    }
    writer.end_episode()?;
    writer.finish()?;
    println!(
        "{}: 1 human episode of {steps} steps, {} hand and {n_object} object particles",
        out.display(),
        chosen.len()
    );
    Ok(())
}
