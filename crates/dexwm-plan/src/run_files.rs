//! The files of a closed-loop run, one layout for every front end (`dexwm
//! plan`, `dexwm_py.deploy`): the trajectory as a dataset (one episode per
//! skill, the hand and the target attached), the target and the final object
//! as PLY, figures of the start, end and target, and the summary.

use crate::error::{PlanError, Result};
use crate::figures::{Layer, draw_height_maps, draw_views};
use dexwm_data::{Cloud, DatasetWriter, PlyEncoding, StepArray, write_ply};
use dexwm_kin::Hand;
use dexwm_sim::EpisodeData;
use serde::Serialize;
use std::path::Path;

/// What a run leaves behind.
#[derive(Debug, Clone, Copy)]
pub struct RunFiles<'a> {
    /// The hand (attached to the trajectory: its URDF and spec).
    pub hand: &'a Hand,
    /// The target particles.
    pub target: &'a [[f32; 3]],
    /// The object as observed at the start.
    pub start: &'a [[f32; 3]],
    /// The object as observed at the end.
    pub end: &'a [[f32; 3]],
    /// One episode per skill carried out.
    pub episodes: &'a [EpisodeData],
}

/// The file names `write_run` writes, for a terminal line.
pub const RUN_FILES: &str = "trajectory.mcap (Foxglove), final.ply, final.png (height maps and side views: start, end, \
                             target), final_particles.png (green target, light start, dark end), summary.json";

/// Writes `files` and `summary` into the folder `out` (created if missing):
/// `trajectory.mcap`, `target.ply`, `final.ply`, `final.png`,
/// `final_particles.png` and `summary.json`.
pub fn write_run(out: &Path, files: &RunFiles<'_>, summary: &impl Serialize) -> Result<()> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| PlanError::Io { path, source }
    };
    std::fs::create_dir_all(out).map_err(io(out))?;
    let RunFiles { hand, target, start, end, episodes } = *files;
    let mut writer = DatasetWriter::create(out.join("trajectory.mcap"))?;
    writer.attach_hand(hand.name(), hand.urdf_text(), &hand.spec().to_toml())?;
    let target_ply = out.join("target.ply");
    write_ply(&target_ply, &Cloud::from_points(target.to_vec()), PlyEncoding::BinaryLittleEndian)?;
    let target_bytes = std::fs::read(&target_ply).map_err(io(&target_ply))?;
    writer.attach("target.ply", "application/x-ply", &target_bytes)?;
    for e in episodes {
        e.write(&mut writer)?;
    }
    writer.finish()?;
    write_ply(out.join("final.ply"), &Cloud::from_points(end.to_vec()), PlyEncoding::BinaryLittleEndian)?;
    // Height maps of the start, the end and the target; the particles themselves in a second figure.
    draw_height_maps(&out.join("final.png"), 1500, &[start, end, target])?;
    let one = |p: &[[f32; 3]]| StepArray::from_vec(1, p.len(), 3, p.iter().flatten().copied().collect());
    if let (Some(tgt), Some(st), Some(en)) = (one(target), one(start), one(end)) {
        let layers = [
            Layer { points: &tgt, early: [120, 200, 120], late: [120, 200, 120], radius: 4 },
            Layer { points: &st, early: [200, 210, 230], late: [200, 210, 230], radius: 2 },
            Layer { points: &en, early: [10, 50, 140], late: [10, 50, 140], radius: 2 },
        ];
        draw_views(&out.join("final_particles.png"), 1200, &layers)?;
    }
    let summary_path = out.join("summary.json");
    let json = serde_json::to_string_pretty(summary)
        .map_err(|e| PlanError::Output { path: summary_path.clone(), reason: e.to_string() })?;
    std::fs::write(&summary_path, json).map_err(io(&summary_path))?;
    Ok(())
}
