//! The `dexwm_py.DexwmError` hierarchy and the mapping of each crate's error
//! enum onto it. Bad shapes and dtypes are `ValueError`/`TypeError`; missing
//! files are `FileNotFoundError`.

use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyFileNotFoundError, PyIndexError, PyPermissionError};
use pyo3::prelude::*;

create_exception!(dexwm_py, DexwmError, PyException, "Base class of every dexwm error.");
create_exception!(dexwm_py, DataError, DexwmError, "A dataset or point-cloud file is malformed or misused.");
create_exception!(dexwm_py, KinematicsError, DexwmError, "A URDF, hand spec or joint vector is invalid.");
create_exception!(dexwm_py, ModelError, DexwmError, "A world-model weights file is malformed or inputs do not fit it.");
create_exception!(dexwm_py, SimulationError, DexwmError, "A simulation was misconfigured or diverged.");
create_exception!(
    dexwm_py,
    HardwareError,
    DexwmError,
    "A serial link or hand device failed (timeouts, corrupt replies, device errors)."
);
create_exception!(dexwm_py, PlanningError, DexwmError, "A planner was misconfigured or found no feasible plan.");

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("DexwmError", py.get_type::<DexwmError>())?;
    m.add("DataError", py.get_type::<DataError>())?;
    m.add("KinematicsError", py.get_type::<KinematicsError>())?;
    m.add("ModelError", py.get_type::<ModelError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add("HardwareError", py.get_type::<HardwareError>())?;
    m.add("PlanningError", py.get_type::<PlanningError>())?;
    Ok(())
}

/// Converts a dexwm-data error, keeping the OS error kind visible to Python.
pub fn data_err(e: dexwm_data::DataError) -> PyErr {
    use dexwm_data::DataError as E;
    match &e {
        E::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(e.to_string())
        }
        E::Io { source, .. } if source.kind() == std::io::ErrorKind::PermissionDenied => {
            PyPermissionError::new_err(e.to_string())
        }
        E::OutOfRange { .. } => PyIndexError::new_err(e.to_string()),
        _ => DataError::new_err(e.to_string()),
    }
}

/// Converts a dexwm-kin error; wrong lengths are `ValueError`, missing files `FileNotFoundError`.
pub fn kin_err(e: dexwm_kin::KinError) -> PyErr {
    use dexwm_kin::KinError as E;
    match &e {
        E::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(e.to_string())
        }
        E::WrongDof { .. } => pyo3::exceptions::PyValueError::new_err(e.to_string()),
        _ => KinematicsError::new_err(e.to_string()),
    }
}

/// Converts a dexwm-graph error.
pub fn graph_err(e: dexwm_graph::GraphError) -> PyErr {
    use dexwm_graph::GraphError as E;
    match &e {
        E::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(e.to_string())
        }
        E::Input(_) => pyo3::exceptions::PyValueError::new_err(e.to_string()),
        _ => ModelError::new_err(e.to_string()),
    }
}

/// Converts a dexwm-sim error (its kinematics and data causes keep their own classes).
pub fn sim_err(e: dexwm_sim::SimError) -> PyErr {
    match e {
        dexwm_sim::SimError::Kin(k) => kin_err(k),
        dexwm_sim::SimError::Data(d) => data_err(d),
        other => SimulationError::new_err(other.to_string()),
    }
}
