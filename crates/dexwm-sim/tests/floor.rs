//! The table under the clay against Coulomb's law.
#![allow(clippy::unwrap_used)]

use dexwm_sim::mpm::{Clay, Collider, Material, Mpm, Solver};
use nalgebra::Vector3;
use rand::SeedableRng;

/// No hand: only the table acts on the clay.
struct Nothing;

impl Collider for Nothing {
    fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        None
    }
    fn query(&self, _: Vector3<f32>, _: f32) -> Option<(f32, Vector3<f32>, Vector3<f32>)> {
        None
    }
    fn friction(&self) -> f32 {
        0.0
    }
}

fn mean_velocity(clay: &Clay) -> Vector3<f32> {
    clay.v.iter().fold(Vector3::zeros(), |a, v| a + v) / clay.len() as f32
}

#[test]
fn a_block_set_sliding_on_the_table_slows_at_the_coulomb_rate() {
    let (solver, material) = (Solver::default(), Material::default());
    let floor = solver.bound as f64 * solver.dx();
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    let mut clay = Clay::block([0.45, 0.45, floor], [0.55, 0.55, floor + 0.06], &solver, &material, 2, &mut rng);
    let mut mpm = Mpm::new(solver.clone(), material).unwrap();
    let nothing: [Nothing; 0] = [];
    for _ in 0..300 {
        mpm.substep(&mut clay, &nothing);
    }
    let speed = 5.0; // unit-cube lengths per second: 1.5 m/s in the default 0.3 m scene
    for v in clay.v.iter_mut() {
        v.x += speed;
    }
    let before = mean_velocity(&clay).x;
    let substeps = 400;
    for _ in 0..substeps {
        mpm.substep(&mut clay, &nothing);
    }
    let lost = (before - mean_velocity(&clay).x) as f64;
    // Coulomb: the block loses mu * g * t of its speed while it slides.
    let coulomb = solver.floor_friction * solver.gravity * substeps as f64 * solver.dt;
    eprintln!("speed lost in {substeps} substeps: {lost:.3}, Coulomb: {coulomb:.3}");
    assert!(
        (lost - coulomb).abs() < 0.25 * coulomb,
        "speed lost {lost:.3}, Coulomb friction takes {coulomb:.3} (unit-cube lengths per second)"
    );
}
