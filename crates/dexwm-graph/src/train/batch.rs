//! Scenes gathered into one step's inputs: the node features, positions and
//! radius graph of each scene, as `DpiNet::step` builds them, side by side as
//! one disjoint graph (`dexwm_py.model.DPINet.step_batch` does the same in
//! Python).

use super::{StepInputs, TrainGraph};
use crate::config::DpiConfig;
use crate::graph::{Edges, GraphScratch, radius_graph};
use crate::model::{NODE_INPUTS, node_inputs};

/// The inputs of one training step over several scenes.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    /// Node features, 7 per particle.
    pub node_in: Vec<f32>,
    /// Positions, 3 per particle.
    pub positions: Vec<f32>,
    /// Edges within each scene, numbered over the batch.
    pub edges: Edges,
    /// The object rows of every scene, in order: the rows whose motion a step predicts.
    pub object_rows: Vec<u32>,
    scratch: GraphScratch,
}

impl Batch {
    /// An empty batch.
    pub fn new() -> Self {
        Self::default()
    }

    /// Particles so far.
    pub fn particles(&self) -> usize {
        self.positions.len() / 3
    }

    /// Adds a scene: object and hand particles and the hand's displacement
    /// (one per hand particle), with the graph `config` asks for.
    pub fn push(&mut self, config: &DpiConfig, object: &[[f32; 3]], hand: &[[f32; 3]], hand_action: &[[f32; 3]]) {
        let first = self.particles() as u32;
        let n = object.len() + hand.len();
        let start = self.node_in.len();
        self.node_in.resize(start + n * NODE_INPUTS, 0.0);
        node_inputs(object, hand, hand_action, config.length_scale, &mut self.node_in[start..]);
        let all: Vec<[f32; 3]> = object.iter().chain(hand).copied().collect();
        let is_hand: Vec<bool> = (0..n).map(|i| i >= object.len()).collect();
        let mut edges = Edges::default();
        radius_graph(
            &all,
            &is_hand,
            config.radius_inner,
            config.radius_outer,
            config.max_neighbors,
            &mut self.scratch,
            &mut edges,
        );
        self.edges.source.extend(edges.source.iter().map(|&i| i + first));
        self.edges.target.extend(edges.target.iter().map(|&i| i + first));
        self.edges.radius.extend(&edges.radius);
        self.object_rows.extend(first..first + object.len() as u32);
        self.positions.extend(all.iter().flatten());
    }

    /// The batch as a step's inputs.
    pub fn inputs(&self) -> StepInputs<'_, f32> {
        StepInputs {
            node_in: &self.node_in,
            positions: &self.positions,
            graph: TrainGraph { source: &self.edges.source, target: &self.edges.target, radius: &self.edges.radius },
            object_rows: &self.object_rows,
        }
    }
}
