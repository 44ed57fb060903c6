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
