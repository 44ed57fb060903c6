//! dexwm-graph from Python: `WorldModel` (DPI-Net inference) and `radius_graph`.

use crate::convert::{f32_array, points};
use crate::errors::graph_err;
use dexwm_graph as graph;
use numpy::IntoPyArray;
use numpy::ndarray::{Array1, Array2, Array3, Array4};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::path::PathBuf;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<WorldModel>()?;
    m.add_function(wrap_pyfunction!(radius_graph, m)?)?;
    Ok(())
}

/// The edges of `positions` `(N, 3)` with groups `is_hand` `(N,)` bool: within a group
/// closer than `radius_inner`, between groups closer than `radius_outer` (both
/// directions), no self-loops, sorted by (source, target). Returns
/// `(source, target, radius)` as int64, int64, float32 arrays.
#[pyfunction]
#[pyo3(signature = (positions, is_hand, radius_inner, radius_outer, max_neighbors = None))]
fn radius_graph<'py>(
    py: Python<'py>,
    positions: &Bound<'py, PyAny>,
    is_hand: Vec<bool>,
    radius_inner: f32,
    radius_outer: f32,
    max_neighbors: Option<usize>,
) -> PyResult<(Py<PyAny>, Py<PyAny>, Py<PyAny>)> {
    let pts = points(positions, "positions", None)?;
    if is_hand.len() != pts.len() {
        return Err(PyValueError::new_err(format!(
            "is_hand: expected shape ({},), got ({},)",
            pts.len(),
            is_hand.len()
        )));
    }
    let mut edges = graph::Edges::default();
    py.detach(|| {
        graph::radius_graph(
            &pts,
            &is_hand,
            radius_inner,
            radius_outer,
            max_neighbors,
            &mut graph::GraphScratch::default(),
            &mut edges,
        )
    });
    let to_i64 = |v: &[u32]| Array1::from_iter(v.iter().map(|&i| i as i64)).into_pyarray(py).into_any().unbind();
    Ok((to_i64(&edges.source), to_i64(&edges.target), edges.radius.into_pyarray(py).into_any().unbind()))
}

/// A trained DPI-Net world model loaded from safetensors (written by `dexwm_py.model.save`).
#[pyclass(module = "dexwm_py", frozen)]
pub struct WorldModel {
    inner: graph::DpiNet,
    /// The safetensors file it was read from: its pickled form.
    bytes: Vec<u8>,
}

fn out3(py: Python<'_>, rows: usize, v: Vec<[f32; 3]>) -> PyResult<Py<PyAny>> {
    let a = Array2::from_shape_vec((rows, 3), v.into_flattened()).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(a.into_pyarray(py).into_any().unbind())
}

impl WorldModel {
    /// The Rust model.
    pub fn inner(&self) -> &graph::DpiNet {
        &self.inner
    }
}

#[pymethods]
impl WorldModel {
    /// `WorldModel(path)` loads a safetensors file; `WorldModel(data=bytes)` reads its contents;
    /// `precision` is "f32" or "bf16" (CPUs with AVX512_BF16).
    #[new]
    #[pyo3(signature = (path = None, data = None, precision = "f32"))]
    fn new(py: Python<'_>, path: Option<PathBuf>, data: Option<Vec<u8>>, precision: &str) -> PyResult<Self> {
        let model = match (path, data) {
            (Some(path), None) => Self::load(py, path)?,
            (None, Some(bytes)) => {
                let inner =
                    graph::DpiNet::from_safetensors(&bytes, std::path::Path::new("<bytes>")).map_err(graph_err)?;
                Self { inner, bytes }
            }
            _ => return Err(PyValueError::new_err("WorldModel: give either a path or data=")),
        };
        model.with_precision(precision)
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let py = slf.py();
        let data = pyo3::types::PyBytes::new(py, &slf.get().bytes);
        let precision = slf.get().inner.precision().to_string();
        Ok((slf.get_type().into_any(), (None::<&str>, data, precision).into_pyobject(py)?.into_any()))
    }

