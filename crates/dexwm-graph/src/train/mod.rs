//! DPI-Net's forward pass with its activations kept, and the backward pass
//! that turns the gradient of the predicted motion into gradients of the
//! weights, the node inputs and the particle positions: the training half of
//! the model, for `dexwm_py`'s `torch.autograd.Function` (PyTorch keeps the
//! optimiser, the loss and the rollout).
//!
//! One call takes any number of graphs as one disjoint union (a batch of
//! training windows at one rollout step), so the per-edge work runs in large
//! parallel passes. The arithmetic is the PyTorch twin's
//! (`dexwm_py.model.DPINet.forward`) in the same precision; only the order of
//! summation differs. Every sum runs in a fixed order over fixed chunks, so
//! results do not depend on the number of threads. Generic over f32 (training)
//! and f64 (gradient checks).

mod batch;
mod buffers;
mod chain;
mod dense;

pub use batch::Batch;
pub use buffers::Pool;

use crate::config::DpiConfig;
use crate::error::{GraphError, Result};
use crate::model::{DpiNet, EDGE_INPUTS, NODE_INPUTS};
use crate::nn::vectorised;
use buffers::Buf;
use chain::{Link, LinkGrads, chain_backward, chain_forward};
use dense::{Block, InputGrad, Layer, ROW_TILE, dense, dense_backward, relu_grad};
use rayon::prelude::*;

/// The scalars the training passes run in.
pub trait Real:
    faer::traits::ComplexField
    + Copy
    + Send
    + Sync
    + PartialOrd
    + std::ops::Add<Output = Self>
    + std::ops::AddAssign
    + std::ops::SubAssign
    + std::ops::MulAssign
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + 'static
{
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// Square root.
    fn sqrt(self) -> Self;
    /// Neither NaN nor infinite.
    fn finite(self) -> bool;
    /// The pool of this type's large buffers.
    fn pool() -> &'static Pool<Self>;
}

static F32_POOL: Pool<f32> = Pool::new();
static F64_POOL: Pool<f64> = Pool::new();

macro_rules! real {
    ($t:ty, $pool:ident) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            fn finite(self) -> bool {
                self.is_finite()
            }
            fn pool() -> &'static Pool<Self> {
                &$pool
            }
        }
    };
}
real!(f32, F32_POOL);
real!(f64, F64_POOL);

/// Frees the buffers kept between calls (both scalar types).
pub fn release_buffers() {
    F32_POOL.clear();
    F64_POOL.clear();
}

/// The weights, in the order of [`DpiNet::expected_tensors`]: the node
/// encoder's, the edge encoder's and the predictor's layers, then the edge
/// and node propagators.
#[derive(Debug, Clone)]
pub struct Weights<T> {
    config: DpiConfig,
    layers: Vec<Layer<T>>,
}

impl<T: Real> Weights<T> {
    /// Weights from tensors in the order of [`DpiNet::expected_tensors`]
    /// (weight, bias per layer), each flattened row-major.
    pub fn from_tensors(config: &DpiConfig, tensors: &[&[T]]) -> Result<Self> {
        config.validate()?;
        let expected = DpiNet::expected_tensors(config);
        if tensors.len() != expected.len() {
            return Err(GraphError::Input(format!(
                "weights: expected {} tensors (weight and bias of each layer, {:?} first), got {}",
                expected.len(),
                expected[0].0,
                tensors.len()
            )));
        }
        for ((name, shape), t) in expected.iter().zip(tensors) {
            let want: usize = shape.iter().product();
            if t.len() != want {
                return Err(GraphError::Input(format!(
                    "weights: tensor {name:?} has {} values, expected {want} (shape {shape:?})",
                    t.len()
                )));
            }
            if let Some(i) = t.iter().position(|v| !v.finite()) {
                return Err(GraphError::Input(format!("weights: tensor {name:?} has a non-finite value at {i}")));
            }
        }
        let layers = expected
            .chunks_exact(2)
            .zip(tensors.chunks_exact(2))
            .map(|(names, t)| Layer {
                weight: t[0].to_vec(),
                bias: t[1].to_vec(),
                inputs: names[0].1[1],
                outputs: names[0].1[0],
            })
            .collect();
        Ok(Self { config: config.clone(), layers })
    }

