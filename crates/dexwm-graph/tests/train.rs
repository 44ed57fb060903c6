//! The training passes: the forward pass against the inference model, every
//! gradient against central finite differences in f64, results independent of
//! the thread count, and inputs refused with a message.
#![allow(clippy::unwrap_used)]

use dexwm_graph::train::{self, Batch, StepInputs, TrainGraph, Weights};
use dexwm_graph::{DpiConfig, DpiNet, Edges, GraphError};
use rand::{RngExt, SeedableRng};

/// Object particles in a block on the table and hand particles just above it.
fn scene(seed: u64, no: usize, nh: usize) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut pick = |n: usize, lo: [f32; 3], size: [f32; 3]| -> Vec<[f32; 3]> {
        (0..n).map(|_| std::array::from_fn(|c| lo[c] + rng.random::<f32>() * size[c])).collect()
    };
    (pick(no, [-0.025, -0.025, 0.0], [0.05, 0.05, 0.04]), pick(nh, [-0.03, -0.03, 0.035], [0.06, 0.06, 0.02]))
}

fn step_inputs(config: &DpiConfig, object: &[[f32; 3]], hand: &[[f32; 3]], action: &[[f32; 3]]) -> Batch {
    let mut batch = Batch::new();
    batch.push(config, object, hand, action);
    batch
}

fn inputs<'a, T>(step: &'a Batch, node_in: &'a [T], positions: &'a [T], radius: &'a [T]) -> StepInputs<'a, T> {
    StepInputs {
        node_in,
        positions,
        graph: TrainGraph { source: &step.edges.source, target: &step.edges.target, radius },
        object_rows: &step.object_rows,
    }
}

fn action(n: usize) -> Vec<[f32; 3]> {
    (0..n).map(|i| [0.001 * (i % 3) as f32, -0.0005 * (i % 2) as f32, -0.002]).collect()
}

#[test]
fn forward_matches_the_inference_model() {
    for residual in [false, true] {
        let config = DpiConfig { hidden: 32, length_scale: 100.0, residual, ..DpiConfig::reshaping() };
        let net = DpiNet::random(config.clone(), 7);
        let (o, h) = scene(3, 90, 60);
        let a = action(h.len());
        let step = step_inputs(&config, &o, &h, &a);
        let (motion, _) =
            train::forward(Weights::of(&net), inputs(&step, &step.node_in, &step.positions, &step.edges.radius))
                .unwrap();
        let next = net.step(&o, &h, &a).unwrap();
        let mut worst = 0.0f32;
        for (i, p) in o.iter().enumerate() {
            for c in 0..3 {
                let ours = p[c] + motion[3 * i + c] / config.length_scale;
                worst = worst.max((ours - next[i][c]).abs());
            }
        }
        let moved = o.iter().zip(&next).map(|(p, q)| (0..3).map(|c| (p[c] - q[c]).abs()).fold(0.0, f32::max));
        assert!(moved.fold(0.0, f32::max) > 1e-4, "the random model moves the clay");
        assert!(worst < 1e-6, "residual {residual}: training forward differs from inference by {worst} m");
    }
}

/// `Σ weights · motion` for one step in f64, and the gradients the tape gives for it.
struct Probe {
    config: DpiConfig,
    step: Batch,
    tensors: Vec<Vec<f64>>,
    node_in: Vec<f64>,
    positions: Vec<f64>,
    radius: Vec<f64>,
    loss_weights: Vec<f64>,
}

