//! Radius graphs against brute force, and properties of the DPI-Net forward pass.
#![allow(clippy::unwrap_used)]

use dexwm_graph::{DpiConfig, DpiNet, Edges, GraphError, GraphScratch, radius_graph};
use rand::{RngExt, SeedableRng};

fn scene(seed: u64, no: usize, nh: usize) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut pick = |n: usize, lo: [f32; 3], size: [f32; 3]| -> Vec<[f32; 3]> {
        (0..n)
            .map(|_| {
                [
                    lo[0] + rng.random::<f32>() * size[0],
                    lo[1] + rng.random::<f32>() * size[1],
                    lo[2] + rng.random::<f32>() * size[2],
                ]
            })
            .collect()
    };
    (pick(no, [-0.025, -0.025, 0.0], [0.05, 0.05, 0.04]), pick(nh, [-0.06, -0.04, 0.042], [0.12, 0.08, 0.02]))
}

#[test]
fn radius_graph_matches_brute_force() {
    let (o, h) = scene(1, 300, 200);
    let pts: Vec<[f32; 3]> = o.iter().chain(&h).copied().collect();
    let is_hand: Vec<bool> = (0..pts.len()).map(|i| i >= o.len()).collect();
    let mut edges = Edges::default();
    radius_graph(&pts, &is_hand, 0.025, 0.04, None, &mut GraphScratch::default(), &mut edges);
    let mut brute = Vec::new();
    for s in 0..pts.len() {
        for t in 0..pts.len() {
            let d2: f32 = (0..3).map(|k| (pts[s][k] - pts[t][k]).powi(2)).sum();
            let r: f32 = if is_hand[s] == is_hand[t] { 0.025 } else { 0.04 };
            if s != t && d2 < r * r {
                brute.push((s as u32, t as u32, r));
            }
        }
    }
    let ours: Vec<(u32, u32, f32)> =
        (0..edges.len()).map(|k| (edges.source[k], edges.target[k], edges.radius[k])).collect();
    assert_eq!(ours, brute);
    assert!(ours.iter().any(|&(s, t, _)| !is_hand[s as usize] && is_hand[t as usize]), "object→hand edges exist");
    // A cap keeps each target's nearest sources of its own group, and every edge between the groups.
    radius_graph(&pts, &is_hand, 0.025, 0.04, Some(5), &mut GraphScratch::default(), &mut edges);
    let capped: Vec<(u32, u32, f32)> =
        (0..edges.len()).map(|k| (edges.source[k], edges.target[k], edges.radius[k])).collect();
    let cross = |e: &&(u32, u32, f32)| is_hand[e.0 as usize] != is_hand[e.1 as usize];
    assert_eq!(capped.iter().filter(cross).collect::<Vec<_>>(), brute.iter().filter(cross).collect::<Vec<_>>());
    let d2 = |s: u32, t: u32| -> f32 { (0..3).map(|k| (pts[s as usize][k] - pts[t as usize][k]).powi(2)).sum() };
    for t in 0..pts.len() as u32 {
        let same = |e: &&(u32, u32, f32)| e.1 == t && !cross(e);
        let mut all: Vec<f32> = brute.iter().filter(same).map(|e| d2(e.0, t)).collect();
        let mut kept: Vec<f32> = capped.iter().filter(same).map(|e| d2(e.0, t)).collect();
        all.sort_by(f32::total_cmp);
        kept.sort_by(f32::total_cmp);
        assert_eq!(kept, all[..all.len().min(5)], "target {t}: its five nearest of its group");
    }
}

#[test]
fn hand_moves_by_its_action_and_the_model_is_translation_invariant() {
    let net = DpiNet::random(DpiConfig::reshaping(), 3);
    let (o, h) = scene(2, 120, 80);
    let a: Vec<[f32; 3]> = (0..h.len()).map(|i| [0.001 * (i % 3) as f32, 0.0, -0.002]).collect();
    let next = net.step(&o, &h, &a).unwrap();
    assert_eq!(next.len(), o.len());
    let shift = [0.5f32, -0.25, 0.125];
    let mv = |v: &[[f32; 3]]| v.iter().map(|p| [p[0] + shift[0], p[1] + shift[1], p[2] + shift[2]]).collect::<Vec<_>>();
    let moved = net.step(&mv(&o), &mv(&h), &a).unwrap();
    for (p, q) in next.iter().zip(&moved) {
        for k in 0..3 {
            // Same prediction up to the shift (and f32 rounding of the inputs).
            assert!((p[k] + shift[k] - q[k]).abs() < 1e-3 * (1.0 + p[k].abs()), "{p:?} vs {q:?}");
        }
    }
}

