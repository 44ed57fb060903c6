//! Pushing simulator throughput: physics frames per second for the Shadow hand
//! (the most links) sweeping through a box, on one core.
//! `cargo bench -p dexwm-benches --bench sim`; divide 240 frames by the time per iteration.

use criterion::{Criterion, criterion_group, criterion_main};
use dexwm_kin::builtin_hand;
use dexwm_sim::{PushingConfig, PushingSetup};
use std::hint::black_box;

fn pushing_frames(c: &mut Criterion) {
    let hand = builtin_hand("shadow").expect("built-in hand");
    let setup = PushingSetup::new(&hand, PushingConfig::default()).expect("setup");
    let mut q = hand.rest_q();
    let (ix, iz) = (hand.q_index("mount_x").expect("mount_x"), hand.q_index("mount_z").expect("mount_z"));
    q[ix] = -0.5;
    q[iz] = 0.0;
    let mut scratch = hand.scratch();
    setup.clamp_above_table(&mut q, &mut scratch);
    let mut group = c.benchmark_group("pushing");
    group.throughput(criterion::Throughput::Elements(240));
    group.sample_size(20);
    // 240 frames (1 s) of the hand sweeping 0.3 m through the box's position.
    group.bench_function("shadow_240_frames", |b| {
        b.iter(|| {
            let mut scene = setup.scene(&q, [0.0, 0.0], 0.0).expect("scene");
            for f in 0..240 {
                let mut qf = q.clone();
                qf[ix] = -0.5 + 0.3 * f as f64 / 240.0;
                scene.frame(&qf);
            }
            black_box(scene.box_pose())
        })
    });
    group.finish();
}

criterion_group!(benches, pushing_frames);
criterion_main!(benches);
