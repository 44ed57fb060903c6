//! dexwm-graph's training passes from Python: `dpi_forward` (one DPI-Net step
//! over a batch of graphs, keeping its activations) and `DpiTape.backward`,
//! which `dexwm_py.model` wraps as a `torch.autograd.Function`. float32 for
//! training, float64 for gradient checks.

use crate::errors::graph_err;
use dexwm_graph as graph;
use dexwm_graph::train::{self, Real, StepInputs, TrainGraph, Weights};
use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{Element, IntoPyArray, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<DpiTape>()?;
    m.add_function(wrap_pyfunction!(dpi_forward, m)?)?;
    m.add_function(wrap_pyfunction!(dpi_tensor_names, m)?)?;
    Ok(())
}

fn parse_config(config: &str) -> PyResult<graph::DpiConfig> {
    let c: graph::DpiConfig =
        serde_json::from_str(config).map_err(|e| PyValueError::new_err(format!("config: {e}")))?;
    c.validate().map_err(graph_err)?;
    Ok(c)
}

/// The weight tensors `dpi_forward` takes, in its order: `(name, shape)` per
/// tensor, named as the PyTorch module's `state_dict`. `config` is the JSON
/// of `dexwm_py.model.DpiConfig`.
#[pyfunction]
fn dpi_tensor_names(config: &str) -> PyResult<Vec<(String, Vec<usize>)>> {
    Ok(graph::DpiNet::expected_tensors(&parse_config(config)?))
}

/// A contiguous array of `T` (any shape) as a flat copy, or a message naming it.
fn values<T: Element + Copy>(obj: &Bound<'_, PyAny>, name: &str, dtype: &str) -> PyResult<(Vec<usize>, Vec<T>)> {
    let a = obj.extract::<PyReadonlyArrayDyn<'_, T>>().map_err(|_| {
        let found = obj.getattr("dtype").map(|d| d.to_string()).unwrap_or_else(|_| "not an array".into());
        PyTypeError::new_err(format!("{name}: expected a {dtype} numpy array, got {found}"))
    })?;
    let shape = a.shape().to_vec();
    let flat = a.as_slice().map(<[T]>::to_vec).unwrap_or_else(|_| a.as_array().iter().copied().collect());
    Ok((shape, flat))
}

fn indices(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<u32>> {
    let (_, v) = values::<i64>(obj, name, "int64")?;
    v.iter()
        .enumerate()
        .map(|(i, &x)| {
            u32::try_from(x).map_err(|_| PyValueError::new_err(format!("{name}[{i}] = {x} is not a valid index")))
        })
        .collect()
}

enum AnyTape {
    F32(train::Tape<f32>),
    F64(train::Tape<f64>),
}

/// The activations of one `dpi_forward`, for its backward pass.
#[pyclass(module = "dexwm_py", frozen)]
pub struct DpiTape {
    tape: AnyTape,
    shapes: Vec<Vec<usize>>,
    nodes: usize,
}

fn array<'py, T: Element>(py: Python<'py>, shape: &[usize], v: Vec<T>) -> PyResult<Py<PyAny>> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), v).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(a.into_pyarray(py).into_any().unbind())
}

type Forward = (Py<PyAny>, DpiTape);
/// Gradients of the node inputs, the positions and every weight tensor.
type Backward = (Py<PyAny>, Py<PyAny>, Vec<Py<PyAny>>);