#[test]
fn batched_rollouts_equal_single_rollouts() {
    let net = DpiNet::random(DpiConfig::pushing(), 4);
    let (o, h) = scene(3, 60, 40);
    let steps = 3;
    let actions: Vec<[f32; 3]> =
        (0..5 * steps * h.len()).map(|i| [0.0005 * ((i % 7) as f32 - 3.0), 0.0, -0.0005]).collect();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let batch = pool.install(|| net.rollout_batch(&o, &h, &actions, steps).unwrap());
    for b in 0..5 {
        let a = &actions[b * steps * h.len()..(b + 1) * steps * h.len()];
        let single = net.rollout(&o, &h, a, steps).unwrap();
        assert_eq!(&batch[b * steps * o.len()..(b + 1) * steps * o.len()], single.as_slice(), "rollout {b}");
    }
    // Rollouts share the start's object-edge work; the first step equals an unshared step.
    for b in 0..5 {
        let a = &actions[b * steps * h.len()..(b * steps + 1) * h.len()];
        assert_eq!(net.step(&o, &h, a).unwrap(), &batch[b * steps * o.len()..(b * steps + 1) * o.len()], "{b}");
    }
    let cache = net.object_cache(&o);
    let all: Vec<[f32; 3]> = o.iter().chain(&h).copied().collect();
    let is_hand: Vec<bool> = (0..all.len()).map(|i| i >= o.len()).collect();
    let mut edges = Edges::default();
    let config = &net.config;
    radius_graph(
        &all,
        &is_hand,
        config.radius_inner,
        config.radius_outer,
        None,
        &mut GraphScratch::default(),
        &mut edges,
    );
    let set = |e: &Edges| {
        let mut v: Vec<(u32, u32)> = e.source.iter().copied().zip(e.target.iter().copied()).collect();
        v.sort_unstable();
        v
    };
    let object_only = |e: &Edges| {
        set(e).into_iter().filter(|&(s, t)| !is_hand[s as usize] && !is_hand[t as usize]).collect::<Vec<_>>()
    };
    assert_eq!(set(cache.edges()), object_only(&edges));
    assert!(!cache.edges().is_empty() && cache.edges().len() < edges.len());
    // Shared by a caller: the same rollout; for other object particles: refused.
    let a = &actions[..steps * h.len()];
    let mut out = vec![[0.0; 3]; steps * o.len()];
    let mut ws = dexwm_graph::Workspace::default();
    net.rollout_in(&o, &h, a, steps, Some(&cache), &mut ws, &mut out).unwrap();
    assert_eq!(out, net.rollout(&o, &h, a, steps).unwrap());
    let moved: Vec<[f32; 3]> = o.iter().map(|p| [p[0] + 1e-3, p[1], p[2]]).collect();
    assert!(net.rollout_in(&moved, &h, a, steps, Some(&cache), &mut ws, &mut out).is_err());
    // A neighbour cap leaves the object's edges independent of the hand: the cache still holds.
    let capped = DpiNet::random(DpiConfig { max_neighbors: Some(8), ..DpiConfig::pushing() }, 4);
    capped.rollout_in(&o, &h, a, steps, Some(&capped.object_cache(&o)), &mut ws, &mut out).unwrap();
    assert_eq!(out, capped.rollout(&o, &h, a, steps).unwrap());
    let e = net.rollout_batch(&o, &h, &actions[1..], steps).unwrap_err();
    assert!(matches!(e, GraphError::Input(_)), "{e}");
    let mut late = actions[..steps * h.len()].to_vec();
    late[2 * h.len() + 1][0] = f32::INFINITY;
    assert!(
        net.rollout(&o, &h, &late, steps).unwrap_err().to_string().contains("not finite"),
        "a bad action at any step is refused"
    );
    let mut bad = h.clone();
    bad[3][1] = f32::NAN;
    assert!(net.step(&o, &bad, &vec![[0.0; 3]; h.len()]).unwrap_err().to_string().contains("hand particle 3"));
}

