//! The world model's hyperparameters, stored with the weights.

use serde::{Deserialize, Serialize};

/// DPI-Net as the paper's authors configure it; departures are explicit options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DpiConfig {
    /// Width of the encoders, messages and effects (150).
    pub hidden: usize,
    /// Linear layers per MLP (3: in → h → h → out).
    pub mlp_layers: usize,
    /// Propagation steps with shared weights (3).
    pub propagation_steps: usize,
    /// Radius of edges within a group (object–object, hand–hand), m.
    pub radius_inner: f32,
    /// Radius of edges between object and hand, both directions, m.
    pub radius_outer: f32,
    /// Keep at most this many nearest incoming edges per particle from its own
    /// group (`None`: all); edges between the object and the hand are all kept.
    pub max_neighbors: Option<usize>,
    /// Add the previous effect in the node update (the original DPI-Net; off in the authors' code).
    pub residual: bool,
    /// Units of the network's lengths per metre: offsets and actions are multiplied by it on the
    /// way in and displacements divided by it on the way out (1: raw metres, as the authors; 100:
    /// centimetres, which trains faster from scratch). Graph radii stay in metres.
    pub length_scale: f32,
    /// The object is one rigid body upright on the table (the pushing box): each step's
    /// predicted particles are replaced by the planar rigid motion that fits them best
    /// ([`crate::project_planar_rigid`]). Off for clay. A departure from the authors, whose
    /// rigid head predicts the motion from the mean object effect.
    pub rigid_planar: bool,
}

impl Default for DpiConfig {
    fn default() -> Self {
        Self::reshaping()
    }
}

impl DpiConfig {
    /// Plasticine reshaping: inner 0.025 m, outer 0.04 m.
    pub fn reshaping() -> Self {
        Self {
            hidden: 150,
            mlp_layers: 3,
            propagation_steps: 3,
            radius_inner: 0.025,
            radius_outer: 0.04,
            max_neighbors: None,
            residual: false,
            length_scale: 1.0,
            rigid_planar: false,
        }
    }

    /// Object pushing: 0.04 m for both graphs, the box moved as one rigid body ([`Self::rigid_planar`]).
    pub fn pushing() -> Self {
        Self { radius_inner: 0.04, rigid_planar: true, ..Self::reshaping() }
    }

    /// Refuses sizes that make no model.
    pub fn validate(&self) -> Result<(), crate::GraphError> {
        if self.hidden == 0 || self.mlp_layers < 2 || self.propagation_steps == 0 {
            return Err(crate::GraphError::Config(format!(
                "hidden {} / mlp_layers {} / propagation_steps {} must be at least 1 / 2 / 1",
                self.hidden, self.mlp_layers, self.propagation_steps
            )));
        }
        if !(self.radius_inner > 0.0
            && self.radius_outer > 0.0
            && self.radius_inner.is_finite()
            && self.radius_outer.is_finite())
        {
            return Err(crate::GraphError::Config(format!(
                "radii must be positive, got {} and {}",
                self.radius_inner, self.radius_outer
            )));
        }
        Ok(())
    }
}
