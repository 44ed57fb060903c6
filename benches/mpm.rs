//! Plasticine MPM throughput on the default reshaping block (about 9,000
//! particles, 64³ grid, dt 1e-4, E 5e3, ν 0.2, yield 50), hand clear of the clay.
//! `python benches/mpm_vs_taichi.py` runs this and the same scene in Taichi's CPU backend.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use dexwm_kin::builtin_hand;
use dexwm_sim::{ReshapingConfig, ReshapingSetup};

fn mpm(c: &mut Criterion) {
    let hand = builtin_hand("leap").expect("built-in hand");
    let config = ReshapingConfig { substeps_per_step: 100, ..ReshapingConfig::default() };
    let setup = ReshapingSetup::new(&hand, config.clone()).expect("setup");
    let mut q = hand.rest_q();
    q[hand.q_index("mount_z").expect("mount_z")] = 0.5; // far above the clay
    let mut scene = setup.scene(&q).expect("scene");
    let particles = scene.clay.len();
    // The Taichi peer builds the same block from these numbers.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../out/bench");
    let _ = std::fs::create_dir_all(&dir);
    let lo = scene.clay.x.iter().fold([f32::INFINITY; 3], |a, p| [a[0].min(p.x), a[1].min(p.y), a[2].min(p.z)]);
    let hi = scene.clay.x.iter().fold([f32::NEG_INFINITY; 3], |a, p| [a[0].max(p.x), a[1].max(p.y), a[2].max(p.z)]);
    let spec = serde_json::json!({"particles": particles, "lo": lo, "hi": hi, "material": config.material, "solver": config.solver, "particle_volume": scene.clay.volume});
    let _ = std::fs::write(dir.join("mpm.json"), spec.to_string());
    let mut group = c.benchmark_group("mpm");
    group.throughput(Throughput::Elements((particles * 100) as u64));
    group.sample_size(10);
    group.bench_function("block_100_substeps", |b| b.iter(|| scene.settle(1).expect("substeps")));
    group.finish();
}

/// The plasticity's 3 × 3 SVD against nalgebra's general one (what the MPM used before), on
/// deformation gradients like the clay's: rotations times stretches within ±30 %.
fn svd(c: &mut Criterion) {
    use nalgebra::{Matrix3, Rotation3, Vector3};
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let matrices: Vec<Matrix3<f32>> = (0..1024)
        .map(|_| {
            let axis = |rng: &mut rand_chacha::ChaCha8Rng| Vector3::from_fn(|_, _| rng.random_range(-2.0..2.0f32));
            let stretch = Matrix3::from_diagonal(&Vector3::from_fn(|_, _| rng.random_range(0.7..1.3f32)));
            Rotation3::new(axis(&mut rng)).matrix() * stretch * Rotation3::new(axis(&mut rng)).matrix()
        })
        .collect();
    let mut group = c.benchmark_group("svd3");
    group.throughput(Throughput::Elements(matrices.len() as u64));
    group.bench_function("dexwm", |b| {
        b.iter(|| {
            matrices
                .chunks_exact(dexwm_sim::svd3::LANES)
                .map(|m| dexwm_sim::svd3::svd3_lanes(std::hint::black_box(m.try_into().expect("lanes"))).sigma[0].x)
                .sum::<f32>()
        })
    });
    group.bench_function("nalgebra", |b| {
        b.iter(|| matrices.iter().map(|m| std::hint::black_box(m).svd(true, true).singular_values.x).sum::<f32>())
    });
    group.finish();
}

criterion_group!(benches, mpm, svd);
criterion_main!(benches);