impl Probe {
    fn new(residual: bool) -> Self {
        let config = DpiConfig {
            hidden: 6,
            mlp_layers: 3,
            propagation_steps: 3,
            length_scale: 100.0,
            residual,
            ..DpiConfig::reshaping()
        };
        let net = DpiNet::random(config.clone(), 11);
        let (o, h) = scene(5, 14, 9);
        let step = step_inputs(&config, &o, &h, &action(h.len()));
        assert!(step.edges.len() > 40, "a connected graph: {} edges", step.edges.len());
        let tensors = net.named().into_iter().map(|(_, t)| t.iter().map(|&v| f64::from(v)).collect()).collect();
        let widen = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
        let (node_in, positions, radius) = (widen(&step.node_in), widen(&step.positions), widen(&step.edges.radius));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let loss_weights = (0..3 * o.len()).map(|_| rng.random::<f64>() - 0.5).collect();
        Self { config, step, tensors, node_in, positions, radius, loss_weights }
    }

    fn loss(&self, tensors: &[Vec<f64>], node_in: &[f64], positions: &[f64]) -> f64 {
        let refs: Vec<&[f64]> = tensors.iter().map(Vec::as_slice).collect();
        let weights = Weights::from_tensors(&self.config, &refs).unwrap();
        let (motion, _) = train::forward(weights, inputs(&self.step, node_in, positions, &self.radius)).unwrap();
        motion.iter().zip(&self.loss_weights).map(|(m, w)| m * w).sum()
    }

    fn gradients(&self) -> train::Gradients<f64> {
        let refs: Vec<&[f64]> = self.tensors.iter().map(Vec::as_slice).collect();
        let weights = Weights::from_tensors(&self.config, &refs).unwrap();
        let (_, tape) =
            train::forward(weights, inputs(&self.step, &self.node_in, &self.positions, &self.radius)).unwrap();
        tape.backward(&self.loss_weights).unwrap()
    }
}

fn central_difference(f: impl Fn(f64) -> f64) -> f64 {
    let eps = 1e-6;
    (f(eps) - f(-eps)) / (2.0 * eps)
}

fn assert_close(what: &str, ours: f64, numeric: f64) {
    let err = (ours - numeric).abs();
    assert!(err <= 1e-6 + 1e-5 * numeric.abs(), "{what}: backward {ours:.9e}, finite differences {numeric:.9e}");
}

#[test]
fn every_gradient_matches_finite_differences() {
    for residual in [false, true] {
        let probe = Probe::new(residual);
        let grads = probe.gradients();
        let names = DpiNet::expected_tensors(&probe.config);
        let mut nonzero = 0;
        for (t, (name, _)) in names.iter().enumerate() {
            for i in 0..probe.tensors[t].len() {
                let numeric = central_difference(|eps| {
                    let mut tensors = probe.tensors.clone();
                    tensors[t][i] += eps;
                    probe.loss(&tensors, &probe.node_in, &probe.positions)
                });
                assert_close(&format!("residual {residual}, {name}[{i}]"), grads.weights[t][i], numeric);
                nonzero += usize::from(numeric.abs() > 1e-9);
            }
        }
        for i in 0..probe.node_in.len() {
            let numeric = central_difference(|eps| {
                let mut node_in = probe.node_in.clone();
                node_in[i] += eps;
                probe.loss(&probe.tensors, &node_in, &probe.positions)
            });
            assert_close(&format!("node input {i}"), grads.node_in[i], numeric);
        }
        for i in 0..probe.positions.len() {
            let numeric = central_difference(|eps| {
                let mut positions = probe.positions.clone();
                positions[i] += eps;
                probe.loss(&probe.tensors, &probe.node_in, &positions)
            });
            assert_close(&format!("position {i}"), grads.positions[i], numeric);
        }
        let total: usize = probe.tensors.iter().map(Vec::len).sum();
        assert!(nonzero > total / 2, "most weights matter: {nonzero} of {total}");
        assert!(grads.positions.iter().any(|g| g.abs() > 1e-6), "positions reach the loss through the edges");
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    // Two windows as one graph, with more edges than one chunk of a weight gradient.
    let config = DpiConfig { hidden: 24, length_scale: 100.0, ..DpiConfig::reshaping() };
    let net = DpiNet::random(config.clone(), 2);
    let (o, h) = scene(8, 300, 200);
    let step = step_inputs(&config, &o, &h, &action(h.len()));
    assert!(step.edges.len() > 8192, "{} edges", step.edges.len());
    let g: Vec<f32> = (0..3 * o.len()).map(|i| ((i % 7) as f32 - 3.0) * 1e-3).collect();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| {
            let (motion, tape) =
                train::forward(Weights::of(&net), inputs(&step, &step.node_in, &step.positions, &step.edges.radius))
                    .unwrap();
            (motion, tape.backward(&g).unwrap())
        })
    };
    let (m1, g1) = run(1);
    let (m3, g3) = run(3);
    assert_eq!(m1, m3);
    assert_eq!(g1.weights, g3.weights);
    assert_eq!(g1.node_in, g3.node_in);
    assert_eq!(g1.positions, g3.positions);
}

