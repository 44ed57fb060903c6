//! Writes a synthetic dataset of the paper's reshaping size (200 hand and
//! 300 object particles, 16 joints) and reads it back, timing both.
//!
//! `cargo run --release -p dexwm-data --example dataset_throughput -- out/synthetic.mcap [episodes] [steps]`

use dexwm_data::{DatasetReader, DatasetWriter, Domain, EpisodeInfo, StepRecord, Task};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args.next().unwrap_or_else(|| "out/synthetic.mcap".into());
    let episodes: usize = args.next().map_or(Ok(20), |s| s.parse())?;
    let steps: usize = args.next().map_or(Ok(40), |s| s.parse())?;
    if let Some(dir) = std::path::Path::new(&path).parent() {
        std::fs::create_dir_all(dir)?;
    }
    let (n_hand, n_object, dof) = (200, 300, 16);
    let info = EpisodeInfo {
        hand: "synthetic".into(),
        task: Task::Reshaping,
        domain: Domain::Sim,
        joint_names: (0..dof).map(|i| format!("joint_{i}")).collect(),
        n_hand,
        n_object,
        object_correspondence: true,
        step_dt: 0.1,
        seed: 0,
        params: serde_json::json!({"generator": "dataset_throughput example: a rotating ring"}),
    };
    let start = Instant::now();
    let mut w = DatasetWriter::create(&path)?;
    for e in 0..episodes {
        w.begin_episode(EpisodeInfo { seed: e as u64, ..info.clone() })?;
        for t in 0..steps {
            let phase = (e * steps + t) as f32 * 0.05;
            let ring = |n: usize, r: f32, z: f32| -> Vec<[f32; 3]> {
                (0..n)
                    .map(|i| i as f32 / n as f32 * std::f32::consts::TAU + phase)
                    .map(|a| [r * a.cos(), r * a.sin(), z])
                    .collect()
            };
            let hand = ring(n_hand, 0.06, 0.05);
            let object = ring(n_object, 0.04, 0.01);
            let q: Vec<f32> = (0..dof).map(|j| (phase + j as f32).sin()).collect();
            let u = vec![0.01; dof];
            let pa = vec![[0.0, 0.0, -0.001]; n_hand];
            w.write_step(&StepRecord {
                hand: &hand,
                object: &object,
                q: &q,
                u: &u,
                particle_action: &pa,
                object_pose: None,
            })?;
        }
        w.end_episode()?;
    }
    w.finish()?;
    let write_s = start.elapsed().as_secs_f64();
    let bytes = std::fs::metadata(&path)?.len() as f64;

    let start = Instant::now();
    let r = DatasetReader::open(&path)?;
    let mut checksum = 0.0f64;
    for e in 0..r.episodes().len() {
        checksum += r.episode(e)?.object.as_slice().iter().map(|&v| v as f64).sum::<f64>();
    }
    let read_s = start.elapsed().as_secs_f64();
    let total = (episodes * steps) as f64;
    println!("{path}: {episodes} episodes x {steps} steps, {:.1} MB", bytes / 1e6);
    println!("write: {:.3} s, {:.0} steps/s", write_s, total / write_s);
    println!("read:  {:.3} s, {:.0} steps/s (checksum {checksum:.3})", read_s, total / read_s);
    Ok(())
}
