//! Does a skill shape the clay the same when carried out slower? Carries out
//! the same random skills (the sampler's defaults) with the same joint targets
//! under several caps on the hand's speed (`max_hand_speed`: a model step whose
//! hand would be faster runs more MPM substeps; `none`: 50 substeps, the
//! skill's own speed) and compares each final clay with the previous cap's and
//! the slowest's: CD + EMD of the 300 tracked particles (the same-shape floor
//! of independent samplings is 0.0115) and their mean displacement; also the
//! simulated substeps and the time they took.
//!
//! `cargo run --release -p dexwm-plan --example skill_speed -- [--yield-stress Y] [skills] [caps…]`
//! (default: the default clay, 8 skills per hand, caps none 1 0.5 0.25 m/s).

use dexwm_kin::builtin_hand;
use dexwm_plan::Distances;
use dexwm_sim::{ReshapeSampler, ReshapingConfig, ReshapingSetup};
use rand::SeedableRng;
use std::time::Instant;

/// Simulated time the clay settles before and after the skill (s).
const SETTLE: f64 = 0.02;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut material = dexwm_sim::mpm::Material::default();
    if let Some(i) = args.iter().position(|a| a == "--yield-stress") {
        material.yield_stress = args.get(i + 1).ok_or("--yield-stress needs a value")?.parse()?;
        args.drain(i..i + 2);
    }
    let skills: usize = args.first().map(|a| a.parse()).transpose()?.unwrap_or(8);
    let caps: Vec<Option<f64>> = if args.len() > 1 {
        args[1..].iter().map(|a| if a == "none" { Ok(None) } else { a.parse().map(Some) }).collect::<Result<_, _>>()?
    } else {
        vec![None, Some(1.0), Some(0.5), Some(0.25)]
    };
    let label = |c: &Option<f64>| c.map_or("none".to_string(), |v| format!("{v}"));
    let sampler = ReshapeSampler::default();
    println!("clay: {material:?}; settling {SETTLE} s before and after each skill");
    println!(
        "hand    skill         uncapped m/s  cap m/s  vs previous  vs slowest  shift mm  moved mm  substeps  sim s"
    );
    for name in ["ability", "xhand"] {
        let hand = builtin_hand(name)?;
        let clay = ReshapingConfig { material: material.clone(), max_hand_speed: None, ..ReshapingConfig::default() };
        let base = ReshapingSetup::new(&hand, clay.clone())?;
        let setups: Vec<ReshapingSetup> = caps
            .iter()
            .map(|&max_hand_speed| ReshapingSetup::new(&hand, ReshapingConfig { max_hand_speed, ..clay.clone() }))
            .collect::<Result<_, _>>()?;
        let settle = (SETTLE / (clay.solver.dt * clay.substeps_per_step as f64)).round() as usize;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (mut worst_previous, mut worst_slowest) = (vec![0.0f64; caps.len()], vec![0.0f64; caps.len()]);
        let (mut secs, mut substeps) = (vec![0.0f64; caps.len()], vec![0u64; caps.len()]);
        for _ in 0..skills {
            let plan = sampler.plan(&base, &mut rng)?;
            let uncapped = dexwm_sim::peak_speed(&base, &plan.q0, &plan.targets)?;
            let mut ends = Vec::with_capacity(caps.len());
            let mut rows = Vec::with_capacity(caps.len());
            for (k, setup) in setups.iter().enumerate() {
                let t = Instant::now();
                let mut scene = setup.scene(&plan.q0)?;
                scene.settle(settle)?;
                let start = scene.object_particles();
                let before = scene.substeps();
                for target in &plan.targets {
                    scene.step_to(target)?;
                }
                let skill_substeps = scene.substeps() - before;
                scene.settle(settle)?;
                let end = scene.object_particles();
                let s = t.elapsed().as_secs_f64();
                secs[k] += s;
                substeps[k] += skill_substeps;
                let moved = start.iter().zip(&end).map(|(a, b)| dist(a, b)).fold(0.0, f64::max);
                rows.push((moved, skill_substeps, s));
                ends.push(end);
            }
            let slowest = ends.last().ok_or("no caps")?;
            for (k, end) in ends.iter().enumerate() {
                let previous = if k == 0 { end } else { &ends[k - 1] };
                let dp = Distances::between(end, previous)?.total;
                let ds = Distances::between(end, slowest)?.total;
                let shift = slowest.iter().zip(end).map(|(a, b)| dist(a, b)).sum::<f64>() / end.len() as f64;
                worst_previous[k] = worst_previous[k].max(dp);
                worst_slowest[k] = worst_slowest[k].max(ds);
                let (moved, n, s) = rows[k];
                println!(
                    "{name:7} {:13} {uncapped:12.2}  {:>7}  {dp:11.4}  {ds:10.4}  {:8.2}  {:8.1}  {n:8}  {s:5.1}",
                    format!("{:?}", plan.params.skill),
                    label(&caps[k]),
                    shift * 1e3,
                    moved * 1e3,
                );
            }
        }
        for (k, cap) in caps.iter().enumerate() {
            println!(
                "{name}: cap {}: worst CD+EMD against the previous cap {:.4}, against the slowest {:.4}; \
                 {:.0} substeps and {:.2} s per skill",
                label(cap),
                worst_previous[k],
                worst_slowest[k],
                substeps[k] as f64 / skills as f64,
                secs[k] / skills as f64
            );
        }
    }
    Ok(())
}

fn dist(a: &[f32; 3], b: &[f32; 3]) -> f64 {
    a.iter().zip(b).map(|(x, y)| ((x - y) as f64).powi(2)).sum::<f64>().sqrt()
}
