//! Where a DPI-Net forward spends its time, on one core: the whole step against
//! its dense layers alone (the same matmul shapes on the same buffers), and the
//! rate both reach against a large square matmul of the same library, which
//! stands for the core's attainable f32 peak.
//!
//!     cargo bench -p dexwm-benches --bench model
//!
//!     cargo bench -p dexwm-benches --bench model -- 64     # at width 64, the embedded models'
//!
//! The scene is `benches/model_vs_torch.py`'s: a 300-particle clay block and the
//! 200-particle LEAP hand just above it, the reshaping config at width 150.

use dexwm_graph::bf16::{self, PackedBlock};
use dexwm_graph::nn::{Linear, WeightBlock, matmul_wt, scatter_relu_messages};
use dexwm_graph::{
    DpiConfig, DpiNet, EDGE_BLOCK, Edges, GraphScratch, Precision, Workspace, group_by_target, radius_graph,
};
use std::time::Instant;

fn time<F: FnMut()>(mut f: F) -> f64 {
    f();
    let reps = 20;
    let t = Instant::now();
    for _ in 0..reps {
        f();
    }
    t.elapsed().as_secs_f64() / reps as f64
}

fn main() {
    // The width: the first number among the arguments (`cargo bench --bench model -- 64`), else the authors' 150.
    let width = std::env::args().skip(1).find_map(|a| a.parse::<usize>().ok());
    let mut config = DpiConfig::reshaping();
    config.hidden = width.unwrap_or(config.hidden);
    let mut net = DpiNet::random(config, 7);
    // A near-zero displacement head, as a trained model's (and PyTorch's initial one): random
    // weights would scatter the clay in one step and leave later steps few edges to time.
    if let Some(head) = net.predictor.layers.last_mut() {
        head.weight.iter_mut().chain(head.bias.iter_mut()).for_each(|w| *w *= 1e-3);
    }
    let (object, hand) = dexwm_benches::clay_and_hand();
    let action = vec![[0.0, 0.0, -1e-3]; hand.len()];
    let mut ws = Workspace::default();
    let mut out = vec![[0.0; 3]; object.len()];
    let t_step = time(|| net.step_into(&object, &hand, &action, &mut ws, &mut out));
    let e = net.last_edges(&ws).len();
    let macs = net.multiply_adds(object.len(), hand.len(), e) as f64;

    // The dense layers alone: every matmul of a step, with its shape, on constant buffers
    // (the per-edge ones in blocks of EDGE_BLOCK rows, as the step runs them).
    let h = net.config.hidden;
    let shapes: Vec<(usize, usize, usize)> = net
        .dense_shapes(object.len(), hand.len(), e)
        .into_iter()
        .flat_map(|(rows, k, m)| {
            let blocks = if rows == e { rows.div_ceil(EDGE_BLOCK) } else { 1 };
            (0..blocks)
                .map(move |b| if blocks == 1 { (rows, k, m) } else { ((rows - b * EDGE_BLOCK).min(EDGE_BLOCK), k, m) })
        })
        .collect();
    let rows_max = shapes.iter().map(|s| s.0).max().unwrap_or(0);
    let width_max = shapes.iter().map(|s| s.1.max(s.2)).max().unwrap_or(0);
    let x = vec![0.5f32; rows_max * width_max];
    let mut y = vec![0.0f32; rows_max * width_max];
    let layers: Vec<Linear> =
        shapes.iter().map(|&(_, k, m)| Linear::new(vec![0.01; k * m], vec![0.0; m], k, m)).collect();
    let t_dense = time(|| {
        for (&(rows, k, _), layer) in shapes.iter().zip(&layers) {
            matmul_wt(&mut y, &x, rows, WeightBlock::of(layer, 0, k), false);
        }
    });
    let dense_macs: f64 = shapes.iter().map(|&(r, k, m)| (r * k * m) as f64).sum();
    // The same layers in bf16, where the CPU has AVX512_BF16.
    let packed: Vec<PackedBlock> =
        layers.iter().filter_map(|l| PackedBlock::pack(WeightBlock::of(l, 0, l.inputs))).collect();
    let t_bf16 = bf16::supported().then(|| {
        time(|| {
            for (&(rows, _, _), p) in shapes.iter().zip(&packed) {
                bf16::matmul_wt(&mut y, &x, rows, p, false);
            }
        })
    });

    // The attainable rate: a tall matmul with a wide inner dimension.
    let (pm, pk) = (8192, 512);
    let big = Linear::new(vec![0.01; pk * pk], vec![0.0; pk], pk, pk);
    let px = vec![0.5f32; pm * pk];
    let mut py = vec![0.0f32; pm * pk];
    let t_peak = time(|| matmul_wt(&mut py, &px, pm, WeightBlock::of(&big, 0, pk), false));
    let peak = 2.0 * (pm * pk * pk) as f64 / t_peak / 1e9;

    println!("{} object + {} hand particles, {e} edges, width {h}, one thread", object.len(), hand.len());
    println!("  large matmul ({pm} x {pk} x {pk}):   {peak:7.1} GFLOP/s (attainable single-core rate)");
    println!(
        "  dense layers alone:     {:8.2} ms  {:7.1} GFLOP/s  ({:.0} % of that rate)",
        t_dense * 1e3,
        2.0 * dense_macs / t_dense / 1e9,
        100.0 * 2.0 * dense_macs / t_dense / 1e9 / peak
    );
    match t_bf16 {
        Some(t) => println!(
            "  dense layers in bf16:   {:8.2} ms  {:7.1} GFLOP/s  ({:.2}x the f32 layers)",
            t * 1e3,
            2.0 * dense_macs / t / 1e9,
            t_dense / t
        ),
        None => println!("  dense layers in bf16:   (this CPU has no AVX512_BF16)"),
    }
    println!(
        "  whole step:             {:8.2} ms  {:7.1} GFLOP/s  (dense {:.0} % of the time)",
        t_step * 1e3,
        2.0 * macs / t_step / 1e9,
        100.0 * t_dense / t_step
    );
    println!("  multiply-adds per step: {:.3} G (dense-layer shapes: {:.3} G)", macs / 1e9, dense_macs / 1e9);

    // The model in bf16 (its per-edge products: `DpiNet::set_precision`), where the CPU has AVX512_BF16.
    let mut net_bf16 = net.clone();
    let t_step_bf16 = net_bf16.set_precision(Precision::Bf16).is_ok().then(|| {
        let mut out_bf16 = out.clone();
        time(|| net_bf16.step_into(&object, &hand, &action, &mut ws, &mut out_bf16))
    });
    if let Some(t) = t_step_bf16 {
        println!("  whole step in bf16:     {:8.2} ms  ({:.2}x the f32 step)", t * 1e3, t_step / t);
    }

    // The step's radius graph: all pairs on vectors (what a step runs at this size) against
    // the cell grid (forced by a neighbour cap no particle reaches), the same edges.
    let positions: Vec<[f32; 3]> = object.iter().chain(&hand).copied().collect();
    let is_hand: Vec<bool> = (0..positions.len()).map(|i| i >= object.len()).collect();
    let (ri, ro) = (net.config.radius_inner, net.config.radius_outer);
    let (mut scratch, mut edges, mut gridded) = (GraphScratch::default(), Edges::default(), Edges::default());
    let t_pairs = time(|| radius_graph(&positions, &is_hand, ri, ro, None, &mut scratch, &mut edges));
    let cap = Some(positions.len());
    let t_grid = time(|| radius_graph(&positions, &is_hand, ri, ro, cap, &mut scratch, &mut gridded));
    assert_eq!(edges, gridded);
    println!(
        "  radius graph ({} edges): all pairs {:.3} ms, cell grid {:.3} ms",
        edges.len(),
        t_pairs * 1e3,
        t_grid * 1e3
    );

    // One pass of the message scatter over the step's edges, in the graph's (source, target)
    // order against grouped by target (what a step runs: each target's sum stays in registers).
    let n = positions.len();
    let (messages, node_rows) = (vec![0.01f32; edges.len() * h], vec![0.02f32; n * h]);
    let mut sums = vec![0.0f32; n * h];
    let mut scatter = |edges: &Edges| {
        time(|| {
            sums.fill(0.0);
            scatter_relu_messages(&mut sums, &messages, &node_rows, &node_rows, (&edges.source, &edges.target), h)
        })
    };
    let t_ungrouped = scatter(&edges);
    let mut grouped = edges.clone();
    group_by_target(&mut grouped, 0..edges.len(), n, &mut scratch);
    let t_grouped = scatter(&grouped);
    println!(
        "  message scatter, one pass: {:.3} ms in (source, target) order, {:.3} ms grouped by target ({:.2}x)",
        t_ungrouped * 1e3,
        t_grouped * 1e3,
        t_ungrouped / t_grouped
    );

    // Batched rollouts, as a planner runs them: every thread of the pool, one rollout each.
    let (batch, steps) = (100, 4);
    let actions: Vec<[f32; 3]> =
        (0..batch * steps * hand.len()).map(|i| [1e-4 * ((i / hand.len()) % 7) as f32, 0.0, -1e-3]).collect();
    let time_batch = |net: &DpiNet| {
        let t = Instant::now();
        let rolled = net.rollout_batch(&object, &hand, &actions, steps).expect("valid rollouts");
        let seconds = t.elapsed().as_secs_f64();
        assert!(rolled.iter().all(|p| p.iter().all(|c| c.is_finite())));
        seconds
    };
    let t_batch = time_batch(&net);
    let threads = rayon::current_num_threads();
    // The start's object–object edges are encoded once for the whole batch (see StartCache).
    let shared_edges = net.object_cache(&object).edges().len();
    let shared = net.multiply_adds(0, 0, shared_edges) as f64;
    let done = batch as f64 * (steps as f64 * macs - shared) + shared;
    let rate = 2.0 * done / t_batch / 1e9;
    println!(
        "{batch} rollouts x {steps} steps on {threads} threads: {t_batch:.2} s; {shared_edges} of the first step's \
         edges shared by the batch"
    );
    println!(
        "  dense work done {:.0} GFLOP/s ({:.0} % of {threads} x the single-core rate); as if unshared {:.0} GFLOP/s",
        rate,
        100.0 * rate / (threads as f64 * peak),
        2.0 * macs * (batch * steps) as f64 / t_batch / 1e9
    );
    if t_step_bf16.is_some() {
        let t_bf16 = time_batch(&net_bf16);
        println!("  in bf16: {t_bf16:.2} s ({:.2}x the f32 batch)", t_batch / t_bf16);
    }
}
