//! DPI-Net as the paper's authors use it: node and edge encoders, shared
//! propagation steps, a per-particle displacement head. Hand particles move
//! exactly by the action; object particles by the prediction.

use crate::config::DpiConfig;
use crate::error::{GraphError, Result};
use crate::graph::{Edges, GraphScratch, group_by_target, radius_graph};
use crate::nn::{Linear, Mlp, WeightBlock, add_bias, add_endpoint_rows, matmul_wt, scatter_relu_messages};
use rayon::prelude::*;
use safetensors::SafeTensors;
use std::collections::HashMap;
use std::path::Path;

/// Width of the per-particle input: type (1), action (3), offset from the group centroid (3).
pub const NODE_INPUTS: usize = 7;
/// Width of the per-edge input: both endpoint inputs (14), scaled displacement (3), its norm (1).
pub const EDGE_INPUTS: usize = 18;

/// Edges encoded together: 512 rows of width 150 are 300 kB, so a block's
/// intermediate layers stay in a core's L2 cache.
pub const EDGE_BLOCK: usize = 512;

/// The node features of one scene into `out` (`(object + hand) × 7`, object
/// rows first): type (0 object, 1 hand), the hand particle's displacement (0
/// for the object), the offset from its group's centroid; lengths times
/// `length_scale`, as the network takes them (`dexwm_py.model.node_inputs`).
pub fn node_inputs(
    object: &[[f32; 3]],
    hand: &[[f32; 3]],
    hand_action: &[[f32; 3]],
    length_scale: f32,
    out: &mut [f32],
) {
    let centroid = |pts: &[[f32; 3]]| {
        let mut c = [0.0f32; 3];
        for p in pts {
            for k in 0..3 {
                c[k] += p[k];
            }
        }
        c.map(|v| if pts.is_empty() { 0.0 } else { v / pts.len() as f32 })
    };
    let (co, ch) = (centroid(object), centroid(hand));
    let s = length_scale;
    let rows = object
        .iter()
        .map(|p| (0.0, [0.0; 3], p, co))
        .chain(hand.iter().zip(hand_action).map(|(p, a)| (1.0, *a, p, ch)));
    for (row, (kind, a, p, c)) in out.chunks_exact_mut(NODE_INPUTS).zip(rows) {
        row.copy_from_slice(&[
            kind,
            a[0] * s,
            a[1] * s,
            a[2] * s,
            (p[0] - c[0]) * s,
            (p[1] - c[1]) * s,
            (p[2] - c[2]) * s,
        ]);
    }
}

/// What the dense layers compute in: f32 (the weights as trained), or bf16 weights
/// and activations with f32 sums, twice the multiply-adds per instruction on CPUs
/// with AVX512_BF16 ([`DpiNet::set_precision`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// f32 throughout.
    #[default]
    F32,
    /// bf16 products, f32 sums.
    Bf16,
}

impl std::str::FromStr for Precision {
    type Err = GraphError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "f32" => Ok(Self::F32),
            "bf16" => Ok(Self::Bf16),
            _ => Err(GraphError::Precision(format!("precision {s:?}: expected \"f32\" or \"bf16\""))),
        }
    }
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::F32 => "f32",
            Self::Bf16 => "bf16",
        })
    }
}

/// The weights, named as the PyTorch module's `state_dict`.
#[derive(Debug, Clone, PartialEq)]
pub struct DpiNet {
    /// Hyperparameters.
    pub config: DpiConfig,
    /// `node_encoder`: 7 → h → … → h, final ReLU.
    pub node_encoder: Mlp,
    /// `edge_encoder`: 18 → h → … → h, final ReLU.
    pub edge_encoder: Mlp,
    /// `edge_propagator`: 3h → h on [edge code, target effect, source effect].
    pub edge_propagator: Linear,
    /// `node_propagator`: 2h → h on [node code, summed messages].
    pub node_propagator: Linear,
    /// `predictor`: h → h → … → 3, no final ReLU.
    pub predictor: Mlp,
}

/// Every buffer of a forward pass; reuse one per thread so rollouts do not allocate.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    positions: Vec<[f32; 3]>,
    is_hand: Vec<bool>,
    node_in: Vec<f32>,
    edges: Edges,
    /// Edges between object particles come first in `edges`: this many.
    object_edges: usize,
    edges_rest: Edges,
    object_proj_a: Vec<f32>,
    object_proj_b: Vec<f32>,
    graph: GraphScratch,
    edge_attr: Vec<f32>,
    node_code: Vec<f32>,
    code_update: Vec<f32>,
    proj_a: Vec<f32>,
    proj_b: Vec<f32>,
    edge_h: Vec<f32>,
    ping: Vec<f32>,
    pong: Vec<f32>,
    edge_message: Vec<f32>,
    object_message: Vec<f32>,
    effect: Vec<f32>,
    recv: Vec<f32>,
    send: Vec<f32>,
    agg: Vec<f32>,
    next_effect: Vec<f32>,
    delta_a: Vec<f32>,
    delta_b: Vec<f32>,
    roll_object: Vec<[f32; 3]>,
    roll_hand: Vec<[f32; 3]>,
}