#[test]
fn edges_in_any_order_give_the_same_gradients() {
    let probe = Probe::new(false);
    let reference = probe.gradients();
    let mut shuffled = Probe::new(false);
    let e = shuffled.step.edges.len();
    let order: Vec<usize> = (0..e).map(|k| (k * 7919) % e).collect();
    let edges = &probe.step.edges;
    shuffled.step.edges = Edges {
        source: order.iter().map(|&k| edges.source[k]).collect(),
        target: order.iter().map(|&k| edges.target[k]).collect(),
        radius: order.iter().map(|&k| edges.radius[k]).collect(),
    };
    shuffled.radius = order.iter().map(|&k| probe.radius[k]).collect();
    let grads = shuffled.gradients();
    for (a, b) in reference.weights.iter().flatten().zip(grads.weights.iter().flatten()) {
        assert!((a - b).abs() <= 1e-12 * (1.0 + a.abs()), "{a} vs {b}");
    }
}

#[test]
fn bad_inputs_are_refused_with_a_message() {
    let config = DpiConfig { hidden: 8, ..DpiConfig::reshaping() };
    let net = DpiNet::random(config.clone(), 1);
    let (o, h) = scene(1, 10, 6);
    let step = step_inputs(&config, &o, &h, &action(h.len()));
    let message = |r: Result<(Vec<f32>, train::Tape<f32>), GraphError>| match r {
        Err(GraphError::Input(m)) => m,
        other => panic!("expected an input error, got {:?}", other.map(|(m, _)| m.len())),
    };
    let short = &step.positions[..step.positions.len() - 3];
    let m = message(train::forward(Weights::of(&net), inputs(&step, &step.node_in, short, &step.edges.radius)));
    assert!(m.contains("positions: expected 16 × 3"), "{m}");
    let mut nan = step.node_in.clone();
    nan[7 * 4 + 2] = f32::NAN;
    let m = message(train::forward(Weights::of(&net), inputs(&step, &nan, &step.positions, &step.edges.radius)));
    assert!(m.contains("node inputs: non-finite value in row 4"), "{m}");
    let mut far = step.clone();
    far.object_rows = vec![0, 99];
    let m = message(train::forward(Weights::of(&net), inputs(&far, &far.node_in, &far.positions, &far.edges.radius)));
    assert!(m.contains("row 99 is beyond the 16 particles"), "{m}");
    far.object_rows = vec![0];
    far.edges.target[0] = 40;
    let m = message(train::forward(Weights::of(&net), inputs(&far, &far.node_in, &far.positions, &far.edges.radius)));
    assert!(m.contains("names a particle beyond the 16"), "{m}");
    let (_, tape) =
        train::forward(Weights::of(&net), inputs(&step, &step.node_in, &step.positions, &step.edges.radius)).unwrap();
    assert!(matches!(tape.backward(&[0.0; 5]), Err(GraphError::Input(m)) if m.contains("expected 10 × 3")));
    let wrong: Vec<&[f32]> = vec![&[0.0; 3]];
    assert!(
        matches!(Weights::from_tensors(&config, &wrong), Err(GraphError::Input(m)) if m.contains("expected 22 tensors"))
    );
}