#[test]
fn a_rollout_hook_sees_each_step_and_its_changes_carry_on() {
    let net = DpiNet::random(DpiConfig::default(), 6);
    let (o, h) = scene(5, 50, 30);
    let steps = 4;
    let actions: Vec<[f32; 3]> =
        (0..steps * h.len()).map(|i| [0.0004 * ((i % 5) as f32 - 2.0), 0.0003, -0.0006]).collect();
    let mut ws = dexwm_graph::Workspace::default();
    let plain = net.rollout(&o, &h, &actions, steps).unwrap();
    // A hook that changes nothing: the plain rollout bit for bit; it is called once a step,
    // with the step's start (the previous prediction, the hand moved by the earlier actions).
    let mut out = vec![[0.0; 3]; steps * o.len()];
    let mut seen = Vec::new();
    net.rollout_in_with(&o, &h, &actions, steps, None, &mut ws, &mut out, |obj, hand, _| {
        seen.push((obj.to_vec(), hand.to_vec()))
    })
    .unwrap();
    assert_eq!(out, plain);
    assert_eq!(seen.len(), steps);
    for (t, (obj, hand)) in seen.iter().enumerate() {
        let want_obj = if t == 0 { o.clone() } else { plain[(t - 1) * o.len()..t * o.len()].to_vec() };
        assert_eq!(obj, &want_obj, "step {t}");
        for (i, p) in hand.iter().enumerate() {
            let moved: f32 = (0..t).map(|s| actions[s * h.len() + i][2]).sum();
            assert!((p[2] - h[i][2] - moved).abs() < 1e-6, "step {t}, hand particle {i}");
        }
    }
    // A hook that holds every particle: the next step starts from what it left.
    net.rollout_in_with(&o, &h, &actions, steps, None, &mut ws, &mut out, |obj, _, next| next.copy_from_slice(obj))
        .unwrap();
    assert!(out.chunks_exact(o.len()).all(|step| step == o.as_slice()));
    // Its inputs are checked as an unhooked rollout's.
    let e = net.rollout_in_with(&o, &h, &actions[1..], steps, None, &mut ws, &mut out, |_, _, _| {}).unwrap_err();
    assert!(matches!(e, GraphError::Input(_)), "{e}");
}

#[test]
fn multiply_adds_count_the_dense_layers() {
    let net = DpiNet::random(DpiConfig::reshaping(), 5);
    // 300 + 200 nodes and 10k edges: dominated by the per-edge 150×150 products (3 of them).
    let macs = net.multiply_adds(300, 200, 10_000);
    assert!(macs > 3 * 10_000 * 150 * 150 && macs < 4 * 10_000 * 150 * 150, "{macs}");
    // By hand: node encoder 500·(7·150 + 2·150²), edge encoder's split first layer
    // 2·500·7·150 + 10k·4·150 and 2·10k·150², the edge-code and node-code parts of the
    // propagators 10k·150² + 500·150², three node updates and two pairs of effect
    // products 7·500·150², the head 300·(2·150² + 150·3).
    let h2 = 150 * 150;
    let by_hand = 500 * (7 * 150 + 2 * h2)
        + 2 * 500 * 7 * 150
        + 10_000 * 4 * 150
        + 2 * 10_000 * h2
        + 10_000 * h2
        + 500 * h2
        + 7 * 500 * h2
        + 300 * (2 * h2 + 150 * 3);
    assert_eq!(macs, by_hand as u64);
}

#[test]
fn weight_files_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let e = DpiNet::load(dir.path().join("none.safetensors")).unwrap_err();
    assert!(matches!(e, GraphError::Io { .. }));
    std::fs::write(dir.path().join("junk.safetensors"), b"12345678").unwrap();
    let e = DpiNet::load(dir.path().join("junk.safetensors")).unwrap_err().to_string();
    assert!(e.contains("junk.safetensors") && e.contains("not a safetensors file"), "{e}");
}

#[test]
fn save_and_load_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let net = DpiNet::random(DpiConfig { hidden: 24, ..DpiConfig::pushing() }, 9);
    let path = dir.path().join("m.safetensors");
    net.save(&path).unwrap();
    assert_eq!(DpiNet::load(&path).unwrap(), net);
}