    /// The hyperparameters.
    pub fn config(&self) -> &DpiConfig {
        &self.config
    }

    fn node_encoder(&self) -> &[Layer<T>] {
        &self.layers[..self.config.mlp_layers]
    }

    fn edge_encoder(&self) -> &[Layer<T>] {
        let l = self.config.mlp_layers;
        &self.layers[l..2 * l]
    }

    fn predictor(&self) -> &[Layer<T>] {
        let l = self.config.mlp_layers;
        &self.layers[2 * l..3 * l]
    }

    /// The per-edge chain: the edge encoder's layers, then the edge
    /// propagator's edge-code block (with its bias).
    fn edge_links(&self) -> Vec<Link<'_, T>> {
        // The encoder ends with a ReLU too.
        let mut links: Vec<Link<'_, T>> =
            self.edge_encoder().iter().map(|l| Link { block: Block::whole(l), bias: &l.bias, relu: true }).collect();
        let ep = self.edge_propagator();
        links.push(Link { block: Block::cols(ep, 0, self.config.hidden), bias: &ep.bias, relu: false });
        links
    }

    fn edge_propagator(&self) -> &Layer<T> {
        &self.layers[3 * self.config.mlp_layers]
    }

    fn node_propagator(&self) -> &Layer<T> {
        &self.layers[3 * self.config.mlp_layers + 1]
    }
}

impl Weights<f32> {
    /// The weights of an inference model.
    pub fn of(net: &DpiNet) -> Self {
        let tensors: Vec<&[f32]> = net.named().into_iter().map(|(_, t)| t).collect();
        Self::from_tensors(&net.config, &tensors).unwrap_or_else(|e| unreachable!("a loaded DpiNet is valid: {e}"))
    }
}

/// The graph of one step: directed edges `source → target` and the radius
/// that made each (the edge feature is the displacement over it).
#[derive(Debug, Clone, Copy)]
pub struct TrainGraph<'a, T> {
    /// Source particle of each edge.
    pub source: &'a [u32],
    /// Target particle of each edge, where its message is summed.
    pub target: &'a [u32],
    /// Radius of each edge's graph.
    pub radius: &'a [T],
}

/// What one step takes: `N` particles of any number of graphs.
#[derive(Debug, Clone, Copy)]
pub struct StepInputs<'a, T> {
    /// Node features, `N × 7` (type, scaled action, scaled offset from the group centroid).
    pub node_in: &'a [T],
    /// Positions, `N × 3`, m.
    pub positions: &'a [T],
    /// The edges over them.
    pub graph: TrainGraph<'a, T>,
    /// The rows whose motion is predicted (the object particles), in output order.
    pub object_rows: &'a [u32],
}

/// Gradients of one step's inputs and of the weights.
#[derive(Debug, Clone)]
pub struct Gradients<T> {
    /// Of the node features, `N × 7`.
    pub node_in: Vec<T>,
    /// Of the positions, through the edge features, `N × 3`.
    pub positions: Vec<T>,
    /// Of every weight tensor, in the order of [`DpiNet::expected_tensors`].
    pub weights: Vec<Vec<T>>,
}

/// Nodes per task in the passes over each node's edges.
const NODE_TILE: usize = 32;

/// Edges sorted by target (each target's incoming edges contiguous, so its
/// sum is one pass), with the edges of each source listed for the sums over
/// outgoing edges.
#[derive(Debug, Clone)]
struct Topology<T> {
    source: Vec<u32>,
    target: Vec<u32>,
    radius: Vec<T>,
    /// Incoming edges of node `t`: `target_start[t]..target_start[t + 1]`.
    target_start: Vec<usize>,
    /// Edge ids by source, each source's in edge order.
    by_source: Vec<u32>,
    source_start: Vec<usize>,
}

