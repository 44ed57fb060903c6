//! `dexwm inspect` and `dexwm export`.

use crate::error::CliError;
use dexwm_data::{Cloud, DatasetReader, PlyEncoding, write_ply};
use std::collections::BTreeMap;
use std::path::Path;

/// Which particles `export` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Which {
    /// Object particles.
    Object,
    /// Hand particles.
    Hand,
    /// Both, with a `group` property (0 object, 1 hand).
    Both,
}

pub fn inspect(file: &Path, json: bool) -> Result<(), CliError> {
    let r = DatasetReader::open(file)?;
    if json {
        let episodes: Vec<_> = r
            .episodes()
            .iter()
            .map(|e| {
                serde_json::json!({
                    "episode": e.index,
                    "steps": e.steps(),
                    "start_time_ns": e.span.start_ns,
                    "end_time_ns": e.span.end_ns(),
                    "info": e.info,
                })
            })
            .collect();
        let attachments: Vec<_> = r.attachments().iter().map(|a| &a.name).collect();
        let doc = serde_json::json!({
            "file": file,
            "recovery": r.recovery(),
            "episodes": episodes,
            "attachments": attachments,
        });
        println!("{doc:#}");
        return Ok(());
    }
    println!("{}: {} episodes", file.display(), r.episodes().len());
    if let Some(why) = r.recovery() {
        println!("recovered: {why}");
    }
    // One row per (hand, task, domain) run.
    #[derive(Default)]
    struct Run {
        episodes: usize,
        steps: usize,
        n_hand: usize,
        n_object: usize,
        dof: usize,
    }
    let mut runs: BTreeMap<(&str, &str, &str), Run> = BTreeMap::new();
    for e in r.episodes() {
        let run = runs.entry((&e.info.hand, e.info.task.as_str(), e.info.domain.as_str())).or_default();
        run.episodes += 1;
        run.steps += e.steps();
        (run.n_hand, run.n_object, run.dof) = (e.info.n_hand, e.info.n_object, e.info.dof());
    }
    println!(
        "\n{:<18} {:<10} {:<6} {:>8} {:>8} {:>7} {:>7} {:>4}",
        "hand", "task", "domain", "episodes", "steps", "n_hand", "n_obj", "dof"
    );
    for ((hand, task, domain), run) in &runs {
        println!(
            "{hand:<18} {task:<10} {domain:<6} {:>8} {:>8} {:>7} {:>7} {:>4}",
            run.episodes, run.steps, run.n_hand, run.n_object, run.dof
        );
    }
    println!(
        "\n{:>7}  {:<18} {:<10} {:<6} {:>6}  {:>12}  {:>5}  correspondence",
        "episode", "hand", "task", "domain", "steps", "time (s)", "seed"
    );
    for e in r.episodes() {
        let (t0, t1) = (e.span.start_ns as f64 * 1e-9, e.span.end_ns() as f64 * 1e-9);
        println!(
            "{:>7}  {:<18} {:<10} {:<6} {:>6}  {:>5.2}-{:<6.2}  {:>5}  {}",
            e.index,
            e.info.hand,
            e.info.task,
            e.info.domain,
            e.steps(),
            t0,
            t1,
            e.info.seed,
            e.info.object_correspondence
        );
    }
    if !r.attachments().is_empty() {
        println!("\nattachments:");
        for a in r.attachments() {
            println!("  {} ({}, {} bytes)", a.name, a.media_type, a.data.len());
        }
    }
    Ok(())
}

/// Resolves a possibly negative step index against `steps`.
pub fn resolve_step(step: i64, steps: usize) -> Result<usize, CliError> {
    let resolved = if step < 0 { steps as i64 + step } else { step };
    usize::try_from(resolved)
        .ok()
        .filter(|&s| s < steps)
        .ok_or_else(|| CliError::Usage(format!("step {step} is out of range for an episode of {steps} steps")))
}

pub fn export(file: &Path, episode: usize, step: i64, which: Which, ascii: bool, out: &Path) -> Result<(), CliError> {
    let r = DatasetReader::open(file)?;
    let steps = r.episodes().get(episode).map_or(0, |e| e.steps());
    if episode >= r.episodes().len() {
        return Err(CliError::Usage(format!(
            "{}: no episode {episode} (there are {})",
            file.display(),
            r.episodes().len()
        )));
    }
    let t = resolve_step(step, steps)?;
    let state = r.steps(episode, t..t + 1)?;
    let object = state.object.points(0).unwrap_or_default();
    let hand = state.hand.points(0).unwrap_or_default();
    let cloud = match which {
        Which::Object => Cloud::from_points(object.to_vec()),
        Which::Hand => Cloud::from_points(hand.to_vec()),
        Which::Both => {
            let group = object.iter().map(|_| 0.0).chain(hand.iter().map(|_| 1.0)).collect();
            Cloud { points: [object, hand].concat(), properties: vec![("group".into(), group)] }
        }
    };
    let encoding = if ascii { PlyEncoding::Ascii } else { PlyEncoding::BinaryLittleEndian };
    write_ply(out, &cloud, encoding)?;
    eprintln!("wrote {} points of episode {episode} step {t} to {}", cloud.points.len(), out.display());
    Ok(())
}
