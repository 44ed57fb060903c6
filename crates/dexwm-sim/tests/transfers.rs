//! The MPM's particle–grid transfers (APIC with quadratic B-splines) against
//! what they must do whatever their implementation: carry a rigid motion in
//! free space exactly, conserve momentum, and decompose the deformation
//! gradient as nalgebra's SVD does.
#![allow(clippy::unwrap_used)]

use dexwm_sim::mpm::{Clay, Material, Mpm, Solver};
use nalgebra::{Matrix3, Vector3};
use rand::{RngExt, SeedableRng};

mod common;
use common::Nothing;

/// A block in mid-air, far from the walls, with no gravity.
fn floating() -> (Mpm, Clay) {
    let solver = Solver { gravity: 0.0, ..Solver::default() };
    let material = Material::default();
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let clay = Clay::block([0.4, 0.42, 0.45], [0.55, 0.53, 0.56], &solver, &material, 2, &mut rng);
    (Mpm::new(solver, material).unwrap(), clay)
}

fn skew(w: Vector3<f32>) -> Matrix3<f32> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

#[test]
fn a_rigid_motion_in_free_space_is_carried_exactly() {
    let (mut mpm, mut clay) = floating();
    let (v0, omega) = (Vector3::new(0.3, -0.2, 0.1), Vector3::new(1.5, -0.7, 2.0));
    let centre = Vector3::new(0.475, 0.475, 0.505);
    for (x, (v, c)) in clay.x.iter().zip(clay.v.iter_mut().zip(clay.c.iter_mut())) {
        *v = v0 + omega.cross(&(x - centre));
        *c = skew(omega);
    }
    let before = clay.clone();
    mpm.substep(&mut clay, &[Nothing; 0]);
    // An affine velocity field goes to the grid and back unchanged (APIC); the
    // rotation over one substep strains the clay by O(ω² dt²), far below this tolerance.
    let speed = before.v.iter().map(|v| v.norm()).fold(0.0f32, f32::max);
    for p in 0..clay.len() {
        let expect = v0 + omega.cross(&(before.x[p] - centre));
        assert!((clay.v[p] - expect).norm() < 1e-4 * speed, "particle {p}: {} against {expect}", clay.v[p]);
        assert!((clay.c[p] - skew(omega)).norm() < 1e-3 * omega.norm(), "particle {p}: C = {}", clay.c[p]);
        let moved = before.x[p] + clay.v[p] * mpm.solver.dt as f32;
        assert!((clay.x[p] - moved).norm() < 1e-6, "particle {p} moved by x += v dt");
    }
}

#[test]
fn transfers_and_stress_conserve_linear_momentum() {
    let (mut mpm, mut clay) = floating();
    let mut rng = rand::rngs::StdRng::seed_from_u64(8);
    for ((v, c), f) in clay.v.iter_mut().zip(clay.c.iter_mut()).zip(clay.f.iter_mut()) {
        *v = Vector3::from_fn(|_, _| rng.random_range(-0.5..0.5f32));
        *c = Matrix3::from_fn(|_, _| rng.random_range(-3.0..3.0f32));
        *f = Matrix3::identity() + Matrix3::from_fn(|_, _| rng.random_range(-0.05..0.05f32));
    }
    let momentum =
        |clay: &Clay| clay.v.iter().fold(Vector3::<f64>::zeros(), |a, v| a + v.cast::<f64>()) * clay.mass as f64;
    let (start, scale) = (momentum(&clay), clay.len() as f64 * clay.mass as f64 * 0.5);
    let v0 = clay.v.clone();
    for _ in 0..5 {
        mpm.substep(&mut clay, &[Nothing; 0]);
    }
    let end = momentum(&clay);
    // Internal forces sum to zero and the transfers conserve Σ m v: only rounding is left.
    assert!((end - start).norm() < 1e-5 * scale, "momentum {start} became {end}");
    // The random velocities were not simply kept: the transfers smooth a field that is not
    // affine, so the conservation above is not that of an untouched clay.
    let changed = clay.v.iter().zip(&v0).map(|(v, w)| (v - w).norm()).sum::<f32>() / clay.len() as f32;
    eprintln!("mean velocity change {changed}");
    assert!(changed > 0.05, "mean velocity change {changed} (random speeds up to 0.87)");
}

#[test]
fn the_plasticity_svd_matches_nalgebra_on_deformed_clay() {
    // Deformation gradients from a pressed block, not synthetic ones.
    let (mut mpm, mut clay) = floating();
    for (x, c) in clay.x.iter().zip(clay.c.iter_mut()) {
        *c = Matrix3::from_diagonal(&Vector3::new(30.0, -20.0, -25.0)) * (x.z - 0.5);
    }
    for _ in 0..20 {
        mpm.substep(&mut clay, &[Nothing; 0]);
    }
    for f in &clay.f {
        let (u, sigma, v) = dexwm_sim::svd3::svd3(f);
        let mut reference: Vec<f32> = f.svd(false, false).singular_values.iter().copied().collect();
        reference.sort_by(|a, b| b.total_cmp(a));
        assert!((u * Matrix3::from_diagonal(&sigma) * v.transpose() - f).norm() < 1e-5, "{f}");
        assert!((0..3).all(|k| (sigma[k].abs() - reference[k]).abs() < 1e-5), "{sigma} against {reference:?}");
    }
}