fn forward_as<T: Real + Element>(
    py: Python<'_>,
    config: graph::DpiConfig,
    weights: &[Bound<'_, PyAny>],
    arrays: [&Bound<'_, PyAny>; 3],
    graph_indices: (Vec<u32>, Vec<u32>, Vec<u32>),
    dtype: &str,
    wrap: fn(train::Tape<T>) -> AnyTape,
) -> PyResult<Forward> {
    let expected = graph::DpiNet::expected_tensors(&config);
    let mut tensors = Vec::with_capacity(weights.len());
    for (i, w) in weights.iter().enumerate() {
        let name = expected.get(i).map_or_else(|| format!("weights[{i}]"), |(n, _)| n.clone());
        tensors.push(values::<T>(w, &name, dtype)?.1);
    }
    let (node_shape, node_in) = values::<T>(arrays[0], "node_in", dtype)?;
    let (pos_shape, positions) = values::<T>(arrays[1], "positions", dtype)?;
    let (_, radius) = values::<T>(arrays[2], "radius", dtype)?;
    if node_shape.len() != 2 || node_shape[1] != graph::NODE_INPUTS {
        return Err(PyValueError::new_err(format!("node_in: expected shape (N, 7), got {node_shape:?}")));
    }
    if pos_shape.len() != 2 || pos_shape[1] != 3 {
        return Err(PyValueError::new_err(format!("positions: expected shape (N, 3), got {pos_shape:?}")));
    }
    let (source, target, object_rows) = graph_indices;
    let nodes = node_shape[0];
    let (motion, tape) = crate::threads::run(py, || {
        let refs: Vec<&[T]> = tensors.iter().map(Vec::as_slice).collect();
        let w = Weights::from_tensors(&config, &refs)?;
        let graph = TrainGraph { source: &source, target: &target, radius: &radius };
        train::forward(w, StepInputs { node_in: &node_in, positions: &positions, graph, object_rows: &object_rows })
    })?
    .map_err(graph_err)?;
    let rows = object_rows.len();
    let shapes = expected.into_iter().map(|(_, s)| s).collect();
    Ok((array(py, &[rows, 3], motion)?, DpiTape { tape: wrap(tape), shapes, nodes }))
}

/// One DPI-Net step over `N` particles of any number of graphs, keeping its
/// activations: returns the predicted motion of `object_rows` `(len, 3)`, in
/// network units (positions move by it over `length_scale`), and the tape for
/// `DpiTape.backward`. `weights` are in the order of `dpi_tensor_names`;
/// `node_in` `(N, 7)`, `positions` `(N, 3)` and `radius` `(E,)` are all
/// float32 or all float64; `source`, `target` `(E,)` and `object_rows` are
/// int64.
#[pyfunction]
#[pyo3(signature = (config, weights, node_in, positions, source, target, radius, object_rows))]
#[allow(clippy::too_many_arguments)]
fn dpi_forward(
    py: Python<'_>,
    config: &str,
    weights: Vec<Bound<'_, PyAny>>,
    node_in: &Bound<'_, PyAny>,
    positions: &Bound<'_, PyAny>,
    source: &Bound<'_, PyAny>,
    target: &Bound<'_, PyAny>,
    radius: &Bound<'_, PyAny>,
    object_rows: &Bound<'_, PyAny>,
) -> PyResult<Forward> {
    let config = parse_config(config)?;
    let graph_indices = (indices(source, "source")?, indices(target, "target")?, indices(object_rows, "object_rows")?);
    let arrays = [node_in, positions, radius];
    if node_in.extract::<PyReadonlyArrayDyn<'_, f64>>().is_ok() {
        forward_as::<f64>(py, config, &weights, arrays, graph_indices, "float64", AnyTape::F64)
    } else {
        forward_as::<f32>(py, config, &weights, arrays, graph_indices, "float32", AnyTape::F32)
    }
}

fn backward_as<T: Real + Element>(
    py: Python<'_>,
    tape: &train::Tape<T>,
    shapes: &[Vec<usize>],
    nodes: usize,
    grad: &Bound<'_, PyAny>,
    dtype: &str,
) -> PyResult<Backward> {
    let (_, g) = values::<T>(grad, "grad_motion", dtype)?;
    let grads = crate::threads::run(py, || tape.backward(&g))?.map_err(graph_err)?;
    let weights = grads.weights.into_iter().zip(shapes).map(|(v, s)| array(py, s, v)).collect::<PyResult<_>>()?;
    Ok((array(py, &[nodes, graph::NODE_INPUTS], grads.node_in)?, array(py, &[nodes, 3], grads.positions)?, weights))
}

#[pymethods]
impl DpiTape {
    /// Gradients for `grad_motion` `(object rows, 3)`, the gradient of the loss
    /// with respect to the predicted motion: `(node_in (N, 7), positions (N, 3),
    /// [one array per weight tensor])`, in the forward pass's dtype.
    fn backward(&self, py: Python<'_>, grad_motion: &Bound<'_, PyAny>) -> PyResult<Backward> {
        match &self.tape {
            AnyTape::F32(t) => backward_as(py, t, &self.shapes, self.nodes, grad_motion, "float32"),
            AnyTape::F64(t) => backward_as(py, t, &self.shapes, self.nodes, grad_motion, "float64"),
        }
    }
}
