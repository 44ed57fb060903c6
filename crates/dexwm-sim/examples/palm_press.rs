//! Presses a clay block with the palm, lifts the hand and reports the shape.
//! `cargo run --release -p dexwm-sim --example palm_press [hand]`

use dexwm_kin::builtin_hand;
use dexwm_sim::{ReshapingConfig, ReshapingSetup};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let name = std::env::args().nth(1).unwrap_or_else(|| "leap".into());
    let hand = builtin_hand(&name)?;
    let setup = ReshapingSetup::new(&hand, ReshapingConfig::default())?;
    let iz = hand.q_index("mount_z").ok_or("no mount_z")?;
    let ix = hand.q_index("mount_x").ok_or("no mount_x")?;
    let mut q = hand.rest_q();
    // Palm centre over the clay: the palm is about 5 cm behind the wrist... place the wrist 4 cm back.
    q[ix] = -0.04;
    // Lowest hand point 1 cm above the clay top.
    let set = dexwm_kin::ParticleSet::sample(&hand, 1000)?;
    let low = hand.particles(&set, &q)?.iter().map(|p| p[2]).fold(f32::INFINITY, f32::min) as f64;
    q[iz] += 0.05 - low;
    let mut scene = setup.scene(&q)?;
    println!("{name}: {} clay particles", scene.clay.len());
    let height =
        |s: &dexwm_sim::ReshapingScene<'_>| s.clay_world().iter().map(|p| p[2]).fold(f32::NEG_INFINITY, f32::max);
    let t = Instant::now();
    scene.settle(4)?;
    println!("settled: top at {:.4} m ({:.2} s)", height(&scene), t.elapsed().as_secs_f64());
    let t = Instant::now();
    for s in 1..=8 {
        let mut next = scene.q().to_vec();
        next[iz] -= 0.0035;
        scene.step_to(&next)?;
        println!("press {s}: top {:.4} m", height(&scene));
    }
    for _ in 0..6 {
        let mut next = scene.q().to_vec();
        next[iz] += 0.01;
        scene.step_to(&next)?;
    }
    scene.settle(4)?;
    let secs = t.elapsed().as_secs_f64();
    let subs = 18 * setup.config().substeps_per_step;
    println!(
        "after lifting: top {:.4} m; {:.1} ms per substep, {:.2} M particle-substeps/s",
        height(&scene),
        secs * 1e3 / subs as f64,
        (scene.clay.len() * subs) as f64 / secs / 1e6
    );
    Ok(())
}
