//! The vendor URDFs in ../shared/hands load with their meshes, and the
//! built-in hands reproduce their kinematics and shape.
#![allow(clippy::unwrap_used)]

use dexwm_kin::{GeometrySource, Hand, KinematicModel, MeshResolver, ParticleSet, builtin_hand};
use nalgebra::Isometry3;
use rand::{RngExt, SeedableRng};
use std::collections::HashMap;
use std::path::PathBuf;

fn shared() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/hands");
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipped: ../shared/hands is absent (vendor URDFs are reference material, not shipped)");
        None
    }
}

const VENDOR: &[&str] = &[
    "ability_hand/ability_hand_right.urdf",
    "ability_hand/psyonic_official/ability_hand_right_large_no_fsr.urdf",
    "allegro_hand/allegro_hand_right.urdf",
    "xhand/xhand_right.urdf",
    "leap_hand/leap_hand_right.urdf",
    "shadow_hand/shadow_hand_right.urdf",
    "shadow_hand_no_forearm/shadow_hand_right_no_forearm.urdf",
];

#[test]
fn every_vendor_urdf_loads_with_meshes_and_computes_fk() {
    let Some(root) = shared() else { return };
    for rel in VENDOR {
        let hand =
            Hand::from_files(root.join(rel), None, &MeshResolver::default()).unwrap_or_else(|e| panic!("{rel}: {e}"));
        let meshes = hand
            .model()
            .links()
            .iter()
            .flat_map(|l| &l.shapes)
            .filter(|s| matches!(s.kind, dexwm_kin::ShapeKind::Mesh(_)))
            .count();
        let q = hand.rest_q();
        let poses = hand.link_poses(&q).unwrap();
        assert!(poses.iter().all(|p| p.translation.vector.iter().all(|v| v.is_finite())), "{rel}");
        let set = ParticleSet::sample(&hand, 200).unwrap();
        println!(
            "{rel}: {} links, {} joints, dof {}, {meshes} meshes, {} particles",
            hand.model().links().len(),
            hand.model().joints().len(),
            hand.dof(),
            set.len()
        );
    }
}

/// A built-in hand, the vendor file it reproduces, and the fingertip frames to compare (ours, theirs).
struct Pair {
    builtin: &'static str,
    vendor: &'static str,
    tips: &'static [(&'static str, &'static str)],
}

const PAIRS: &[Pair] = &[
    Pair {
        builtin: "ability",
        vendor: "ability_hand/psyonic_official/ability_hand_right_large_no_fsr.urdf",
        tips: &[
            ("index_tip", "index_anchor"),
            ("middle_tip", "middle_anchor"),
            ("ring_tip", "ring_anchor"),
            ("pinky_tip", "pinky_anchor"),
            ("thumb_tip", "thumb_anchor"),
        ],
    },
    Pair {
        builtin: "allegro",
        vendor: "allegro_hand/allegro_hand_right.urdf",
        tips: &[
            ("index_tip", "link_3.0_tip"),
            ("middle_tip", "link_7.0_tip"),
            ("ring_tip", "link_11.0_tip"),
            ("thumb_tip", "link_15.0_tip"),
        ],
    },
    Pair {
        builtin: "xhand",
        vendor: "xhand/xhand_right.urdf",
        tips: &[
            ("thumb_tip", "right_hand_thumb_rota_tip"),
            ("index_tip", "right_hand_index_rota_tip"),
            ("mid_tip", "right_hand_mid_tip"),
            ("ring_tip", "right_hand_ring_tip"),
            ("pinky_tip", "right_hand_pinky_tip"),
        ],
    },
    Pair {
        builtin: "leap",
        vendor: "leap_hand/leap_hand_right.urdf",
        tips: &[
            ("index_tip", "index_tip_head"),
            ("middle_tip", "middle_tip_head"),
            ("ring_tip", "ring_tip_head"),
            ("thumb_tip", "thumb_tip_head"),
        ],
    },
    Pair {
        builtin: "shadow",
        vendor: "shadow_hand/shadow_hand_right.urdf",
        tips: &[("fftip", "fftip"), ("mftip", "mftip"), ("rftip", "rftip"), ("lftip", "lftip"), ("thtip", "thtip")],
    },
    Pair {
        builtin: "shadow-noforearm",
        vendor: "shadow_hand_no_forearm/shadow_hand_right_no_forearm.urdf",
        tips: &[("fftip", "fftip"), ("mftip", "mftip"), ("rftip", "rftip"), ("lftip", "lftip"), ("thtip", "thtip")],
    },
];

