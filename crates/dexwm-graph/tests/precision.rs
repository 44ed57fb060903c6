//! bf16 dense layers ([`Precision::Bf16`]) against the same trained model in f32.
#![allow(clippy::unwrap_used)]

use dexwm_graph::{DpiNet, GraphError, Precision, bf16};
use std::path::Path;

fn trained() -> DpiNet {
    DpiNet::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/reshaping.safetensors")).unwrap()
}

type Points = Vec<[f32; 3]>;

/// The default block's 300 particles on a lattice, a 200-particle slab of "hand" above it, and
/// the slab's step pressing down.
fn scene() -> (Points, Points, Points) {
    let grid = |n: [usize; 3], lo: [f32; 3], size: [f32; 3]| -> Vec<[f32; 3]> {
        let mut v = Vec::new();
        for i in 0..n[0] {
            for j in 0..n[1] {
                for k in 0..n[2] {
                    let f = |a: usize, m: usize, d: usize| lo[d] + size[d] * (a as f32 + 0.5) / m as f32;
                    v.push([f(i, n[0], 0), f(j, n[1], 1), f(k, n[2], 2)]);
                }
            }
        }
        v
    };
    let object = grid([10, 10, 3], [-0.0275, -0.0275, 0.0], [0.055, 0.055, 0.04]);
    let hand = grid([10, 10, 2], [-0.03, -0.03, 0.041], [0.06, 0.06, 0.01]);
    let action = vec![[0.0, 0.0, -2e-3]; hand.len()];
    (object, hand, action)
}

#[test]
fn bf16_rollouts_stay_within_a_percent_of_the_f32_motion() {
    let mut net = trained();
    if !bf16::supported() {
        let e = net.set_precision(Precision::Bf16).unwrap_err();
        assert!(matches!(e, GraphError::Precision(_)) && e.to_string().contains("AVX512_BF16"), "{e}");
        assert_eq!(net.precision(), Precision::F32, "refused: the model stays in f32");
        eprintln!("this CPU has no AVX512_BF16: only the refusal is checked");
        return;
    }
    let (object, hand, action) = scene();
    let steps = 8;
    // The hand keeps pressing: every step the same displacement, from where it got to.
    let actions: Vec<[f32; 3]> = (0..steps).flat_map(|_| action.clone()).collect();
    let want = net.rollout(&object, &hand, &actions, steps).unwrap();
    net.set_precision(Precision::Bf16).unwrap();
    assert_eq!(net.precision(), Precision::Bf16);
    let got = net.rollout(&object, &hand, &actions, steps).unwrap();
    let n = object.len();
    for step in 0..steps {
        let (w, g) = (&want[step * n..(step + 1) * n], &got[step * n..(step + 1) * n]);
        let sq = |a: &[f32; 3], b: &[f32; 3]| (0..3).map(|k| ((a[k] - b[k]) as f64).powi(2)).sum::<f64>();
        let motion: f64 = w.iter().zip(&object).map(|(w, o)| sq(w, o)).sum::<f64>().sqrt();
        let error: f64 = w.iter().zip(g).map(|(w, g)| sq(w, g)).sum::<f64>().sqrt();
        eprintln!(
            "step {}: motion {motion:.3e} m, bf16 - f32 {error:.3e} m ({:.3} %)",
            step + 1,
            100.0 * error / motion
        );
        assert!(motion > 1e-3, "the hand moves the clay (step {step}: {motion})");
        assert!(error < 0.01 * motion, "step {}: bf16 off by {error} against a motion of {motion}", step + 1);
    }
    // Back to f32: the same numbers as before, bit for bit.
    net.set_precision(Precision::F32).unwrap();
    assert_eq!(net, trained());
    assert_eq!(net.rollout(&object, &hand, &actions, steps).unwrap(), want);
}

#[test]
fn precisions_parse_from_their_names_only() {
    assert_eq!("f32".parse::<Precision>().unwrap(), Precision::F32);
    assert_eq!("bf16".parse::<Precision>().unwrap(), Precision::Bf16);
    let e = "fp16".parse::<Precision>().unwrap_err().to_string();
    assert!(e.contains("\"fp16\"") && e.contains("bf16"), "{e}");
    assert_eq!(Precision::Bf16.to_string(), "bf16");
}
