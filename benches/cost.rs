//! Exact EMD of 300-point clouds, cold and warm-started from the previous
//! MPC iteration's assignment (the same candidate's prediction moved by
//! ~0.5 mm), and Chamfer. The scipy peer runs in `cost_vs_scipy.py`.
//!
//!     cargo bench -p dexwm-benches --bench cost

use criterion::{Criterion, criterion_group, criterion_main};
use dexwm_plan::{chamfer, emd};
use rand::{RngExt, SeedableRng};
use std::hint::black_box;

fn cloud(rng: &mut impl rand::Rng, n: usize) -> Vec<[f32; 3]> {
    (0..n).map(|_| [rng.random::<f32>() * 0.05, rng.random::<f32>() * 0.05, rng.random::<f32>() * 0.04]).collect()
}

fn bench(c: &mut Criterion) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let target = cloud(&mut rng, 300);
    let previous = cloud(&mut rng, 300);
    let current: Vec<[f32; 3]> = previous.iter().map(|p| p.map(|v| v + (rng.random::<f32>() - 0.5) * 0.001)).collect();
    let (_, warm) = emd(&previous, &target, None).expect("finite clouds");
    let (cold_cost, _) = emd(&current, &target, None).expect("finite clouds");
    let (warm_cost, _) = emd(&current, &target, Some(&warm)).expect("finite clouds");
    assert!((cold_cost - warm_cost).abs() <= 1e-6 * cold_cost, "warm start must reach the same optimum");
    let mut g = c.benchmark_group("emd_300");
    g.bench_function("cold", |b| b.iter(|| emd(black_box(&current), black_box(&target), None)));
    g.bench_function("warm_from_previous_iteration", |b| {
        b.iter(|| emd(black_box(&current), black_box(&target), Some(black_box(&warm))))
    });
    g.finish();
    c.bench_function("chamfer_300", |b| b.iter(|| chamfer(black_box(&current), black_box(&target))));
    // Larger clouds (perception): where the grid index takes over from all pairs.
    for n in [1000, 3000] {
        let (a, b) = (cloud(&mut rng, n), cloud(&mut rng, n));
        c.bench_function(&format!("chamfer_{n}"), |bench| bench.iter(|| chamfer(black_box(&a), black_box(&b))));
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
