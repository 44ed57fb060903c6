//! dexwm-plan from Python: `chamfer`, `emd`, `linear_sum_assignment`.

use crate::convert::points;
use dexwm_plan as plan;
use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(chamfer, m)?)?;
    m.add_function(wrap_pyfunction!(emd, m)?)?;
    m.add_function(wrap_pyfunction!(linear_sum_assignment, m)?)?;
    Ok(())
}

fn plan_err(e: plan::PlanError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Chamfer distance of `a` `(N, 3)` and `b` `(M, 3)`: mean nearest distance both ways, summed.
#[pyfunction]
fn chamfer(py: Python<'_>, a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>) -> PyResult<f32> {
    let (a, b) = (points(a, "a", None)?, points(b, "b", None)?);
    py.detach(|| plan::chamfer(&a, &b)).map_err(plan_err)
}

/// Exact EMD of equal-size clouds: `(mean matched distance, assignment)` with `a[i]` ↔ `b[assignment[i]]`.
#[pyfunction]
fn emd<'py>(py: Python<'py>, a: &Bound<'py, PyAny>, b: &Bound<'py, PyAny>) -> PyResult<(f32, Py<PyAny>)> {
    let (a, b) = (points(a, "a", None)?, points(b, "b", None)?);
    let (cost, sol) = py.detach(|| plan::emd(&a, &b, None)).map_err(plan_err)?;
    let idx = Array1::from_iter(sol.row_to_col.iter().map(|&j| j as i64));
    Ok((cost, idx.into_pyarray(py).into_any().unbind()))
}

/// Optimal assignment of a square float64 cost matrix, as scipy's function of the same name:
/// returns `(row_ind, col_ind)`.
#[pyfunction]
fn linear_sum_assignment<'py>(py: Python<'py>, cost: PyReadonlyArray2<'py, f64>) -> PyResult<(Py<PyAny>, Py<PyAny>)> {
    let shape = cost.shape().to_vec();
    if shape[0] != shape[1] {
        return Err(PyValueError::new_err(format!("cost: expected a square matrix, got shape {shape:?}")));
    }
    let n = shape[0];
    let values: Vec<f64> = match cost.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => cost.as_array().iter().copied().collect(),
    };
    let sol = py.detach(|| plan::solve(&values, n, None)).map_err(plan_err)?;
    let rows = Array1::from_iter(0..n as i64);
    let cols = Array1::from_iter(sol.row_to_col.iter().map(|&j| j as i64));
    Ok((rows.into_pyarray(py).into_any().unbind(), cols.into_pyarray(py).into_any().unbind()))
}
