//! The training kernels (`dexwm_graph::train`): one forward pass with its
//! activations kept and its backward pass, over a batch of eight reshaping
//! scenes as one graph, at widths 64 and 150, on the default thread pool
//! (one thread per core). `benches/train_vs_torch.py` times whole optimiser
//! steps of `dexwm_py.train` against the PyTorch path.
//!
//!     cargo bench -p dexwm-benches --bench train
//!
//! Each scene is the model benchmark's clay block with the LEAP Hand's 200
//! particles moved over its centre (2 mm above it), every scene shifted by a
//! little so that the eight differ.

use dexwm_graph::train::{self, StepInputs, TrainGraph, Weights};
use dexwm_graph::{DpiConfig, DpiNet, Edges, GraphScratch, NODE_INPUTS, radius_graph};
use std::time::Instant;

/// The fastest of ten runs (after one to warm the buffers): on a shared
/// machine the minimum is the figure least disturbed by other work.
fn time<F: FnMut()>(mut f: F) -> f64 {
    f();
    (0..10)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

struct Batch {
    node_in: Vec<f32>,
    positions: Vec<f32>,
    edges: Edges,
    object_rows: Vec<u32>,
    objects: usize,
    hands: usize,
}

fn batch(config: &DpiConfig, scenes: usize) -> Batch {
    let (object, mut hand) = dexwm_benches::clay_and_hand();
    for p in &mut hand {
        p[0] += 0.05;
    }
    let mut b = Batch {
        node_in: Vec::new(),
        positions: Vec::new(),
        edges: Edges::default(),
        object_rows: Vec::new(),
        objects: 0,
        hands: 0,
    };
    let centroid =
        |p: &[[f32; 3]]| -> [f32; 3] { std::array::from_fn(|c| p.iter().map(|q| q[c]).sum::<f32>() / p.len() as f32) };
    for s in 0..scenes {
        let shift = [0.0005 * s as f32, -0.0003 * s as f32, 0.0];
        let hand: Vec<[f32; 3]> = hand.iter().map(|p| std::array::from_fn(|c| p[c] + shift[c])).collect();
        let first = (b.positions.len() / 3) as u32;
        let (co, ch) = (centroid(&object), centroid(&hand));
        for p in &object {
            b.node_in.extend([0.0, 0.0, 0.0, 0.0]);
            b.node_in.extend((0..3).map(|c| (p[c] - co[c]) * config.length_scale));
        }
        for p in &hand {
            b.node_in.extend([1.0, 0.0, 0.0, -0.1]);
            b.node_in.extend((0..3).map(|c| (p[c] - ch[c]) * config.length_scale));
        }
        let all: Vec<[f32; 3]> = object.iter().chain(&hand).copied().collect();
        let is_hand: Vec<bool> = (0..all.len()).map(|i| i >= object.len()).collect();
        let mut edges = Edges::default();
        radius_graph(
            &all,
            &is_hand,
            config.radius_inner,
            config.radius_outer,
            None,
            &mut GraphScratch::default(),
            &mut edges,
        );
        b.edges.source.extend(edges.source.iter().map(|&i| i + first));
        b.edges.target.extend(edges.target.iter().map(|&i| i + first));
        b.edges.radius.extend(&edges.radius);
        b.object_rows.extend(first..first + object.len() as u32);
        b.positions.extend(all.iter().flatten());
        b.objects += object.len();
        b.hands += hand.len();
    }
    debug_assert_eq!(b.node_in.len(), NODE_INPUTS * (b.objects + b.hands));
    b
}

fn main() {
    let threads = rayon::current_num_threads();
    for hidden in [64, 150] {
        let config = DpiConfig { hidden, length_scale: 100.0, ..DpiConfig::reshaping() };
        let net = DpiNet::random(config.clone(), 3);
        let b = batch(&config, 8);
        let inputs = StepInputs {
            node_in: &b.node_in,
            positions: &b.positions,
            graph: TrainGraph { source: &b.edges.source, target: &b.edges.target, radius: &b.edges.radius },
            object_rows: &b.object_rows,
        };
        let grad = vec![1e-3f32; 3 * b.objects];
        let t_forward = time(|| {
            std::hint::black_box(train::forward(Weights::of(&net), inputs).ok());
        });
        let (_, tape) = train::forward(Weights::of(&net), inputs).expect("valid inputs");
        let t_backward = time(|| {
            std::hint::black_box(tape.backward(&grad).ok());
        });
        // Forward multiply-adds of the dense layers; the backward pass does about twice as many.
        let macs = net.multiply_adds(b.objects, b.hands, b.edges.len()) as f64;
        println!(
            "width {hidden:3}: 8 scenes, {} particles, {} edges, {threads} threads: forward {:7.1} ms ({:5.1} GFLOP/s), backward {:7.1} ms ({:5.1} GFLOP/s)",
            b.objects + b.hands,
            b.edges.len(),
            t_forward * 1e3,
            2.0 * macs / t_forward / 1e9,
            t_backward * 1e3,
            4.0 * macs / t_backward / 1e9,
        );
    }
}