/// Link world poses of a bare model (root at the identity) for joint values by name.
fn poses(model: &KinematicModel, values: &HashMap<String, f64>) -> Vec<Isometry3<f64>> {
    let independent: Vec<f64> = model
        .independent_joints()
        .iter()
        .map(|&k| values.get(&model.joints()[k].name).copied().unwrap_or(0.0))
        .collect();
    let mut per_joint = vec![0.0; model.joints().len()];
    model.joint_values(&independent, &mut per_joint);
    let mut out = vec![Isometry3::identity(); model.links().len()];
    model.link_poses(&Isometry3::identity(), &per_joint, &mut out);
    out
}

/// Mean nearest distance from each point of `a` to `b`.
fn one_way(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    a.iter()
        .map(|p| {
            b.iter()
                .map(|q| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)) as f64)
                .fold(f64::INFINITY, f64::min)
                .sqrt()
        })
        .sum::<f64>()
        / a.len() as f64
}

#[test]
fn builtin_hands_match_vendor_kinematics_and_shape() {
    let Some(root) = shared() else { return };
    let mut worst_all = 0.0f64;
    for pair in PAIRS {
        let ours = builtin_hand(pair.builtin).unwrap();
        let visual = MeshResolver { source: GeometrySource::Visual, ..Default::default() };
        let theirs = Hand::from_files(root.join(pair.vendor), None, &visual).unwrap();
        let (om, tm) = (ours.model(), theirs.model());
        // Random in-limit configurations over the vendor's independent joints (both files share the names).
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
        let mut worst = 0.0f64;
        for _ in 0..1000 {
            let mut values = HashMap::new();
            for &k in tm.independent_joints() {
                let j = &tm.joints()[k];
                let ok = om.joint_index(&j.name).map(|i| &om.joints()[i]).expect("joint names are shared");
                let (lo, hi) = (j.lower.max(ok.lower), j.upper.min(ok.upper));
                values.insert(
                    j.name.clone(),
                    if lo.is_finite() && hi.is_finite() { rng.random_range(lo..=hi) } else { 0.0 },
                );
            }
            let (po, pt) = (poses(om, &values), poses(tm, &values));
            for (a, b) in pair.tips {
                let pa = po[om.link_index(a).unwrap()].translation.vector;
                let pb =
                    pt[tm.link_index(b).unwrap_or_else(|| panic!("{}: no link {b}", pair.vendor))].translation.vector;
                worst = worst.max((pa - pb).norm());
            }
        }
        // Shape at the zero pose: each hand's 2000 particles against the other's dense
        // surface (12000 samples), Chamfer as the authors define it (sum of both mean distances).
        // The vendor side uses the visual meshes.
        let cloud = |h: &Hand, n: usize| -> (Vec<[f32; 3]>, Vec<String>) {
            let mut spec = h.spec().clone();
            spec.particles.surface_samples = 3 * n;
            let h = &Hand::new(h.model().clone(), String::new(), spec, "dense".into()).unwrap();
            let set = ParticleSet::sample(h, n).unwrap();
            // Zero clamped into the limits (Allegro's thumb starts at 0.263 rad).
            let rest: HashMap<String, f64> =
                h.model().joints().iter().map(|j| (j.name.clone(), j.clamp(0.0))).collect();
            let p = poses(h.model(), &rest);
            let mut out = vec![[0.0; 3]; set.len()];
            set.place(&p, &mut out);
            let names = set.links().iter().map(|&l| h.model().links()[l].name.clone()).collect();
            (out, names)
        };
        let (co, ct) = (cloud(&ours, 2000), cloud(&theirs, 2000));
        let (do_, dt) = (cloud(&ours, 12000), cloud(&theirs, 12000));
        let (ab, ba) = (one_way(&co.0, &dt.0), one_way(&ct.0, &do_.0));
        // For diagnosis and for hands/measure.py: every cloud as `x y z link` lines.
        if let Ok(dir) = std::env::var("DEXWM_DUMP_DIR") {
            for (tag, (c, names)) in [("ours", &co), ("vendor", &ct), ("ours_dense", &do_), ("vendor_dense", &dt)] {
                let text: String =
                    c.iter().zip(names).map(|(p, l)| format!("{} {} {} {l}\n", p[0], p[1], p[2])).collect();
                std::fs::write(format!("{dir}/{}_{tag}.xyz", pair.builtin), text).unwrap();
            }
        }
        println!(
            "{:>17}: worst fingertip error {:.3} mm over 1000 configurations; zero-pose Chamfer {:.2} mm = {:.2} ours->vendor + {:.2} vendor->ours",
            pair.builtin,
            worst * 1e3,
            (ab + ba) * 1e3,
            ab * 1e3,
            ba * 1e3
        );
        worst_all = worst_all.max(worst);
        assert!((ab + ba) < 5e-3, "{}: zero-pose Chamfer {:.2} mm", pair.builtin, (ab + ba) * 1e3);
    }
    // Measured 0.02 to 0.13 mm: a few times that catches a moved joint.
    assert!(worst_all < 5e-4, "worst fingertip error {:.3} mm", worst_all * 1e3);
}
