//! Round trips, recovery of killed writers and refusal of bad input.
#![allow(clippy::unwrap_used)]

use dexwm_data::{DataError, DatasetReader, DatasetWriter, Domain, EpisodeInfo, StepRecord, Task};
use std::path::Path;

/// SplitMix64: a fixed-seed source of test values with no dependency.
struct Rng(u64);
impl Rng {
    fn next_f32(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 40) as f32 / (1u64 << 24) as f32 - 0.5
    }
    fn points(&mut self, n: usize) -> Vec<[f32; 3]> {
        (0..n).map(|_| [self.next_f32(), self.next_f32(), self.next_f32()]).collect()
    }
    fn values(&mut self, n: usize) -> Vec<f32> {
        (0..n).map(|_| self.next_f32()).collect()
    }
}

fn info(hand: &str, task: Task, n_hand: usize, n_object: usize, dof: usize) -> EpisodeInfo {
    EpisodeInfo {
        hand: hand.into(),
        task,
        domain: Domain::Sim,
        joint_names: (0..dof).map(|i| format!("joint.{i}")).collect(),
        n_hand,
        n_object,
        object_correspondence: true,
        step_dt: 0.05,
        seed: 7,
        params: serde_json::json!({"box_size": 0.1, "friction": 0.5}),
    }
}

struct Steps {
    hand: Vec<Vec<[f32; 3]>>,
    object: Vec<Vec<[f32; 3]>>,
    q: Vec<Vec<f32>>,
    u: Vec<Vec<f32>>,
    pa: Vec<Vec<[f32; 3]>>,
}

fn random_steps(rng: &mut Rng, info: &EpisodeInfo, steps: usize) -> Steps {
    Steps {
        hand: (0..steps).map(|_| rng.points(info.n_hand)).collect(),
        object: (0..steps).map(|_| rng.points(info.n_object)).collect(),
        q: (0..steps).map(|_| rng.values(info.dof())).collect(),
        u: (0..steps).map(|_| rng.values(info.dof())).collect(),
        pa: (0..steps).map(|_| rng.points(info.n_hand)).collect(),
    }
}

fn write_episode(w: &mut DatasetWriter, info: &EpisodeInfo, s: &Steps) {
    w.begin_episode(info.clone()).unwrap();
    for t in 0..s.hand.len() {
        w.write_step(&StepRecord {
            hand: &s.hand[t],
            object: &s.object[t],
            q: &s.q[t],
            u: &s.u[t],
            particle_action: &s.pa[t],
            object_pose: None,
        })
        .unwrap();
    }
    w.end_episode().unwrap();
}

fn assert_episode(r: &DatasetReader, e: usize, info: &EpisodeInfo, s: &Steps) {
    let ep = r.episode(e).unwrap();
    assert_eq!(&ep.info, info);
    assert_eq!(ep.steps(), s.hand.len());
    for t in 0..ep.steps() {
        // Bit-exact: compare the bit patterns, not values within a tolerance.
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(ep.hand.step(t)), bits(s.hand[t].as_flattened()));
        assert_eq!(bits(ep.object.step(t)), bits(s.object[t].as_flattened()));
        assert_eq!(bits(ep.q.step(t)), bits(&s.q[t]));
        assert_eq!(bits(ep.u.step(t)), bits(&s.u[t]));
        assert_eq!(bits(ep.particle_action.step(t)), bits(s.pa[t].as_flattened()));
    }
}

#[test]
fn episodes_round_trip_bit_exactly_with_random_access() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rt.mcap");
    let mut rng = Rng(1);
    let a = info("leap", Task::Pushing, 50, 100, 16);
    let b = info("ability", Task::Reshaping, 200, 300, 6);
    let (sa, sb) = (random_steps(&mut rng, &a, 12), random_steps(&mut rng, &b, 5));
    let mut w = DatasetWriter::create(&path).unwrap();
    w.attach_hand("leap", "<robot name=\"leap\"/>", "name = \"leap\"").unwrap();
    write_episode(&mut w, &a, &sa);
    write_episode(&mut w, &b, &sb);
    write_episode(&mut w, &a, &sa);
    let report = w.finish().unwrap();
    assert_eq!((report.episodes, report.discarded_steps), (3, 0));

    let r = DatasetReader::open(&path).unwrap();
    assert!(r.recovery().is_none());
    assert_eq!(r.episodes().len(), 3);
    assert_episode(&r, 1, &b, &sb);
    assert_episode(&r, 0, &a, &sa);
    assert_episode(&r, 2, &a, &sa);
    let names: Vec<_> = r.attachments().iter().map(|a| a.name.as_str()).collect();
    assert_eq!(names, ["hands/leap/hand.urdf", "hands/leap/hand.toml"]);

    let mid = r.steps(0, 4..7).unwrap();
    assert_eq!(mid.hand.shape(), [3, 50, 3]);
    assert_eq!(mid.q.step(0), sa.q[4].as_slice());
    assert_eq!(mid.object.points(2).unwrap(), sa.object[6].as_slice());
    assert!(matches!(r.episode(3), Err(DataError::OutOfRange { what: "episode", .. })));
    assert!(matches!(r.steps(0, 10..13), Err(DataError::OutOfRange { what: "step", .. })));
}

fn truncated_copy(src: &Path, dst: &Path, len: usize) {
    let bytes = std::fs::read(src).unwrap();
    std::fs::write(dst, &bytes[..len]).unwrap();
}