/// The part of a step that depends on the object particles alone: the edges
/// between them and the edge-code part of their messages (their inputs, type,
/// zero action and offset from the object's centroid, do not involve the hand).
/// Rollouts from one observed object — a batch, or a planner's candidates with
/// different hand poses — share it at their first step ([`DpiNet::object_cache`]).
#[derive(Debug, Clone, Default)]
pub struct ObjectCache {
    object: Vec<[f32; 3]>,
    edges: Edges,
    message: Vec<f32>,
}

impl ObjectCache {
    /// The object particles it was built for.
    pub fn object(&self) -> &[[f32; 3]] {
        &self.object
    }

    /// The edges between object particles.
    pub fn edges(&self) -> &Edges {
        &self.edges
    }
}

fn grow(v: &mut Vec<f32>, n: usize) -> &mut [f32] {
    if v.len() < n {
        v.resize(n, 0.0);
    }
    &mut v[..n]
}

fn mlp_names(prefix: &str, layers: usize) -> Vec<String> {
    // nn.Sequential(Linear, ReLU, Linear, ReLU, ...): Linear modules at even indices.
    (0..layers).map(|i| format!("{prefix}.layers.{}", 2 * i)).collect()
}

impl DpiNet {
    /// Tensor names and shapes the architecture needs, in a fixed order.
    pub fn expected_tensors(config: &DpiConfig) -> Vec<(String, Vec<usize>)> {
        let h = config.hidden;
        let mut out = Vec::new();
        let mut mlp = |prefix: &str, input: usize, output: usize| {
            let sizes: Vec<usize> = std::iter::once(input)
                .chain(std::iter::repeat_n(h, config.mlp_layers - 1))
                .chain(std::iter::once(output))
                .collect();
            for (i, name) in mlp_names(prefix, config.mlp_layers).into_iter().enumerate() {
                out.push((format!("{name}.weight"), vec![sizes[i + 1], sizes[i]]));
                out.push((format!("{name}.bias"), vec![sizes[i + 1]]));
            }
        };
        mlp("node_encoder", NODE_INPUTS, h);
        mlp("edge_encoder", EDGE_INPUTS, h);
        mlp("predictor", h, 3);
        out.push(("edge_propagator.weight".into(), vec![h, 3 * h]));
        out.push(("edge_propagator.bias".into(), vec![h]));
        out.push(("node_propagator.weight".into(), vec![h, 2 * h]));
        out.push(("node_propagator.bias".into(), vec![h]));
        out
    }