fn starts(nodes: usize, keys: &[u32]) -> Vec<usize> {
    let mut start = vec![0usize; nodes + 1];
    for &k in keys {
        start[k as usize + 1] += 1;
    }
    for i in 0..nodes {
        start[i + 1] += start[i];
    }
    start
}

impl<T: Real> Topology<T> {
    fn new(nodes: usize, graph: TrainGraph<'_, T>) -> Result<Self> {
        let e = graph.source.len();
        if graph.target.len() != e || graph.radius.len() != e {
            return Err(GraphError::Input(format!(
                "graph: source, target and radius must have one entry per edge, got {}, {} and {}",
                e,
                graph.target.len(),
                graph.radius.len()
            )));
        }
        for (k, (&s, &t)) in graph.source.iter().zip(graph.target).enumerate() {
            if s as usize >= nodes || t as usize >= nodes {
                return Err(GraphError::Input(format!(
                    "graph: edge {k} ({s} → {t}) names a particle beyond the {nodes} given"
                )));
            }
        }
        if let Some(k) = graph.radius.iter().position(|&r| !(r.finite() && r > T::ZERO)) {
            return Err(GraphError::Input(format!("graph: edge {k} has a radius that is not positive and finite")));
        }
        // A stable counting sort by target.
        let target_start = starts(nodes, graph.target);
        let mut fill = target_start.clone();
        let mut order = vec![0u32; e];
        for (k, &t) in graph.target.iter().enumerate() {
            order[fill[t as usize]] = k as u32;
            fill[t as usize] += 1;
        }
        let source: Vec<u32> = order.iter().map(|&k| graph.source[k as usize]).collect();
        let target: Vec<u32> = order.iter().map(|&k| graph.target[k as usize]).collect();
        let radius: Vec<T> = order.iter().map(|&k| graph.radius[k as usize]).collect();
        let source_start = starts(nodes, &source);
        let mut fill = source_start.clone();
        let mut by_source = vec![0u32; e];
        for (k, &s) in source.iter().enumerate() {
            by_source[fill[s as usize]] = k as u32;
            fill[s as usize] += 1;
        }
        Ok(Self { source, target, radius, target_start, by_source, source_start })
    }

    fn edges(&self) -> usize {
        self.source.len()
    }

    /// Splits per-node rows (`width` wide) and the rows of each node's
    /// incoming edges (`edge_width` wide) into tasks of [`NODE_TILE`] nodes:
    /// `(first node, node rows, edge rows)`.
    fn target_tiles<'a, U, V>(
        &self,
        nodes: &'a mut [U],
        width: usize,
        edges: &'a mut [V],
        edge_width: usize,
    ) -> Vec<(usize, &'a mut [U], &'a mut [V])> {
        let count = self.target_start.len() - 1;
        let mut out = Vec::with_capacity(count.div_ceil(NODE_TILE));
        let (mut nodes, mut edges) = (nodes, edges);
        for first in (0..count).step_by(NODE_TILE) {
            let last = (first + NODE_TILE).min(count);
            let (n, rest_n) = std::mem::take(&mut nodes).split_at_mut((last - first) * width);
            let rows = self.target_start[last] - self.target_start[first];
            let (e, rest_e) = std::mem::take(&mut edges).split_at_mut(rows * edge_width);
            out.push((first, n, e));
            nodes = rest_n;
            edges = rest_e;
        }
        out
    }
}

/// Everything the backward pass needs from a forward pass. Its buffers go
/// back to the pool when it is dropped.
#[derive(Debug)]
pub struct Tape<T: Real> {
    weights: Weights<T>,
    topology: Topology<T>,
    nodes: usize,
    object_rows: Vec<u32>,
    node_in: Vec<T>,
    /// Edge features, `E × 18`.
    edge_in: Buf<T>,
    /// Each node-encoder layer's output (after ReLU), `N × h`.
    node_acts: Vec<Buf<T>>,
    /// Each edge-encoder layer's output, `E × h`.
    edge_acts: Vec<Buf<T>>,
    /// Where each propagation step's messages are positive (1) or cut by the ReLU (0), `E × h`.
    messages: Vec<Vec<u8>>,
    /// Summed messages of each step, `N × h`.
    sums: Vec<Buf<T>>,
    /// How many of each target's incoming messages are positive, per step, `N × h`.
    counts: Vec<Buf<T>>,
    /// Effects before each step and after the last, `N × h` (the first is zero).
    effects: Vec<Buf<T>>,
    /// The predictor's input (the last effect of the object rows) and each layer's output.
    predictor_in: Vec<T>,
    predictor_acts: Vec<Buf<T>>,
}

