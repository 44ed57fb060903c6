//! Physics sanity, determinism and coverage of the pushing simulator.
#![allow(clippy::unwrap_used)]

use dexwm_data::{DatasetReader, DatasetWriter};
use dexwm_kin::{BUILTIN_HANDS, Hand, MeshResolver, builtin_hand};
use dexwm_sim::{PushSampler, PushingConfig, PushingSetup, collect_pushing, pushing_episode};
use std::sync::atomic::AtomicBool;

fn setup(name: &str) -> PushingSetup {
    PushingSetup::new(&builtin_hand(name).unwrap(), PushingConfig::default()).unwrap()
}

/// The rest pose with the wrist at (x, y, z) and the given yaw.
fn q_at(hand: &Hand, x: f64, y: f64, z: f64, yaw: f64) -> Vec<f64> {
    let mut q = hand.rest_q();
    for (name, v) in [("mount_x", x), ("mount_y", y), ("mount_z", z), ("mount_yaw", yaw)] {
        q[hand.q_index(name).unwrap()] = v;
    }
    q
}

fn dist(a: &[f32; 7], b: &[f32; 7]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn a_resting_box_stays_at_rest() {
    let s = setup("leap");
    let q = q_at(s.hand(), 1.0, 0.0, 0.3, 0.0);
    let mut scene = s.scene(&q, [0.0, 0.0], 0.3).unwrap();
    for _ in 0..24 {
        scene.frame(&q);
    }
    let start = scene.box_pose();
    for _ in 0..2400 {
        scene.frame(&q); // 10 s at 240 Hz
    }
    let drift = dist(&start, &scene.box_pose());
    assert!(drift < 1e-4, "box drifted {drift} m in 10 s");
}

#[test]
fn a_sweeping_hand_pushes_the_box_and_never_through_the_table() {
    let s = setup("allegro");
    let hand = s.hand();
    // Fingers along +x; start well behind the box and sweep 0.3 m forward, low over the table.
    let mut q = q_at(hand, -0.35, 0.0, 0.0, 0.0);
    let mut scratch = hand.scratch();
    s.clamp_above_table(&mut q, &mut scratch);
    let mut scene = s.scene(&q, [0.0, 0.0], 0.0).unwrap();
    let start = scene.box_pose();
    let ix = hand.q_index("mount_x").unwrap();
    let mut lowest = f32::INFINITY;
    for t in 1..=30 {
        let mut next = q.clone();
        next[ix] = -0.35 + 0.01 * t as f64;
        scene.step_to(&next);
        lowest = lowest.min(scene.box_lowest_z());
    }
    let end = scene.box_pose();
    assert!(end[0] - start[0] > 0.02, "box moved only {} m along the push", end[0] - start[0]);
    assert!(lowest > -1e-3, "box went {lowest} m into the table");
}

/// Yaw of a `[x, y, z, qx, qy, qz, qw]` pose of a box standing upright.
fn yaw_of(pose: &[f32; 7]) -> f32 {
    2.0 * pose[5].atan2(pose[6])
}

#[test]
fn a_push_at_a_corner_turns_the_box_and_one_through_its_centre_does_not() {
    let s = setup("leap");
    let hand = s.hand();
    let (ix, iy) = (hand.q_index("mount_x").unwrap(), hand.q_index("mount_y").unwrap());
    let mut turns = Vec::new();
    // Fingers along +x, the fingertips' row (about 12 cm wide) centred on the box or
    // shifted sideways until it overlaps the box's 10 cm face by about a centimetre.
    for side in [0.0, 0.1] {
        let mut q = q_at(hand, -0.2, side, 0.0, 0.0);
        s.clamp_above_table(&mut q, &mut hand.scratch());
        let x = hand.particles(&s.hand_particles, &q).unwrap();
        q[ix] -= x.iter().map(|p| p[0] as f64).fold(f64::NEG_INFINITY, f64::max) + 0.06;
        let mut scene = s.scene(&q, [0.0, 0.0], 0.0).unwrap();
        for _ in 0..10 {
            q[ix] += 0.01;
            scene.step_to(&q);
        }
        let end = scene.box_pose();
        assert!(end[0] > 0.03, "the box moved only {} m along the push", end[0]);
        assert!((q[iy] - side).abs() < 1e-12);
        turns.push(yaw_of(&end));
    }
    println!("box yaw after 10 cm pushes: centred {:.4} rad, at the corner {:.4} rad", turns[0], turns[1]);
    assert!(turns[0].abs() < 0.02, "a centred push turned the box {} rad", turns[0]);
    // The contact is on the +y side: the box turns clockwise about the pusher.
    assert!(turns[1] < -0.2, "a push at the corner turned the box only {} rad", turns[1]);
}

#[test]
fn a_still_hand_creates_no_momentum() {
    let s = setup("xhand");
    let hand = s.hand();
    // Hand held still with its front 2 mm behind the box face (the box spans x in ±0.05).
    let mut q = q_at(hand, 0.0, 0.0, 0.0, 0.0);
    let mut scratch = hand.scratch();
    s.clamp_above_table(&mut q, &mut scratch);
    let dense = dexwm_kin::ParticleSet::sample(hand, 2000).unwrap();
    let front = hand.particles(&dense, &q).unwrap().iter().map(|p| p[0]).fold(f32::NEG_INFINITY, f32::max) as f64;
    q[hand.q_index("mount_x").unwrap()] = -0.05 - 0.002 - front;
    let mut scene = s.scene(&q, [0.0, 0.0], 0.0).unwrap();
    for _ in 0..48 {
        scene.frame(&q);
    }
    let start = scene.box_pose();
    for _ in 0..480 {
        scene.frame(&q);
    }
    let (v, w) = scene.box_speed();
    assert!(v < 1e-3 && w < 1e-2, "box gained speed {v} m/s, {w} rad/s from a still hand");
    assert!(dist(&start, &scene.box_pose()) < 5e-4);
}

#[test]
fn random_episodes_are_deterministic_and_keep_the_box_above_the_table() {
    let s = setup("leap");
    let sampler = PushSampler::default();
    let a = pushing_episode(&s, &sampler, 7, 3).unwrap();
    let b = pushing_episode(&s, &sampler, 7, 3).unwrap();
    assert_eq!(a, b, "same seed and episode must give the same trajectory");
    let c = pushing_episode(&s, &sampler, 7, 4).unwrap();
    assert_ne!(a.object, c.object);
    assert_eq!(a.hand.len(), sampler.steps + 1);
    assert_eq!(a.info.params["episode"]["index"], 3);
    let mut moved = 0;
    for e in 0..8 {
        let ep = pushing_episode(&s, &sampler, 11, e).unwrap();
        for obj in &ep.object {
            assert!(obj.iter().all(|p| p[2] > -1e-3), "episode {e}: object below the table");
        }
        for q in &ep.q {
            let hand_low =
                s.hand().particles(&s.hand_particles, &q.iter().map(|&v| v as f64).collect::<Vec<_>>()).unwrap();
            assert!(hand_low.iter().all(|p| p[2] > -2e-3), "episode {e}: hand below the table");
        }
        let (p0, p1) = (ep.object_pose[0], *ep.object_pose.last().unwrap());
        if dist(&p0, &p1) > 0.005 {
            moved += 1;
        }
    }
    assert!(moved >= 2, "only {moved} of 8 random episodes moved the box");
}

#[test]
fn one_thread_and_two_threads_write_identical_files() {
    let dir = tempfile::tempdir().unwrap();
    let s = setup("ability");
    let sampler = PushSampler { steps: 6, ..PushSampler::default() };
    let mut files = Vec::new();
    for threads in [1, 2] {
        let path = dir.path().join(format!("t{threads}.mcap"));
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let mut w = DatasetWriter::create(&path).unwrap();
        let stop = AtomicBool::new(false);
        let report = pool.install(|| collect_pushing(&s, &sampler, 5, 0..5, &mut w, &stop, &|_| {})).unwrap();
        assert_eq!(report.episodes, 5);
        w.finish().unwrap();
        files.push(std::fs::read(&path).unwrap());
    }
    assert_eq!(files[0], files[1], "the file depends on the thread count");
    let r = DatasetReader::open(dir.path().join("t1.mcap")).unwrap();
    let ep = r.episode(4).unwrap();
    assert_eq!(ep.hand.shape(), [7, 50, 3]);
    assert_eq!(ep.object.shape(), [7, 100, 3]);
    assert_eq!(ep.object_pose.as_ref().unwrap().shape(), [7, 1, 7]);
    // The recorded particle action is the hand's displacement to the next state.
    for t in 0..6 {
        for (i, d) in ep.particle_action.step(t).iter().enumerate() {
            assert!((ep.hand.step(t)[i] + d - ep.hand.step(t + 1)[i]).abs() < 1e-5);
        }
    }
}

#[test]
fn every_builtin_hand_and_a_vendor_urdf_collect() {
    let sampler = PushSampler { steps: 3, ..PushSampler::default() };
    let mut hands: Vec<Hand> = BUILTIN_HANDS.iter().map(|n| builtin_hand(n).unwrap()).collect();
    let vendor =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/hands/leap_hand/leap_hand_right.urdf");
    if vendor.is_file() {
        hands.push(Hand::from_files(&vendor, None, &MeshResolver::default()).unwrap());
    } else {
        eprintln!("vendor URDF skipped: ../shared/hands is absent");
    }
    for hand in hands {
        let s = PushingSetup::new(&hand, PushingConfig::default()).unwrap();
        let ep = pushing_episode(&s, &sampler, 0, 0).unwrap_or_else(|e| panic!("{}: {e}", hand.name()));
        assert_eq!(ep.hand.len(), 4, "{}", hand.name());
        assert!(ep.object.iter().flatten().flatten().all(|v| v.is_finite()));
    }
}

#[test]
fn bad_configs_are_refused_by_name() {
    let hand = builtin_hand("leap").unwrap();
    let e = PushingSetup::new(&hand, PushingConfig { dt: 0.1, ..PushingConfig::default() }).err().unwrap().to_string();
    assert!(e.contains("pushing.dt") && e.contains("too coarse"), "{e}");
    let e = PushingSetup::new(&hand, PushingConfig { box_size: [0.1, -1.0, 0.1], ..PushingConfig::default() })
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("pushing.box_size[1]"), "{e}");
    let s = PushingSetup::new(&hand, PushingConfig::default()).unwrap();
    let e = pushing_episode(&s, &PushSampler { curl: 2.0, ..PushSampler::default() }, 0, 0).unwrap_err().to_string();
    assert!(e.contains("sampler.curl"), "{e}");
}
