//! The table under the clay: Coulomb's law on a slip table, and a glued table that holds the clay.
#![allow(clippy::unwrap_used)]

use dexwm_sim::mpm::{Clay, Floor, Material, Mpm, Solver};
use nalgebra::Vector3;
use rand::SeedableRng;

mod common;
use common::Nothing;

fn mean_velocity(clay: &Clay) -> Vector3<f32> {
    clay.v.iter().fold(Vector3::zeros(), |a, v| a + v) / clay.len() as f32
}

/// A 6 cm block (in the default 0.3 m scene) settled on the table, then set sliding along x at
/// `speed` (unit-cube lengths per second); returns the clay after `substeps` more substeps and its
/// velocity just after the kick.
fn slide(solver: &Solver, speed: f32, substeps: usize) -> (Clay, Clay) {
    let material = Material::default();
    let floor = solver.bound as f64 * solver.dx();
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    let mut clay = Clay::block([0.45, 0.45, floor], [0.55, 0.55, floor + 0.06], solver, &material, 2, &mut rng);
    let mut mpm = Mpm::new(solver.clone(), material).unwrap();
    let nothing: [Nothing; 0] = [];
    for _ in 0..300 {
        mpm.substep(&mut clay, &nothing);
    }
    for v in clay.v.iter_mut() {
        v.x += speed;
    }
    let kicked = clay.clone();
    for _ in 0..substeps {
        mpm.substep(&mut clay, &nothing);
    }
    (kicked, clay)
}

#[test]
fn a_block_set_sliding_on_a_slip_table_slows_at_the_coulomb_rate() {
    let solver = Solver { floor: Floor::Slip, ..Solver::default() };
    let substeps = 400;
    let (kicked, clay) = slide(&solver, 5.0, substeps); // 1.5 m/s in the default 0.3 m scene
    let lost = (mean_velocity(&kicked).x - mean_velocity(&clay).x) as f64;
    // Coulomb: the block loses mu * g * t of its speed while it slides.
    let coulomb = solver.floor_friction * solver.gravity * substeps as f64 * solver.dt;
    eprintln!("speed lost in {substeps} substeps: {lost:.3}, Coulomb: {coulomb:.3}");
    assert!(
        (lost - coulomb).abs() < 0.25 * coulomb,
        "speed lost {lost:.3}, Coulomb friction takes {coulomb:.3} (unit-cube lengths per second)"
    );
}

#[test]
fn a_glued_table_holds_the_bottom_of_a_block_set_sliding() {
    let solver = Solver::default();
    assert_eq!(solver.floor, Floor::Glued, "the default table is glued");
    let dx = solver.dx() as f32;
    let floor = solver.bound as f32 * dx;
    let (kicked, clay) = slide(&solver, 5.0, 400);
    let bottom: Vec<usize> = (0..kicked.len()).filter(|&i| kicked.x[i].z < floor + 0.5 * dx).collect();
    let top: Vec<usize> = (0..kicked.len()).filter(|&i| kicked.x[i].z > floor + 0.05).collect();
    assert!(bottom.len() > 100 && top.len() > 100, "{} bottom and {} top particles", bottom.len(), top.len());
    let moved = |set: &[usize]| set.iter().map(|&i| clay.x[i].x - kicked.x[i].x).sum::<f32>() / set.len() as f32;
    let lifted = bottom.iter().map(|&i| clay.x[i].z - kicked.x[i].z).fold(f32::MIN, f32::max);
    let (bottom_moved, top_moved) = (moved(&bottom), moved(&top));
    eprintln!(
        "in 40 ms the bottom moved {:.2} mm, the top {:.2} mm, the bottom rose at most {:.2} mm",
        bottom_moved * 300.0,
        top_moved * 300.0,
        lifted * 300.0
    );
    // Sliding freely for 40 ms would carry the block 0.2 units (6 cm), a slip table about 5 cm;
    // the glued bottom (held by its lower nodes, free at the next layer up) creeps under 5 % of
    // that and does not rise, while the block above it shears on.
    let free = 5.0 * 400.0 * solver.dt as f32;
    assert!(bottom_moved.abs() < 0.05 * free, "bottom moved {bottom_moved} units, free sliding {free}");
    assert!(lifted < 0.25 * dx, "bottom rose {lifted} units");
    assert!(top_moved > 2.0 * bottom_moved.abs() && top_moved > 0.0, "top moved {top_moved}, bottom {bottom_moved}");
}