/// Runs an MLP over `rows` rows of `x`, keeping every layer's output.
fn mlp_forward<T: Real>(layers: &[Layer<T>], x: &[T], rows: usize, final_relu: bool) -> Vec<Buf<T>> {
    let mut acts: Vec<Buf<T>> = Vec::with_capacity(layers.len());
    for (i, layer) in layers.iter().enumerate() {
        let mut y = Buf::any(rows * layer.outputs);
        let input = if i == 0 { x } else { &acts[i - 1] };
        let relu = i + 1 < layers.len() || final_relu;
        dense(&mut y, input, Block::whole(layer), false, Some(&layer.bias), relu);
        acts.push(y);
    }
    acts
}

/// Backward through an MLP from the gradient `g` of its output (already
/// through the final ReLU, if any): adds the layers' gradients into `grads`
/// (weight, bias per layer) and returns the gradient of its input if asked.
fn mlp_backward<T: Real>(
    layers: &[Layer<T>],
    x: &[T],
    acts: &[Buf<T>],
    g: Buf<T>,
    grads: &mut [Vec<T>],
    input_grad: bool,
) -> Option<Buf<T>> {
    let mut g = g;
    for i in (0..layers.len()).rev() {
        let layer = &layers[i];
        let input = if i == 0 { x } else { &acts[i - 1] };
        let (gw, gb) = grads[2 * i..2 * i + 2].split_at_mut(1);
        if i == 0 && !input_grad {
            dense_backward(&g, input, Block::whole(layer), &mut gw[0], Some(&mut gb[0]), None);
            return None;
        }
        let mut gx = Buf::any(input.len());
        let mask = (i > 0).then(|| &acts[i - 1][..]);
        let into = InputGrad { gx: &mut gx, mask, accumulate: false };
        dense_backward(&g, input, Block::whole(layer), &mut gw[0], Some(&mut gb[0]), Some(into));
        g = gx;
    }
    Some(g)
}

