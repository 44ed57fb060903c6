//! numpy and JSON conversions shared by every wrapper: inputs are checked
//! for dtype and shape with messages that name the argument and the expected
//! shape; outputs are moved into numpy without copying.

use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyAny;

/// Reads a float32 or float64 array of `shape` (`None` = any length) into f32.
pub fn f32_array(obj: &Bound<'_, PyAny>, name: &str, shape: &[Option<usize>]) -> PyResult<(Vec<usize>, Vec<f32>)> {
    let want = || {
        let dims: Vec<String> = shape.iter().map(|d| d.map_or("N".to_string(), |n| n.to_string())).collect();
        format!("({})", dims.join(", "))
    };
    let (dims, values) = if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f32>>() {
        (a.shape().to_vec(), a.as_array().iter().copied().collect::<Vec<f32>>())
    } else if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f64>>() {
        (a.shape().to_vec(), a.as_array().iter().map(|&v| v as f32).collect())
    } else {
        let kind = obj.get_type().name().map(|n| n.to_string()).unwrap_or_default();
        let dtype = obj.getattr("dtype").map(|d| d.to_string()).unwrap_or(kind);
        return Err(PyTypeError::new_err(format!(
            "{name}: expected a float32 or float64 numpy array of shape {}, got {dtype}",
            want()
        )));
    };
    let ok = dims.len() == shape.len() && dims.iter().zip(shape).all(|(d, s)| s.is_none_or(|s| *d == s));
    if !ok {
        return Err(PyValueError::new_err(format!("{name}: expected shape {}, got {dims:?}", want())));
    }
    Ok((dims, values))
}

/// An `(N, 3)` array as points.
pub fn points(obj: &Bound<'_, PyAny>, name: &str, n: Option<usize>) -> PyResult<Vec<[f32; 3]>> {
    let (_, v) = f32_array(obj, name, &[n, Some(3)])?;
    Ok(v.as_chunks::<3>().0.to_vec())
}

/// Moves a `steps × rows × cols` array into numpy, dropping the `rows`
/// axis when it is 1 (joint arrays are `(T, dof)`).
pub fn step_array(py: Python<'_>, a: dexwm_data::StepArray) -> PyResult<Py<PyAny>> {
    let [t, r, c] = a.shape();
    let data = a.into_vec();
    let obj = if r == 1 {
        let arr = Array2::from_shape_vec((t, c), data).map_err(|e| PyValueError::new_err(e.to_string()))?;
        arr.into_pyarray(py).into_any().unbind()
    } else {
        let arr = Array3::from_shape_vec((t, r, c), data).map_err(|e| PyValueError::new_err(e.to_string()))?;
        arr.into_pyarray(py).into_any().unbind()
    };
    Ok(obj)
}

/// Points as an `(N, 3)` float32 array.
pub fn points_array(py: Python<'_>, points: Vec<[f32; 3]>) -> PyResult<Py<PyAny>> {
    let n = points.len();
    let flat: Vec<f32> = points.into_flattened();
    let arr = Array2::from_shape_vec((n, 3), flat).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(arr.into_pyarray(py).into_any().unbind())
}

/// A Python object (dict, list, numbers, strings) as JSON, through `json.dumps`.
pub fn to_json(py: Python<'_>, obj: &Bound<'_, PyAny>) -> PyResult<serde_json::Value> {
    let text: String = py.import("json")?.call_method1("dumps", (obj,))?.extract()?;
    serde_json::from_str(&text).map_err(|e| PyValueError::new_err(format!("not JSON-serialisable: {e}")))
}

/// JSON as the Python object `json.loads` gives.
pub fn from_json(py: Python<'_>, value: &serde_json::Value) -> PyResult<Py<PyAny>> {
    Ok(py.import("json")?.call_method1("loads", (value.to_string(),))?.unbind())
}
