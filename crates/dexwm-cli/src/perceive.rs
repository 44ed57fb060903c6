//! `dexwm perceive`: object particles from one frame of fixed depth cameras.

use crate::error::CliError;
use dexwm_data::perception::{PerceptionConfig, perceive_files};
use dexwm_data::{Cloud, PlyEncoding, write_ply};
use std::path::PathBuf;

/// Options of `dexwm perceive`.
#[derive(Debug, Clone, clap::Args)]
pub struct PerceiveArgs {
    /// Folder with one 16-bit depth PNG per camera, named `<camera>.png`.
    #[arg(long)]
    pub frames: PathBuf,
    /// Cameras JSON: a list of {name, width, height, fx, fy, cx, cy, depth_scale, world_from_camera}.
    #[arg(long)]
    pub cameras: PathBuf,
    /// Particles to pick.
    #[arg(long, default_value_t = 300)]
    pub n: usize,
    /// TOML of the pipeline's parameters (workspace box, table, outliers, voxel).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Write every stage's cloud as PLY into this folder.
    #[arg(long)]
    pub dump: Option<PathBuf>,
    /// Output PLY.
    #[arg(long)]
    pub out: PathBuf,
    /// Print the stages and the coverage as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn perceive(args: &PerceiveArgs) -> Result<(), CliError> {
    let config: PerceptionConfig = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| CliError::Output { path: path.clone(), reason: e.to_string() })?;
            toml::from_str(&text).map_err(|e| CliError::Usage(format!("{}: {e}", path.display())))?
        }
        None => PerceptionConfig::default(),
    };
    if let Some(dir) = &args.dump {
        std::fs::create_dir_all(dir).map_err(|e| CliError::Output { path: dir.clone(), reason: e.to_string() })?;
    }
    let out = perceive_files(&args.cameras, &args.frames, args.n, &config, args.dump.as_deref())?;
    write_ply(&args.out, &Cloud::from_points(out.particles.clone()), PlyEncoding::BinaryLittleEndian)?;
    for warning in &out.warnings {
        eprintln!("dexwm: warning: {}: {warning}", args.frames.display());
    }
    if args.json {
        let doc = serde_json::json!({"out": args.out, "stages": out.stages, "coverage": out.coverage,
            "warnings": out.warnings, "config": config});
        println!("{doc:#}");
        return Ok(());
    }
    println!("{}: {} particles", args.out.display(), out.particles.len());
    for (stage, count) in &out.stages {
        println!("  {stage:<40} {count:>8} points");
    }
    for c in &out.coverage {
        println!(
            "  camera {:<20} {:>8} points, sees {:.0} % of the particles",
            c.camera,
            c.points,
            c.particles_seen * 100.0
        );
    }
    Ok(())
}
