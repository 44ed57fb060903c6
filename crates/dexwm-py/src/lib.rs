//! `dexwm_py._dexwm`: the compiled half of the `dexwm_py` package. Each
//! module here wraps one Rust crate; `python/dexwm_py/__init__.py` re-exports
//! the public names.

mod convert;
mod data;
mod deploy;
mod errors;
mod graph;
mod hw;
mod kin;
mod plan;
mod sim;
mod threads;
mod train;

use pyo3::prelude::*;

/// The extension module.
#[pymodule]
fn _dexwm(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::register(m)?;
    threads::register(m)?;
    data::register(m)?;
    deploy::register(m)?;
    kin::register(m)?;
    graph::register(m)?;
    hw::register(m)?;
    plan::register(m)?;
    sim::register(m)?;
    train::register(m)?;
    Ok(())
}