    /// Loads weights and config.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let bytes =
            std::fs::read(&path).map_err(|source| graph_err(graph::GraphError::Io { path: path.clone(), source }))?;
        let inner = py.detach(|| graph::DpiNet::from_safetensors(&bytes, &path)).map_err(graph_err)?;
        Ok(Self { inner, bytes })
    }

    /// What the dense layers compute in: "f32" or "bf16".
    #[getter]
    fn precision(&self) -> String {
        self.inner.precision().to_string()
    }

    /// The same model at `precision` ("f32", or "bf16" where the CPU has
    /// AVX512_BF16: bf16 weights and activations, f32 sums).
    fn with_precision(&self, precision: &str) -> PyResult<Self> {
        let p: graph::Precision =
            precision.parse().map_err(|e: graph::GraphError| PyValueError::new_err(e.to_string()))?;
        let mut inner = self.inner.clone();
        inner.set_precision(p).map_err(graph_err)?;
        Ok(Self { inner, bytes: self.bytes.clone() })
    }

    /// The hyperparameters as a dict.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Py<PyAny>> {
        crate::convert::from_json(py, &serde_json::to_value(&self.inner.config).unwrap_or_default())
    }

    /// One step: next object positions `(No, 3)` from object `(No, 3)`, hand `(Nh, 3)`, hand displacement `(Nh, 3)`.
    fn step<'py>(
        &self,
        py: Python<'py>,
        object: &Bound<'py, PyAny>,
        hand: &Bound<'py, PyAny>,
        hand_action: &Bound<'py, PyAny>,
    ) -> PyResult<Py<PyAny>> {
        let (o, h) = (points(object, "object", None)?, points(hand, "hand", None)?);
        let a = points(hand_action, "hand_action", Some(h.len()))?;
        let next = py.detach(|| self.inner.step(&o, &h, &a)).map_err(graph_err)?;
        out3(py, o.len(), next)
    }

    /// A rollout: `actions` `(H, Nh, 3)`; returns object positions after each step `(H, No, 3)`.
    /// With `motion_gate` (m), each step holds the object particles farther than it from every
    /// hand particle, as the planner predicts with `[planner] motion_gate`.
    #[pyo3(signature = (object, hand, actions, motion_gate = None))]
    fn rollout<'py>(
        &self,
        py: Python<'py>,
        object: &Bound<'py, PyAny>,
        hand: &Bound<'py, PyAny>,
        actions: &Bound<'py, PyAny>,
        motion_gate: Option<f32>,
    ) -> PyResult<Py<PyAny>> {
        let (o, h) = (points(object, "object", None)?, points(hand, "hand", None)?);
        let (shape, a) = f32_array(actions, "actions", &[None, Some(h.len()), Some(3)])?;
        let acts = a.as_chunks::<3>().0.to_vec();
        if let Some(g) = motion_gate {
            dexwm_graph::gate::check_gate(g).map_err(graph_err)?;
        }
        let out = py
            .detach(|| {
                let mut out = vec![[0.0; 3]; shape[0] * o.len()];
                let mut ws = dexwm_graph::Workspace::default();
                let gate = dexwm_graph::gate::hook(motion_gate);
                self.inner.rollout_in_with(&o, &h, &acts, shape[0], None, &mut ws, &mut out, gate).map(|()| out)
            })
            .map_err(graph_err)?;
        let arr = Array3::from_shape_vec((shape[0], o.len(), 3), out.into_flattened())
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(arr.into_pyarray(py).into_any().unbind())
    }

    /// Many rollouts in parallel: `actions` `(B, H, Nh, 3)`; returns `(B, H, No, 3)`.
    fn rollout_batch<'py>(
        &self,
        py: Python<'py>,
        object: &Bound<'py, PyAny>,
        hand: &Bound<'py, PyAny>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<Py<PyAny>> {
        let (o, h) = (points(object, "object", None)?, points(hand, "hand", None)?);
        let (shape, a) = f32_array(actions, "actions", &[None, None, Some(h.len()), Some(3)])?;
        let acts = a.as_chunks::<3>().0.to_vec();
        let out = crate::threads::run(py, || self.inner.rollout_batch(&o, &h, &acts, shape[1]))?.map_err(graph_err)?;
        let arr = Array4::from_shape_vec((shape[0], shape[1], o.len(), 3), out.into_flattened())
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(arr.into_pyarray(py).into_any().unbind())
    }

    /// Multiply-adds of the dense layers of one forward pass with this many
    /// object and hand particles and edges.
    fn multiply_adds(&self, object: usize, hand: usize, edges: usize) -> u64 {
        self.inner.multiply_adds(object, hand, edges)
    }
}