/// One DPI-Net step with its activations kept: the predicted motion of the
/// object rows (`object_rows.len() × 3`, in network units: positions move by
/// it over `length_scale`) and the tape for [`Tape::backward`].
pub fn forward<T: Real>(weights: Weights<T>, inputs: StepInputs<'_, T>) -> Result<(Vec<T>, Tape<T>)> {
    let config = weights.config.clone();
    let h = config.hidden;
    if !inputs.node_in.len().is_multiple_of(NODE_INPUTS) {
        return Err(GraphError::Input(format!(
            "node inputs: expected N × {NODE_INPUTS} values, got {}",
            inputs.node_in.len()
        )));
    }
    let n = inputs.node_in.len() / NODE_INPUTS;
    if inputs.positions.len() != 3 * n {
        return Err(GraphError::Input(format!(
            "positions: expected {n} × 3 values (one row per node input), got {}",
            inputs.positions.len()
        )));
    }
    for (name, values, width) in [("node inputs", inputs.node_in, NODE_INPUTS), ("positions", inputs.positions, 3)] {
        if let Some(i) = values.iter().position(|v| !v.finite()) {
            return Err(GraphError::Input(format!("{name}: non-finite value in row {}", i / width)));
        }
    }
    if let Some(&r) = inputs.object_rows.iter().find(|&&r| r as usize >= n) {
        return Err(GraphError::Input(format!("object rows: row {r} is beyond the {n} particles")));
    }
    let topo = Topology::new(n, inputs.graph)?;
    let e = topo.edges();

    // Edge features: both endpoints' node features, the displacement over the radius, its length.
    let mut edge_in = Buf::any(e * EDGE_INPUTS);
    let (node_in, pos) = (inputs.node_in, inputs.positions);
    edge_in.par_chunks_mut(ROW_TILE * EDGE_INPUTS).enumerate().for_each(|(tile, rows)| {
        for (j, row) in rows.chunks_exact_mut(EDGE_INPUTS).enumerate() {
            let k = tile * ROW_TILE + j;
            let (s, t) = (topo.source[k] as usize, topo.target[k] as usize);
            row[..NODE_INPUTS].copy_from_slice(&node_in[s * NODE_INPUTS..(s + 1) * NODE_INPUTS]);
            row[NODE_INPUTS..2 * NODE_INPUTS].copy_from_slice(&node_in[t * NODE_INPUTS..(t + 1) * NODE_INPUTS]);
            let r = topo.radius[k];
            let mut norm2 = T::ZERO;
            for c in 0..3 {
                let d = (pos[3 * t + c] - pos[3 * s + c]) / r;
                row[2 * NODE_INPUTS + c] = d;
                norm2 += d * d;
            }
            row[EDGE_INPUTS - 1] = norm2.sqrt();
        }
    });

    let node_acts = mlp_forward(weights.node_encoder(), node_in, n, true);
    let node_code = &node_acts[node_acts.len() - 1];
    // The edge propagator on [edge code, target effect, source effect] by blocks of its weight:
    // the edge-code part once per edge (chained to the edge encoder), the effect parts per node,
    // gathered per edge.
    let ep = weights.edge_propagator();
    let links = weights.edge_links();
    let mut edge_acts: Vec<Buf<T>> = links.iter().map(|l| Buf::any(e * l.block.outputs())).collect();
    chain_forward(&links, &edge_in, e, &mut edge_acts);
    let edge_part = edge_acts.pop().unwrap_or_else(|| Buf::any(0));
    let np = weights.node_propagator();
    let mut node_part = Buf::any(n * h);
    dense(&mut node_part, node_code, Block::cols(np, 0, h), false, Some(&np.bias), false);

    let steps = config.propagation_steps;
    let mut effects = vec![Buf::zeroed(n * h)];
    let (mut messages, mut sums, mut counts) =
        (Vec::with_capacity(steps), Vec::with_capacity(steps), Vec::with_capacity(steps));
    let (mut recv, mut send) = (Buf::zeroed(n * h), Buf::zeroed(n * h));
    for p in 0..steps {
        let effect = &effects[p];
        if p > 0 {
            dense(&mut recv, effect, Block::cols(ep, h, h), false, None, false);
            dense(&mut send, effect, Block::cols(ep, 2 * h, h), false, None, false);
        }
        // Messages and their sums per target, one pass over each target's incoming edges; the
        // backward pass needs only where they are positive, and how often per target.
        let mut message = vec![0u8; e * h];
        let mut sum = Buf::any(n * h);
        let mut count = Buf::any(n * h);
        let (recv, send, part) = (&recv[..], &send[..], &edge_part[..]);
        let mut node_rows: Vec<(&mut [T], &mut [T])> = sum.chunks_mut(h).zip(count.chunks_mut(h)).collect();
        topo.target_tiles(&mut node_rows, 1, &mut message, h).into_par_iter().for_each(|(first, rows, message)| {
            vectorised(
                #[inline(always)]
                || {
                    let e0 = topo.target_start[first];
                    for (j, (sum, count)) in rows.iter_mut().enumerate() {
                        let t = first + j;
                        sum.fill(T::ZERO);
                        count.fill(T::ZERO);
                        let r = &recv[t * h..(t + 1) * h];
                        for k in topo.target_start[t]..topo.target_start[t + 1] {
                            let s = topo.source[k] as usize * h;
                            let m = &mut message[(k - e0) * h..(k - e0 + 1) * h];
                            let a = &part[k * h..(k + 1) * h];
                            let sums = sum.iter_mut().zip(count.iter_mut());
                            for ((((m, (v, c)), &a), &r), &sd) in
                                m.iter_mut().zip(sums).zip(a).zip(r).zip(&send[s..s + h])
                            {
                                let x = a + r + sd;
                                let positive = x > T::ZERO;
                                *m = u8::from(positive);
                                *v += if positive { x } else { T::ZERO };
                                *c += if positive { T::ONE } else { T::ZERO };
                            }
                        }
                    }
                },
            );
        });
        let mut next = Buf::copy_of(&node_part);
        dense(&mut next, &sum, Block::cols(np, h, h), true, None, false);
        let residual = config.residual;
        next.par_chunks_mut(ROW_TILE * h).zip(effect.par_chunks(ROW_TILE * h)).for_each(|(next, prev)| {
            vectorised(
                #[inline(always)]
                || {
                    for (v, &prev) in next.iter_mut().zip(prev) {
                        let x = if residual { *v + prev } else { *v };
                        *v = if x > T::ZERO { x } else { T::ZERO };
                    }
                },
            );
        });
        messages.push(message);
        sums.push(sum);
        counts.push(count);
        effects.push(next);
    }

    let last = &effects[steps];
    let mut predictor_in = vec![T::ZERO; inputs.object_rows.len() * h];
    for (row, &r) in predictor_in.chunks_exact_mut(h).zip(inputs.object_rows) {
        row.copy_from_slice(&last[r as usize * h..(r as usize + 1) * h]);
    }
    let predictor_acts = mlp_forward(weights.predictor(), &predictor_in, inputs.object_rows.len(), false);
    let motion = predictor_acts[predictor_acts.len() - 1].to_vec();
    let tape = Tape {
        weights,
        topology: topo,
        nodes: n,
        object_rows: inputs.object_rows.to_vec(),
        node_in: node_in.to_vec(),
        edge_in,
        node_acts,
        edge_acts,
        messages,
        sums,
        counts,
        effects,
        predictor_in,
        predictor_acts,
    };
    Ok((motion, tape))
}

