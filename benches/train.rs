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

use dexwm_graph::train::{self, Batch, Weights};
use dexwm_graph::{DpiConfig, DpiNet};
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

/// Eight scenes: the clay block with the hand over it, each shifted a little.
fn batch(config: &DpiConfig, scenes: usize) -> Batch {
    let (object, mut hand) = dexwm_benches::clay_and_hand();
    for p in &mut hand {
        p[0] += 0.05;
    }
    let action = vec![[0.0, 0.0, -1e-3]; hand.len()];
    let mut batch = Batch::new();
    for s in 0..scenes {
        let shift = [0.0005 * s as f32, -0.0003 * s as f32, 0.0];
        let hand: Vec<[f32; 3]> = hand.iter().map(|p| std::array::from_fn(|c| p[c] + shift[c])).collect();
        batch.push(config, &object, &hand, &action);
    }
    batch
}

fn main() {
    let threads = rayon::current_num_threads();
    for hidden in [64, 150] {
        let config = DpiConfig { hidden, length_scale: 100.0, ..DpiConfig::reshaping() };
        let net = DpiNet::random(config.clone(), 3);
        let b = batch(&config, 8);
        let inputs = b.inputs();
        let objects = b.object_rows.len();
        let grad = vec![1e-3f32; 3 * objects];
        let t_forward = time(|| {
            std::hint::black_box(train::forward(Weights::of(&net), inputs).ok());
        });
        let (_, tape) = train::forward(Weights::of(&net), inputs).expect("valid inputs");
        let t_backward = time(|| {
            std::hint::black_box(tape.backward(&grad).ok());
        });
        // Forward multiply-adds of the dense layers; the backward pass does about twice as many.
        let macs = net.multiply_adds(objects, b.particles() - objects, b.edges.len()) as f64;
        println!(
            "width {hidden:3}: 8 scenes, {} particles, {} edges, {threads} threads: forward {:7.1} ms ({:5.1} GFLOP/s), backward {:7.1} ms ({:5.1} GFLOP/s)",
            b.particles(),
            b.edges.len(),
            t_forward * 1e3,
            2.0 * macs / t_forward / 1e9,
            t_backward * 1e3,
            4.0 * macs / t_backward / 1e9,
        );
    }
}