/// Every instruction-set level the host supports gives the scalar path's
/// edges and its step (the kernels vectorise across features, not across
/// the sums, so the results are the same to the bit up to faer's matmul).
#[test]
fn every_supported_simd_level_agrees_with_the_scalar_path() {
    use dexwm_graph::simd::{Level, with_level};
    let levels = Level::supported();
    eprintln!("levels on this host: {levels:?}");
    assert_eq!(levels[0], Level::Scalar);
    let (o, h) = scene(4, 300, 200);
    let pts: Vec<[f32; 3]> = o.iter().chain(&h).copied().collect();
    let is_hand: Vec<bool> = (0..pts.len()).map(|i| i >= o.len()).collect();
    let edges_at = |level: Level| {
        with_level(level, || {
            let mut edges = Edges::default();
            radius_graph(&pts, &is_hand, 0.025, 0.04, None, &mut GraphScratch::default(), &mut edges);
            (edges.source, edges.target, edges.radius)
        })
    };
    let net = DpiNet::random(DpiConfig::reshaping(), 5);
    let a: Vec<[f32; 3]> = (0..h.len()).map(|i| [0.002 * (i % 5) as f32 - 0.004, 0.001, -0.003]).collect();
    let step_at = |level: Level| with_level(level, || net.step(&o, &h, &a).unwrap());
    let (edges, step) = (edges_at(Level::Scalar), step_at(Level::Scalar));
    assert!(edges.0.len() > 10_000, "a dense graph: {} edges", edges.0.len());
    for &level in &levels[1..] {
        assert_eq!(edges_at(level), edges, "{level:?}: edges differ from the scalar path's");
        let worst = step_at(level)
            .iter()
            .zip(&step)
            .flat_map(|(p, q)| (0..3).map(move |k| (p[k] - q[k]).abs()))
            .fold(0.0f32, f32::max);
        assert!(worst <= 1e-6, "{level:?}: the step differs from the scalar path's by {worst} m");
    }
}

/// With `rigid_planar` every step moves the object as one body upright on the
/// table (pairwise distances and heights above the lowest particle kept), and
/// it is the best such motion: no nearby turn fits the unprojected step better.
#[test]
fn rigid_planar_steps_are_the_best_fitting_planar_rigid_motion() {
    let (o, h) = scene(3, 100, 50);
    let free =
        DpiNet::random(DpiConfig { hidden: 16, length_scale: 100.0, rigid_planar: false, ..DpiConfig::pushing() }, 5);
    let rigid =
        DpiNet::random(DpiConfig { hidden: 16, length_scale: 100.0, rigid_planar: true, ..DpiConfig::pushing() }, 5);
    let action: Vec<[f32; 3]> = (0..h.len()).map(|i| [0.004, -0.002 + 1e-4 * i as f32, -0.001]).collect();
    let raw = free.step(&o, &h, &action).unwrap();
    let out = rigid.step(&o, &h, &action).unwrap();
    let moved = raw.iter().zip(&o).map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f32>()).sum::<f32>();
    assert!(moved > 1e-8, "the unprojected step moves the object ({moved})");
    for i in (0..o.len()).step_by(7) {
        for j in (0..o.len()).step_by(11) {
            let d = |p: &[[f32; 3]]| (0..3).map(|k| (p[i][k] - p[j][k]).powi(2)).sum::<f32>().sqrt();
            assert!((d(&out) - d(&o)).abs() < 1e-5, "distance {i}-{j}: {} vs {}", d(&out), d(&o));
        }
        let dz = out[i][2] - o[i][2];
        assert!((dz - (out[0][2] - o[0][2])).abs() < 1e-6, "one vertical move for all particles");
    }
    // The projection's turn against turns 0.01 rad to either side (each with its best shift,
    // which moves the centroid onto the prediction's).
    let centroid = |p: &[[f32; 3]]| [0, 1].map(|k| p.iter().map(|q| q[k]).sum::<f32>() / p.len() as f32);
    let (c, m) = (centroid(&o), centroid(&raw));
    let sse = |turn: f32| {
        let (s, co) = turn.sin_cos();
        o.iter()
            .zip(&raw)
            .map(|(p, q)| {
                let (x, y) = (p[0] - c[0], p[1] - c[1]);
                (m[0] + co * x - s * y - q[0]).powi(2) + (m[1] + s * x + co * y - q[1]).powi(2)
            })
            .sum::<f32>()
    };
    let m_out = centroid(&out);
    let turn = ((out[0][1] - m_out[1]).atan2(out[0][0] - m_out[0])) - ((o[0][1] - c[1]).atan2(o[0][0] - c[0]));
    for delta in [-0.01f32, 0.01] {
        assert!(sse(turn) <= sse(turn + delta), "turn {turn} is no least-squares fit");
    }
    // A rollout of the rigid model stays rigid over many steps.
    let actions: Vec<[f32; 3]> = (0..5).flat_map(|_| action.iter().copied()).collect();
    let roll = rigid.rollout(&o, &h, &actions, 5).unwrap();
    let last = &roll[4 * o.len()..];
    let d = |p: &[[f32; 3]], i: usize, j: usize| (0..3).map(|k| (p[i][k] - p[j][k]).powi(2)).sum::<f32>().sqrt();
    assert!((d(last, 0, 99) - d(&o, 0, 99)).abs() < 1e-5);
}
