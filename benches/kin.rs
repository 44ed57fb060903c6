//! Forward kinematics, batched particles and FPS.
//! `python benches/kin_vs_peers.py` runs this and times pinocchio and fpsample on the same inputs.

use criterion::{Criterion, criterion_group, criterion_main};
use dexwm_benches::{cube_points, random_configs};
use dexwm_kin::{ParticleSet, builtin_hand, farthest_point_sampling};
use std::hint::black_box;

fn fk(c: &mut Criterion) {
    let hand = builtin_hand("shadow").expect("built-in hand");
    let qs = random_configs(&hand, 64, 1);
    let dof = hand.dof();
    let mut scratch = hand.scratch();
    let mut i = 0;
    c.bench_function("fk_shadow_24dof", |b| {
        b.iter(|| {
            i = (i + 1) % 64;
            let poses = hand.fk_into(black_box(&qs[i * dof..(i + 1) * dof]), &mut scratch);
            black_box(poses[poses.len() - 1].translation.x)
        })
    });
}

fn particles_batch(c: &mut Criterion) {
    let hand = builtin_hand("shadow").expect("built-in hand");
    let set = ParticleSet::sample(&hand, 200).expect("particles");
    let qs = random_configs(&hand, 500, 2);
    let mut out = vec![[0.0f32; 3]; 500 * 200];
    c.bench_function("particles_batch_500x200_shadow", |b| {
        b.iter(|| hand.particles_batch(&set, black_box(&qs), &mut out).expect("batch"))
    });
}

fn fps(c: &mut Criterion) {
    let points = cube_points(10_000, 3);
    // The Python peer reads the same points.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../out/bench");
    if std::fs::create_dir_all(&dir).is_ok() {
        let bytes: Vec<u8> = points.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
        let _ = std::fs::write(dir.join("points.f32"), bytes);
    }
    c.bench_function("fps_300_of_10000", |b| b.iter(|| farthest_point_sampling(black_box(&points), 300, 0)));
}

criterion_group!(benches, fk, particles_batch, fps);
criterion_main!(benches);
