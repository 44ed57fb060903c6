//! Shared inputs of the benchmarks, so Rust and the Python peers time the same work.

use rand::{RngExt, SeedableRng};

/// `n` points uniform in the unit cube, from a fixed seed (the Python peers read the same
/// points from `out/bench/points.f32`, written by the `kin` benchmark).
pub fn cube_points(n: usize, seed: u64) -> Vec<[f32; 3]> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| [rng.random(), rng.random(), rng.random()]).collect()
}

/// `b` random in-limit configurations of `hand`, back to back.
pub fn random_configs(hand: &dexwm_kin::Hand, b: usize, seed: u64) -> Vec<f64> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let rest = hand.rest_q();
    (0..b)
        .flat_map(|_| {
            (0..hand.dof())
                .map(|i| {
                    let (lo, hi) = (hand.lower()[i], hand.upper()[i]);
                    if lo.is_finite() && hi.is_finite() { rng.random_range(lo..=hi) } else { rest[i] }
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

/// The world-model benchmarks' reshaping scene (as `benches/model_vs_torch.py` builds it): a
/// 5.5 × 5.5 × 4 cm clay block (a 12 × 12 × 9 lattice jittered by up to 0.5 mm, 300 points by
/// FPS) and LEAP's 200 reshaping particles at rest, 5 cm behind its centre and 2 mm above it.
pub fn clay_and_hand() -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let axis = |n: usize, lo: f32, hi: f32, i: usize| lo + (hi - lo) * i as f32 / (n - 1) as f32;
    let mut lattice = Vec::with_capacity(12 * 12 * 9);
    for i in 0..12 {
        for j in 0..12 {
            for k in 0..9 {
                let p = [axis(12, -0.0275, 0.0275, i), axis(12, -0.0275, 0.0275, j), axis(9, 0.0, 0.04, k)];
                lattice.push(p.map(|c| c + rng.random_range(-5e-4..5e-4)));
            }
        }
    }
    let object = dexwm_kin::farthest_point_sampling(&lattice, 300, 0).into_iter().map(|i| lattice[i]).collect();
    let hand = dexwm_kin::builtin_hand("leap").expect("built-in hand");
    let mut q = hand.rest_q();
    if let Some(i) = hand.joint_names().iter().position(|n| n == "mount_x") {
        q[i] = -0.05;
    }
    let set = dexwm_kin::ParticleSet::sample(&hand, 200).expect("particles");
    let mut points = hand.particles(&set, &q).expect("in-limit rest pose");
    let low = points.iter().map(|p| p[2]).fold(f32::INFINITY, f32::min);
    for p in &mut points {
        p[2] += 0.042 - low;
    }
    (object, points)
}