impl<T: Real> Tape<T> {
    /// The gradients of a loss whose gradient with respect to the predicted
    /// motion is `grad_motion` (`object_rows × 3`).
    pub fn backward(&self, grad_motion: &[T]) -> Result<Gradients<T>> {
        let w = &self.weights;
        let (h, n, e) = (w.config.hidden, self.nodes, self.topology.edges());
        let l = w.config.mlp_layers;
        let rows = self.object_rows.len();
        if grad_motion.len() != rows * 3 {
            return Err(GraphError::Input(format!(
                "motion gradient: expected {rows} × 3 values, got {}",
                grad_motion.len()
            )));
        }
        if let Some(i) = grad_motion.iter().position(|v| !v.finite()) {
            return Err(GraphError::Input(format!("motion gradient: non-finite value in row {}", i / 3)));
        }
        let mut grads: Vec<Vec<T>> = DpiNet::expected_tensors(&w.config)
            .iter()
            .map(|(_, shape)| vec![T::ZERO; shape.iter().product()])
            .collect();
        let (node_grads, rest) = grads.split_at_mut(2 * l);
        let (edge_grads, rest) = rest.split_at_mut(2 * l);
        let (predictor_grads, propagator_grads) = rest.split_at_mut(2 * l);
        let (ep_grads, np_grads) = propagator_grads.split_at_mut(2);
        let (ep_w, ep_b) = ep_grads.split_at_mut(1);
        let (np_w, np_b) = np_grads.split_at_mut(1);
        let (ep_w, ep_b, np_w, np_b) = (&mut ep_w[0], &mut ep_b[0], &mut np_w[0], &mut np_b[0]);

        let g_predictor_in = mlp_backward(
            w.predictor(),
            &self.predictor_in,
            &self.predictor_acts,
            Buf::copy_of(grad_motion),
            predictor_grads,
            true,
        );
        let mut g_effect = Buf::zeroed(n * h);
        if let Some(g) = g_predictor_in {
            for (g, &r) in g.chunks_exact(h).zip(&self.object_rows) {
                for (d, &v) in g_effect[r as usize * h..(r as usize + 1) * h].iter_mut().zip(g) {
                    *d += v;
                }
            }
        }

        let (ep, np) = (w.edge_propagator(), w.node_propagator());
        let node_code = &self.node_acts[l - 1];
        let topo = &self.topology;
        let mut g_node_part = Buf::zeroed(n * h);
        let mut g_send = Buf::zeroed(n * h);
        // Each step's gradient of the summed messages, for the edge-code part's gradient below.
        let mut g_sums: Vec<Buf<T>> = Vec::with_capacity(w.config.propagation_steps);
        for p in (0..w.config.propagation_steps).rev() {
            // Through the ReLU of the node update and its message block.
            let mut g_update = g_effect;
            relu_grad(&mut g_update, &self.effects[p + 1]);
            let mut g_sum = Buf::any(n * h);
            let into = InputGrad { gx: &mut g_sum, mask: None, accumulate: false };
            dense_backward(&g_update, &self.sums[p], Block::cols(np, h, h), np_w, None, Some(into));
            for (d, &v) in g_node_part.iter_mut().zip(&g_update[..]) {
                *d += v;
            }
            // Through the messages: g_m[k] = g_sum[target k] where the message is positive. It
            // adds to the edge-code part (summed over the steps when that is needed), to the
            // target's effect product (g_sum times the count of positive incoming messages)
            // and to the source's (per source, over the edges it sends).
            let message = &self.messages[p];
            let g_sum_ref = &g_sum[..];
            let mut g_prev = if w.config.residual { Buf::copy_of(&g_update) } else { Buf::zeroed(n * h) };
            // The effects before the first step are zero: nothing flows back from it.
            if p > 0 {
                let mut g_recv = Buf::copy_of(g_sum_ref);
                for (g, &c) in g_recv.iter_mut().zip(&self.counts[p][..]) {
                    *g *= c;
                }
                g_send.par_chunks_mut(NODE_TILE * h).enumerate().for_each(|(tile, g_send)| {
                    vectorised(
                        #[inline(always)]
                        || {
                            for (j, row) in g_send.chunks_exact_mut(h).enumerate() {
                                let s = tile * NODE_TILE + j;
                                row.fill(T::ZERO);
                                for &k in &topo.by_source[topo.source_start[s]..topo.source_start[s + 1]] {
                                    let k = k as usize;
                                    let t = topo.target[k] as usize * h;
                                    let m = &message[k * h..(k + 1) * h];
                                    for ((v, &m), &g) in row.iter_mut().zip(m).zip(&g_sum_ref[t..t + h]) {
                                        *v += if m != 0 { g } else { T::ZERO };
                                    }
                                }
                            }
                        },
                    );
                });
                let effect = &self.effects[p];
                for (col0, g) in [(h, &g_recv), (2 * h, &g_send)] {
                    let into = InputGrad { gx: &mut g_prev, mask: None, accumulate: true };
                    dense_backward(g, effect, Block::cols(ep, col0, h), ep_w, None, Some(into));
                }
            }
            g_effect = g_prev;
            g_sums.push(g_sum);
        }
        g_sums.reverse();

        // The propagators' constant parts, then the encoders.
        let links = w.edge_links();
        let mut g_edge_in = Buf::any(e * EDGE_INPUTS);
        {
            let mut link_grads: Vec<LinkGrads<'_, T>> = edge_grads
                .chunks_exact_mut(2)
                .map(|pair| {
                    let (wt, b) = pair.split_at_mut(1);
                    LinkGrads { weight: &mut wt[0][..], bias: &mut b[0][..] }
                })
                .collect();
            link_grads.push(LinkGrads { weight: &mut ep_w[..], bias: &mut ep_b[..] });
            // The edge-code part's gradient, a tile of edges at a time: Σ_p g_m of step p.
            let g_part = |first: usize, out: &mut [T]| {
                vectorised(
                    #[inline(always)]
                    || {
                        out.fill(T::ZERO);
                        for (j, row) in out.chunks_exact_mut(h).enumerate() {
                            let k = first + j;
                            let t = topo.target[k] as usize * h;
                            for (mask, g_sum) in self.messages.iter().zip(&g_sums) {
                                let m = &mask[k * h..(k + 1) * h];
                                for ((v, &m), &g) in row.iter_mut().zip(m).zip(&g_sum[t..t + h]) {
                                    *v += if m != 0 { g } else { T::ZERO };
                                }
                            }
                        }
                    },
                );
            };
            chain_backward(&links, &self.edge_in, &self.edge_acts, &g_part, &mut link_grads, &mut g_edge_in);
        }
        let mut g_node_code = Buf::any(n * h);
        let into = InputGrad { gx: &mut g_node_code, mask: Some(node_code), accumulate: false };
        dense_backward(&g_node_part, node_code, Block::cols(np, 0, h), np_w, Some(np_b), Some(into));

        let mut g_node_in =
            mlp_backward(w.node_encoder(), &self.node_in, &self.node_acts, g_node_code, node_grads, true)
                .map_or_else(|| vec![T::ZERO; n * NODE_INPUTS], Buf::into_vec);

        // Through the edge features to the node features and positions: each node sums over its
        // incoming edges (contiguous), then over its outgoing ones.
        let mut g_disp = Buf::any(e * 3);
        let mut g_pos = vec![T::ZERO; n * 3];
        let mut g_target = vec![T::ZERO; n * (NODE_INPUTS + 3)];
        let edge_in = &self.edge_in;
        topo.target_tiles(&mut g_target, NODE_INPUTS + 3, &mut g_disp, 3).into_par_iter().for_each(
            |(first, g_t, g_disp)| {
                let e0 = topo.target_start[first];
                for (j, g_t) in g_t.chunks_exact_mut(NODE_INPUTS + 3).enumerate() {
                    let t = first + j;
                    for k in topo.target_start[t]..topo.target_start[t + 1] {
                        let gi = &g_edge_in[k * EDGE_INPUTS..(k + 1) * EDGE_INPUTS];
                        let row = &edge_in[k * EDGE_INPUTS..(k + 1) * EDGE_INPUTS];
                        let (norm, r) = (row[EDGE_INPUTS - 1], topo.radius[k]);
                        for (v, &g) in g_t[..NODE_INPUTS].iter_mut().zip(&gi[NODE_INPUTS..2 * NODE_INPUTS]) {
                            *v += g;
                        }
                        let gd = &mut g_disp[(k - e0) * 3..(k - e0 + 1) * 3];
                        for c in 0..3 {
                            let d = row[2 * NODE_INPUTS + c];
                            let from_norm = if norm > T::ZERO { gi[EDGE_INPUTS - 1] * d / norm } else { T::ZERO };
                            gd[c] = (gi[2 * NODE_INPUTS + c] + from_norm) / r;
                            g_t[NODE_INPUTS + c] += gd[c];
                        }
                    }
                }
            },
        );
        g_node_in.par_chunks_mut(NODE_INPUTS).zip(g_pos.par_chunks_mut(3)).enumerate().for_each(
            |(s, (g_node, g_p))| {
                let g_t = &g_target[s * (NODE_INPUTS + 3)..(s + 1) * (NODE_INPUTS + 3)];
                for (v, &g) in g_node.iter_mut().zip(&g_t[..NODE_INPUTS]) {
                    *v += g;
                }
                for (v, &g) in g_p.iter_mut().zip(&g_t[NODE_INPUTS..]) {
                    *v += g;
                }
                for &k in &topo.by_source[topo.source_start[s]..topo.source_start[s + 1]] {
                    let k = k as usize;
                    for (v, &g) in g_node.iter_mut().zip(&g_edge_in[k * EDGE_INPUTS..k * EDGE_INPUTS + NODE_INPUTS]) {
                        *v += g;
                    }
                    for (v, &g) in g_p.iter_mut().zip(&g_disp[3 * k..3 * k + 3]) {
                        *v -= g;
                    }
                }
            },
        );
        Ok(Gradients { node_in: g_node_in, positions: g_pos, weights: grads })
    }
}