#[test]
fn killed_writer_leaves_completed_episodes_readable() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("killed.mcap");
    let mut rng = Rng(2);
    let a = info("xhand", Task::Pushing, 20, 30, 12);
    let (s0, s1, s2) = (random_steps(&mut rng, &a, 6), random_steps(&mut rng, &a, 6), random_steps(&mut rng, &a, 6));
    let mut w = DatasetWriter::create(&path).unwrap();
    write_episode(&mut w, &a, &s0);
    write_episode(&mut w, &a, &s1);
    let after_two = std::fs::metadata(&path).unwrap().len() as usize;
    // A third episode in progress when the process dies: simulate with forget,
    // which skips every destructor, as SIGKILL would.
    w.begin_episode(a.clone()).unwrap();
    for t in 0..3 {
        w.write_step(&StepRecord {
            hand: &s2.hand[t],
            object: &s2.object[t],
            q: &s2.q[t],
            u: &s2.u[t],
            particle_action: &s2.pa[t],
            object_pose: None,
        })
        .unwrap();
    }
    std::mem::forget(w);

    let r = DatasetReader::open(&path).unwrap();
    assert!(r.recovery().unwrap().contains("did not finish"), "{:?}", r.recovery());
    assert_eq!(r.episodes().len(), 2);
    assert_episode(&r, 0, &a, &s0);
    assert_episode(&r, 1, &a, &s1);

    // Cut in the middle of the second episode's data: the first survives.
    let cut = dir.path().join("cut.mcap");
    let full = std::fs::read(&path).unwrap().len();
    assert!(full >= after_two);
    truncated_copy(&path, &cut, after_two - 40);
    let r = DatasetReader::open(&cut).unwrap();
    assert!(r.recovery().unwrap().contains("incomplete"), "{:?}", r.recovery());
    assert_eq!(r.episodes().len(), 1);
    assert_episode(&r, 0, &a, &s0);
}

#[test]
fn finished_file_cut_anywhere_never_panics() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("full.mcap");
    let mut rng = Rng(3);
    let a = info("allegro", Task::Pushing, 8, 8, 16);
    let s = random_steps(&mut rng, &a, 4);
    let mut w = DatasetWriter::create(&path).unwrap();
    write_episode(&mut w, &a, &s);
    write_episode(&mut w, &a, &s);
    w.finish().unwrap();
    let len = std::fs::metadata(&path).unwrap().len() as usize;
    let cut = dir.path().join("cut.mcap");
    let mut recovered = 0;
    for l in (0..len).step_by(37) {
        truncated_copy(&path, &cut, l);
        match DatasetReader::open(&cut) {
            Ok(r) => {
                for e in 0..r.episodes().len() {
                    assert_episode(&r, e, &a, &s);
                }
                recovered += r.episodes().len();
            }
            Err(e) => assert!(e.to_string().contains("cut.mcap"), "error must name the file: {e}"),
        }
    }
    assert!(recovered > 0);
}

#[test]
fn writer_refuses_bad_steps_and_keeps_going() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.mcap");
    let a = info("leap", Task::Pushing, 2, 1, 2);
    let mut w = DatasetWriter::create(&path).unwrap();
    let good = StepRecord {
        hand: &[[0.0; 3]; 2],
        object: &[[0.0; 3]],
        q: &[0.0, 1.0],
        u: &[0.0, 0.0],
        particle_action: &[[0.0; 3]; 2],
        object_pose: None,
    };
    assert!(matches!(w.write_step(&good), Err(DataError::Usage { .. })));
    w.begin_episode(a.clone()).unwrap();
    assert!(matches!(w.begin_episode(a.clone()), Err(DataError::Usage { .. })));

    let err = w.write_step(&StepRecord { hand: &[[0.0; 3]; 3], ..good }).unwrap_err();
    assert!(matches!(err, DataError::WrongCount { what: "hand particles", expected: 6, found: 9, .. }), "{err}");
    assert!(err.to_string().contains("bad.mcap: episode 0 step 0"), "{err}");
    let err = w.write_step(&StepRecord { q: &[0.0, f32::NAN], ..good }).unwrap_err();
    assert!(matches!(err, DataError::NonFinite { what: "q", index: 1, .. }), "{err}");
    let err = w.write_step(&StepRecord { object: &[[0.0, f32::INFINITY, 0.0]], ..good }).unwrap_err();
    assert!(matches!(err, DataError::NonFinite { what: "object particles", index: 1, .. }), "{err}");

    w.write_step(&good).unwrap();
    w.end_episode().unwrap();
    w.finish().unwrap();
    let r = DatasetReader::open(&path).unwrap();
    assert_eq!(r.episode(0).unwrap().steps(), 1);
}

#[test]
fn non_mcap_input_is_refused_with_the_file_name() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("not.mcap");
    std::fs::write(&path, b"ply\nformat ascii 1.0\n").unwrap();
    let err = DatasetReader::open(&path).err().unwrap();
    assert!(err.to_string().contains("not.mcap") && err.to_string().contains("magic"), "{err}");
    let err = DatasetReader::open(dir.path().join("missing.mcap")).err().unwrap();
    assert!(matches!(err, DataError::Io { .. }) && err.to_string().contains("missing.mcap"));
}

#[test]
fn array_sizes_from_a_file_that_cannot_be_held_are_refused_not_aborted() {
    use dexwm_data::StepArray;
    assert!(StepArray::try_zeros(1 << 40, 1 << 40, 3).is_none(), "overflowing size");
    assert!(StepArray::try_zeros(1 << 30, 1 << 30, 3).is_none(), "more memory than there is");
    assert_eq!(StepArray::try_zeros(2, 3, 3).unwrap(), StepArray::zeros(2, 3, 3));
}