    /// Loads weights and config (metadata key `dexwm_config`, JSON) from a safetensors file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|e| GraphError::Io { path: path.to_path_buf(), source: e })?;
        Self::from_safetensors(&bytes, path)
    }

    /// Parses safetensors bytes; `path` names them in errors.
    pub fn from_safetensors(bytes: &[u8], path: &Path) -> Result<Self> {
        let format = |reason: String| GraphError::Format { path: path.to_path_buf(), reason };
        let (_, meta) =
            SafeTensors::read_metadata(bytes).map_err(|e| format(format!("not a safetensors file: {e}")))?;
        // Files of other architectures (the PyTorch-only Point Transformer) say so.
        if let Some(arch) = meta.metadata().as_ref().and_then(|m| m.get("dexwm_arch"))
            && arch != "dpi"
        {
            return Err(format(format!(
                "architecture {arch:?}: the Rust inference runs DPI-Net only (train with --arch dpi)"
            )));
        }
        let config_json = meta
            .metadata()
            .as_ref()
            .and_then(|m| m.get("dexwm_config"))
            .ok_or_else(|| format("no `dexwm_config` metadata (save with dexwm_py.model.save)".into()))?;
        let config: DpiConfig = serde_json::from_str(config_json).map_err(|e| format(format!("dexwm_config: {e}")))?;
        config.validate().map_err(|e| format(e.to_string()))?;
        let tensors = SafeTensors::deserialize(bytes).map_err(|e| format(format!("not a safetensors file: {e}")))?;
        let expected = Self::expected_tensors(&config);
        for name in tensors.names() {
            if !expected.iter().any(|(n, _)| n == name) {
                return Err(GraphError::ExtraTensor { path: path.to_path_buf(), name: name.to_string() });
            }
        }
        let mut values: HashMap<String, Vec<f32>> = HashMap::new();
        for (name, shape) in &expected {
            let t = tensors
                .tensor(name)
                .map_err(|_| GraphError::MissingTensor { path: path.to_path_buf(), name: name.clone() })?;
            if t.dtype() != safetensors::Dtype::F32 || t.shape() != shape.as_slice() {
                return Err(GraphError::TensorShape {
                    path: path.to_path_buf(),
                    name: name.clone(),
                    expected: shape.clone(),
                    found: t.shape().to_vec(),
                    dtype: format!("{:?}", t.dtype()),
                });
            }
            let data: Vec<f32> =
                t.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
            if data.iter().any(|v| !v.is_finite()) {
                return Err(format(format!("tensor {name:?} has non-finite values")));
            }
            values.insert(name.clone(), data);
        }
        Ok(Self::from_named(config, &mut values))
    }

    /// Builds the network from named tensors (the state_dict), taking them out of `values`.
    fn from_named(config: DpiConfig, values: &mut HashMap<String, Vec<f32>>) -> Self {
        let h = config.hidden;
        let mut take = |name: &str| values.remove(name).unwrap_or_default();
        let mut linear = |name: &str, inputs: usize, outputs: usize| {
            Linear::new(take(&format!("{name}.weight")), take(&format!("{name}.bias")), inputs, outputs)
        };
        let mut mlp = |prefix: &str, input: usize, output: usize, final_relu: bool| {
            let sizes: Vec<usize> = std::iter::once(input)
                .chain(std::iter::repeat_n(h, config.mlp_layers - 1))
                .chain(std::iter::once(output))
                .collect();
            let layers = mlp_names(prefix, config.mlp_layers)
                .iter()
                .enumerate()
                .map(|(i, n)| linear(n, sizes[i], sizes[i + 1]))
                .collect();
            Mlp { layers, final_relu }
        };
        let node_encoder = mlp("node_encoder", NODE_INPUTS, h, true);
        let edge_encoder = mlp("edge_encoder", EDGE_INPUTS, h, true);
        let predictor = mlp("predictor", h, 3, false);
        let edge_propagator = linear("edge_propagator", 3 * h, h);
        let node_propagator = linear("node_propagator", 2 * h, h);
        Self { config, node_encoder, edge_encoder, edge_propagator, node_propagator, predictor }
    }

    /// Runs the dense layers at `precision` from now on. bf16 needs a CPU with
    /// AVX512_BF16 ([`crate::bf16::supported`]); elsewhere it is refused and the
    /// network stays as it was. Set it again after changing the weights.
    pub fn set_precision(&mut self, precision: Precision) -> Result<()> {
        let h = self.config.hidden;
        let whole = |mlp: &mut Mlp| mlp.layers.iter_mut().for_each(|l| l.unpack());
        whole(&mut self.node_encoder);
        whole(&mut self.edge_encoder);
        whole(&mut self.predictor);
        self.edge_propagator.unpack();
        self.node_propagator.unpack();
        if precision == Precision::F32 {
            return Ok(());
        }
        if !crate::bf16::supported() {
            return Err(GraphError::Precision(
                "bf16 needs a CPU with AVX512_BF16 (AMD Zen 4 or later, Intel Sapphire Rapids or later); this one \
                 lacks it: use f32"
                    .into(),
            ));
        }
        // Only the per-edge products, nine tenths of the work (edge_messages): the edge
        // encoder after its first layer, which reads the edges' geometry, and the edge
        // code's block of the propagator. The per-node products stay f32: there bf16
        // would save a tenth of the time and put 1.4 % (node propagator) and 1.3 %
        // (predictor) of the clay's motion into a step's error, against 0.3 % and 0.7 %
        // for these two (tests/precision.rs's scene).
        let mut packed = true;
        for l in self.edge_encoder.layers.iter_mut().skip(1) {
            packed &= l.pack_bf16(&[(0, l.inputs)]);
        }
        packed &= self.edge_propagator.pack_bf16(&[(0, h)]);
        if !packed {
            let _ = self.set_precision(Precision::F32);
            return Err(GraphError::Precision(format!(
                "bf16 takes layers at most {} inputs wide; this model's are wider",
                crate::bf16::MAX_INPUTS
            )));
        }
        Ok(())
    }

    /// The precision the dense layers run at.
    pub fn precision(&self) -> Precision {
        let mut layers = self.node_encoder.layers.iter().chain(&self.edge_encoder.layers).chain(&self.predictor.layers);
        let packed = layers.any(Linear::is_bf16) || self.edge_propagator.is_bf16() || self.node_propagator.is_bf16();
        if packed { Precision::Bf16 } else { Precision::F32 }
    }

    /// The tensors by state_dict name, in [`Self::expected_tensors`] order.
    pub fn named(&self) -> Vec<(String, &[f32])> {
        let mut out: Vec<(String, &[f32])> = Vec::new();
        for (prefix, mlp) in
            [("node_encoder", &self.node_encoder), ("edge_encoder", &self.edge_encoder), ("predictor", &self.predictor)]
        {
            for (name, layer) in mlp_names(prefix, mlp.layers.len()).into_iter().zip(&mlp.layers) {
                out.push((format!("{name}.weight"), &layer.weight));
                out.push((format!("{name}.bias"), &layer.bias));
            }
        }
        for (name, layer) in [("edge_propagator", &self.edge_propagator), ("node_propagator", &self.node_propagator)] {
            out.push((format!("{name}.weight"), &layer.weight));
            out.push((format!("{name}.bias"), &layer.bias));
        }
        out
    }

    /// Writes the weights and config as safetensors that both this crate and
    /// `dexwm_py.model.load` read.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let format = |reason: String| GraphError::Format { path: path.to_path_buf(), reason };
        let shapes: HashMap<String, Vec<usize>> = Self::expected_tensors(&self.config).into_iter().collect();
        let bytes: Vec<(String, Vec<u8>)> =
            self.named().into_iter().map(|(n, v)| (n, v.iter().flat_map(|x| x.to_le_bytes()).collect())).collect();
        let mut views = Vec::with_capacity(bytes.len());
        for (name, data) in &bytes {
            let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shapes[name].clone(), data)
                .map_err(|e| format(e.to_string()))?;
            views.push((name.clone(), view));
        }
        let config = serde_json::to_string(&self.config).map_err(|e| format(e.to_string()))?;
        let meta = HashMap::from([("dexwm_config".to_string(), config)]);
        safetensors::serialize_to_file(views, Some(meta), path).map_err(|e| format(e.to_string()))
    }

    /// A network with deterministic pseudo-random weights (uniform ±1/√fan_in), for tests and benchmarks.
    pub fn random(config: DpiConfig, seed: u64) -> Self {
        let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
        };
        let mut values = HashMap::new();
        for (name, shape) in Self::expected_tensors(&config) {
            let fan_in = if shape.len() == 2 { shape[1] } else { config.hidden } as f32;
            let n: usize = shape.iter().product();
            values.insert(name, (0..n).map(|_| next() / fan_in.sqrt()).collect());
        }
        Self::from_named(config, &mut values)
    }

    /// The dense products of one forward pass with `object` + `hand` particles
    /// and `edges` edges, as (rows, inputs, outputs), in the order
    /// [`Self::step_into`] runs them (propagation's first step skips the effect
    /// products: the effects start at zero).
    pub fn dense_shapes(&self, object: usize, hand: usize, edges: usize) -> Vec<(usize, usize, usize)> {
        let (n, e, h) = (object + hand, edges, self.config.hidden);
        let layer = |rows: usize, l: &Linear| (rows, l.inputs, l.outputs);
        let mut out: Vec<_> = self.node_encoder.layers.iter().map(|l| layer(n, l)).collect();
        let w1 = self.edge_encoder.layers[0].outputs;
        out.extend([(n, NODE_INPUTS, w1), (n, NODE_INPUTS, w1), (e, 4, w1)]);
        out.extend(self.edge_encoder.layers.iter().skip(1).map(|l| layer(e, l)));
        out.extend([(e, h, h), (n, h, h)]);
        for step in 0..self.config.propagation_steps {
            if step > 0 {
                out.extend([(n, h, h), (n, h, h)]);
            }
            out.push((n, h, h));
        }
        out.extend(self.predictor.layers.iter().map(|l| layer(object, l)));
        out
    }

    /// Multiply-adds of the dense layers of one forward pass ([`Self::dense_shapes`]).
    pub fn multiply_adds(&self, object: usize, hand: usize, edges: usize) -> u64 {
        self.dense_shapes(object, hand, edges).iter().map(|&(r, k, m)| (r * k * m) as u64).sum()
    }

    /// Edges of the last [`Self::step_into`] on `ws`.
    pub fn last_edges<'w>(&self, ws: &'w Workspace) -> &'w Edges {
        &ws.edges
    }

    /// One model step: the object's next positions given object and hand
    /// particles and the hand's displacement (`hand_action`, one per hand particle).
    pub fn step(&self, object: &[[f32; 3]], hand: &[[f32; 3]], hand_action: &[[f32; 3]]) -> Result<Vec<[f32; 3]>> {
        let mut ws = Workspace::default();
        let mut out = vec![[0.0; 3]; object.len()];
        self.check_inputs(object, hand, hand_action)?;
        self.step_into(object, hand, hand_action, &mut ws, &mut out);
        Ok(out)
    }

    fn check_inputs(&self, object: &[[f32; 3]], hand: &[[f32; 3]], hand_action: &[[f32; 3]]) -> Result<()> {
        if hand.len() != hand_action.len() {
            return Err(GraphError::Input(format!(
                "{} hand particles but {} hand displacements",
                hand.len(),
                hand_action.len()
            )));
        }
        for (what, v) in [("object", object), ("hand", hand), ("hand action", hand_action)] {
            if let Some(i) = v.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
                return Err(GraphError::Input(format!("{what} particle {i} is not finite: {:?}", v[i])));
            }
        }
        Ok(())
    }

    /// [`Self::step`] into caller-owned buffers (inputs assumed checked).
    pub fn step_into(
        &self,
        object: &[[f32; 3]],
        hand: &[[f32; 3]],
        hand_action: &[[f32; 3]],
        ws: &mut Workspace,
        out: &mut [[f32; 3]],
    ) {
        self.step_with(object, hand, hand_action, None, ws, out);
    }

    /// The object-only part of a step from `object`: see [`ObjectCache`].
    pub fn object_cache(&self, object: &[[f32; 3]]) -> ObjectCache {
        let mut ws = Workspace::default();
        self.encode_inputs(object, &[], &[], None, &mut ws);
        let mut message = Vec::new();
        self.object_messages(&mut ws, &mut message);
        // `message` was empty, so it holds exactly one row per object edge.
        ObjectCache { object: object.to_vec(), edges: std::mem::take(&mut ws.edges), message }
    }

    /// Node inputs, edges (object–object first), and the first edge layer's
    /// per-node products with its bias, for all particles and for the object's alone.
    fn encode_inputs(
        &self,
        object: &[[f32; 3]],
        hand: &[[f32; 3]],
        hand_action: &[[f32; 3]],
        start: Option<&ObjectCache>,
        ws: &mut Workspace,
    ) {
        let (no, nh) = (object.len(), hand.len());
        let n = no + nh;
        ws.positions.clear();
        ws.positions.extend_from_slice(object);
        ws.positions.extend_from_slice(hand);
        ws.is_hand.clear();
        ws.is_hand.extend((0..n).map(|i| i >= no));
        let node_in = grow(&mut ws.node_in, n * NODE_INPUTS);
        node_inputs(object, hand, hand_action, self.config.length_scale, node_in);
        radius_graph(
            &ws.positions,
            &ws.is_hand,
            self.config.radius_inner,
            self.config.radius_outer,
            self.config.max_neighbors,
            &mut ws.graph,
            &mut ws.edges,
        );
        // The object's edges (identical to the cache's, which was built from the same positions).
        ws.object_edges = object_edges_first(&mut ws.edges, &ws.is_hand, &mut ws.edges_rest);
        // Each part grouped by target, so that the message scatter sums each target's run in registers.
        let e = ws.edges.len();
        group_by_target(&mut ws.edges, 0..ws.object_edges, n, &mut ws.graph);
        group_by_target(&mut ws.edges, ws.object_edges..e, n, &mut ws.graph);
        debug_assert!(start.is_none_or(|c| c.edges.len() == ws.object_edges));
        // Edge encoder, first layer split over [source input, target input, attributes]:
        // per-node products here, gathered per edge in `edge_messages`.
        let first = &self.edge_encoder.layers[0];
        let w1 = first.outputs;
        matmul_wt(grow(&mut ws.proj_a, n * w1), &ws.node_in, n, WeightBlock::of(first, 0, NODE_INPUTS), false);
        matmul_wt(
            grow(&mut ws.proj_b, n * w1),
            &ws.node_in,
            n,
            WeightBlock::of(first, NODE_INPUTS, NODE_INPUTS),
            false,
        );
        // The bias rides on the source-side products (one row per node, not per edge).
        add_bias(&mut ws.proj_a[..n * w1], &first.bias, false);
        // The same for the object alone (its rows of the inputs), unless a cache has its messages.
        if start.is_none() {
            let (a, b) = (grow(&mut ws.object_proj_a, no * w1), grow(&mut ws.object_proj_b, no * w1));
            let x = &ws.node_in[..no * NODE_INPUTS];
            matmul_wt(a, x, no, WeightBlock::of(first, 0, NODE_INPUTS), false);
            matmul_wt(b, x, no, WeightBlock::of(first, NODE_INPUTS, NODE_INPUTS), false);
            add_bias(a, &first.bias, false);
        }
    }

    /// The messages' edge part of the object's edges, from its own products (so
    /// that a cache and a step compute them alike), into `out`.
    fn object_messages(&self, ws: &mut Workspace, out: &mut Vec<f32>) {
        let (a, b) = (std::mem::take(&mut ws.object_proj_a), std::mem::take(&mut ws.object_proj_b));
        self.edge_messages(ws, 0..ws.object_edges, (&a, &b), out);
        (ws.object_proj_a, ws.object_proj_b) = (a, b);
    }

    /// The edge-code part of the messages of edges `range` (the edge encoder, then
    /// the propagator's edge block), into `out` (one row per edge of the range).
    fn edge_messages(
        &self,
        ws: &mut Workspace,
        range: std::ops::Range<usize>,
        proj: (&[f32], &[f32]),
        out: &mut Vec<f32>,
    ) {
        let h = self.config.hidden;
        let first = &self.edge_encoder.layers[0];
        let w1 = first.outputs;
        let relu = self.edge_encoder.layers.len() > 1 || self.edge_encoder.final_relu;
        let out = grow(out, range.len() * h);
        // In blocks of edges, so that the encoder's intermediate rows stay in the core's
        // cache and only the messages go out to memory.
        for (block, dst) in range.clone().step_by(EDGE_BLOCK).zip(out.chunks_mut(EDGE_BLOCK * h)) {
            let rows = block..(block + EDGE_BLOCK).min(range.end);
            let e = rows.len();
            let attr = grow(&mut ws.edge_attr, e * 4);
            for (row, k) in attr.chunks_exact_mut(4).zip(rows.clone()) {
                let (s, t) = (ws.edges.source[k] as usize, ws.edges.target[k] as usize);
                let r = ws.edges.radius[k];
                let (ps, pt) = (ws.positions[s], ws.positions[t]);
                let d = [(pt[0] - ps[0]) / r, (pt[1] - ps[1]) / r, (pt[2] - ps[2]) / r];
                row.copy_from_slice(&[d[0], d[1], d[2], (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()]);
            }
            let edge_h = grow(&mut ws.edge_h, e * w1);
            matmul_wt(edge_h, &ws.edge_attr, e, WeightBlock::of(first, 2 * NODE_INPUTS, 4), false);
            let endpoints = (&ws.edges.source[rows.clone()], &ws.edges.target[rows]);
            add_endpoint_rows(edge_h, proj.0, proj.1, endpoints, w1, relu);
            let edge_code = self.edge_encoder.forward_from(1, &ws.edge_h[..e * w1], e, &mut ws.ping, &mut ws.pong);
            // The edge-code part of every message is the same at each propagation step: once.
            matmul_wt(dst, edge_code, e, WeightBlock::of(&self.edge_propagator, 0, h), false);
        }
    }

    /// One step, taking the first step's shared work from `start` when given.
    fn step_with(
        &self,
        object: &[[f32; 3]],
        hand: &[[f32; 3]],
        hand_action: &[[f32; 3]],
        start: Option<&ObjectCache>,
        ws: &mut Workspace,
        out: &mut [[f32; 3]],
    ) {
        let h = self.config.hidden;
        let (no, n) = (object.len(), object.len() + hand.len());
        self.encode_inputs(object, hand, hand_action, start, ws);
        let (e, e_object) = (ws.edges.len(), ws.object_edges);
        // Node encoder.
        let code = self.node_encoder.forward_from(0, &ws.node_in[..n * NODE_INPUTS], n, &mut ws.ping, &mut ws.pong);
        grow(&mut ws.node_code, n * h).copy_from_slice(code);
        // Messages' edge parts: the object's edges from the cache or computed, then the rest.
        let (mut own, a, b) =
            (std::mem::take(&mut ws.edge_message), std::mem::take(&mut ws.proj_a), std::mem::take(&mut ws.proj_b));
        self.edge_messages(ws, e_object..e, (&a, &b), &mut own);
        (ws.edge_message, ws.proj_a, ws.proj_b) = (own, a, b);
        if start.is_none() {
            let mut object_message = std::mem::take(&mut ws.object_message);
            self.object_messages(ws, &mut object_message);
            ws.object_message = object_message;
        }
        let object_message = match start {
            Some(cache) => &cache.message[..e_object * h],
            None => &ws.object_message[..e_object * h],
        };
        let wm = &self.edge_propagator;
        // Likewise the node-code part of the node update.
        let wu = &self.node_propagator;
        matmul_wt(grow(&mut ws.code_update, n * h), &ws.node_code, n, WeightBlock::of(wu, 0, h), false);

        let effect = grow(&mut ws.effect, n * h);
        effect.fill(0.0);
        for step in 0..self.config.propagation_steps {
            let recv = grow(&mut ws.recv, n * h);
            let send = grow(&mut ws.send, n * h);
            if step == 0 {
                recv.fill(0.0);
                send.fill(0.0);
            } else {
                matmul_wt(recv, &ws.effect, n, WeightBlock::of(wm, h, h), false);
                matmul_wt(send, &ws.effect, n, WeightBlock::of(wm, 2 * h, h), false);
            }
            // Likewise the message bias, on the receivers' products.
            add_bias(recv, &wm.bias, false);
            let agg = grow(&mut ws.agg, n * h);
            agg.fill(0.0);
            let (source, target) = (&ws.edges.source, &ws.edges.target);
            let objects = (&source[..e_object], &target[..e_object]);
            scatter_relu_messages(agg, object_message, &ws.recv, &ws.send, objects, h);
            let rest = (&source[e_object..e], &target[e_object..e]);
            scatter_relu_messages(agg, &ws.edge_message[..(e - e_object) * h], &ws.recv, &ws.send, rest, h);
            let next = grow(&mut ws.next_effect, n * h);
            next.copy_from_slice(&ws.code_update[..n * h]);
            matmul_wt(next, &ws.agg, n, WeightBlock::of(wu, h, h), true);
            add_bias(next, &wu.bias, !self.config.residual);
            if self.config.residual {
                for (v, prev) in next.iter_mut().zip(&ws.effect[..n * h]) {
                    *v = (*v + prev).max(0.0);
                }
            }
            std::mem::swap(&mut ws.effect, &mut ws.next_effect);
        }
        // Displacement head on the object particles only (they are the first rows).
        let delta = self.predictor.forward_from(0, &ws.effect[..no * h], no, &mut ws.delta_a, &mut ws.delta_b);
        let inv = 1.0 / self.config.length_scale;
        for i in 0..no {
            out[i] = [
                object[i][0] + delta[i * 3] * inv,
                object[i][1] + delta[i * 3 + 1] * inv,
                object[i][2] + delta[i * 3 + 2] * inv,
            ];
        }
        if self.config.rigid_planar {
            crate::rigid::project_planar_rigid(object, &mut out[..no]);
        }
    }

    /// Rolls out `steps` model steps from (object, hand) with one hand
    /// displacement field per step (`actions`: `steps × hand.len()` points).
    /// Returns the object particles after every step (`steps × object.len()`).
    pub fn rollout(
        &self,
        object: &[[f32; 3]],
        hand: &[[f32; 3]],
        actions: &[[f32; 3]],
        steps: usize,
    ) -> Result<Vec<[f32; 3]>> {
        let mut out = vec![[0.0; 3]; steps * object.len()];
        self.rollout_in(object, hand, actions, steps, None, &mut Workspace::default(), &mut out)?;
        Ok(out)
    }

    /// [`Self::rollout`] into caller-owned buffers (`out`: `steps × object.len()` points),
    /// reusing `ws` so that repeated rollouts (a planner's candidates) do not allocate.
    /// `shared` is [`Self::object_cache`] of `object`, for callers that roll out from
    /// one object many times (`None`: computed here).
    #[allow(clippy::too_many_arguments)]
    pub fn rollout_in(
        &self,
        object: &[[f32; 3]],
        hand: &[[f32; 3]],
        actions: &[[f32; 3]],
        steps: usize,
        shared: Option<&ObjectCache>,
        ws: &mut Workspace,
        out: &mut [[f32; 3]],
    ) -> Result<()> {
        self.rollout_in_with(object, hand, actions, steps, shared, ws, out, |_, _, _| {})
    }

    /// [`Self::rollout_in`] with `after_step(object, hand, next)` called after each
    /// model step, before the next step reads it: `object` and `hand` are the
    /// particles the step started from, `next` its predicted object particles,
    /// which the hook may change (the planner's motion gate holds clay that no
    /// hand particle is near).
    #[allow(clippy::too_many_arguments)]
    pub fn rollout_in_with(
        &self,
        object: &[[f32; 3]],
        hand: &[[f32; 3]],
        actions: &[[f32; 3]],
        steps: usize,
        shared: Option<&ObjectCache>,
        ws: &mut Workspace,
        out: &mut [[f32; 3]],
        after_step: impl FnMut(&[[f32; 3]], &[[f32; 3]], &mut [[f32; 3]]),
    ) -> Result<()> {
        if actions.len() != steps * hand.len() {
            return Err(GraphError::Input(format!(
                "actions hold {} points; {steps} steps of {} hand particles need {}",
                actions.len(),
                hand.len(),
                steps * hand.len()
            )));
        }
        if out.len() != steps * object.len() {
            return Err(GraphError::Input(format!(
                "the output holds {} points; {steps} steps of {} object particles need {}",
                out.len(),
                object.len(),
                steps * object.len()
            )));
        }
        self.check_rollout(object, hand, actions)?;
        if let Some(cache) = shared
            && cache.object != object
        {
            return Err(GraphError::Input("the object cache was built for other object particles".into()));
        }
        // Whether shared or not, the object part is computed the same way, so a rollout
        // equals its entry in a batch bit for bit.
        self.rollout_into(object, hand, shared, actions, steps, ws, out, after_step);
        Ok(())
    }

    /// Checks the start state and every action of a rollout (lengths checked by the caller).
    fn check_rollout(&self, object: &[[f32; 3]], hand: &[[f32; 3]], actions: &[[f32; 3]]) -> Result<()> {
        self.check_inputs(object, hand, &actions[..hand.len().min(actions.len())])?;
        if let Some(i) = actions.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
            return Err(GraphError::Input(format!("action point {i} is not finite: {:?}", actions[i])));
        }
        Ok(())
    }

    /// Rolls out from (object, hand), the first step's object part from `shared` when given;
    /// `after_step` as in [`Self::rollout_in_with`].
    #[allow(clippy::too_many_arguments)]
    fn rollout_into(
        &self,
        object: &[[f32; 3]],
        hand: &[[f32; 3]],
        shared: Option<&ObjectCache>,
        actions: &[[f32; 3]],
        steps: usize,
        ws: &mut Workspace,
        out: &mut [[f32; 3]],
        mut after_step: impl FnMut(&[[f32; 3]], &[[f32; 3]], &mut [[f32; 3]]),
    ) {
        let (no, nh) = (object.len(), hand.len());
        // The rolled state lives in the workspace, so batched rollouts do not allocate per rollout.
        let (mut obj, mut hnd) = (std::mem::take(&mut ws.roll_object), std::mem::take(&mut ws.roll_hand));
        obj.clear();
        obj.extend_from_slice(object);
        hnd.clear();
        hnd.extend_from_slice(hand);
        for t in 0..steps {
            let a = &actions[t * nh..(t + 1) * nh];
            let dst = &mut out[t * no..(t + 1) * no];
            self.step_with(&obj, &hnd, a, if t == 0 { shared } else { None }, ws, dst);
            after_step(&obj, &hnd, dst);
            obj.copy_from_slice(dst);
            for (p, d) in hnd.iter_mut().zip(a) {
                for k in 0..3 {
                    p[k] += d[k];
                }
            }
        }
        (ws.roll_object, ws.roll_hand) = (obj, hnd);
    }

    /// Many rollouts from one start state, in parallel: `actions` holds
    /// `batch × steps × hand.len()` points; returns `batch × steps × object.len()`.
    /// Each rollout equals [`Self::rollout`] of its actions, whatever the thread count.
    pub fn rollout_batch(
        &self,
        object: &[[f32; 3]],
        hand: &[[f32; 3]],
        actions: &[[f32; 3]],
        steps: usize,
    ) -> Result<Vec<[f32; 3]>> {
        let per = steps * hand.len();
        if per == 0 || !actions.len().is_multiple_of(per) {
            return Err(GraphError::Input(format!(
                "actions hold {} points, not a multiple of {steps} steps × {} hand particles",
                actions.len(),
                hand.len()
            )));
        }
        self.check_rollout(object, hand, actions)?;
        let batch = actions.len() / per;
        let mut out = vec![[0.0; 3]; batch * steps * object.len()];
        let shared = self.object_cache(object);
        out.par_chunks_mut(steps * object.len()).zip(actions.par_chunks(per)).for_each_init(
            Workspace::default,
            |ws, (dst, a)| {
                self.rollout_into(object, hand, Some(&shared), a, steps, ws, dst, |_, _, _| {});
            },
        );
        Ok(out)
    }
}

/// Reorders `edges` (stably) so that edges between two object particles come
/// first, and returns how many there are; `rest` is scratch.
fn object_edges_first(edges: &mut Edges, is_hand: &[bool], rest: &mut Edges) -> usize {
    rest.source.clear();
    rest.target.clear();
    rest.radius.clear();
    let mut kept = 0;
    for k in 0..edges.len() {
        let (s, t, r) = (edges.source[k], edges.target[k], edges.radius[k]);
        if !is_hand[s as usize] && !is_hand[t as usize] {
            (edges.source[kept], edges.target[kept], edges.radius[kept]) = (s, t, r);
            kept += 1;
        } else {
            rest.source.push(s);
            rest.target.push(t);
            rest.radius.push(r);
        }
    }
    edges.source.truncate(kept);
    edges.target.truncate(kept);
    edges.radius.truncate(kept);
    edges.source.extend_from_slice(&rest.source);
    edges.target.extend_from_slice(&rest.target);
    edges.radius.extend_from_slice(&rest.radius);
    kept
}
