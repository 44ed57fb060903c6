//! dexwm-sim from Python: `collect`, exactly as `dexwm collect`.

use crate::convert::to_json;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(collect, m)?)?;
    Ok(())
}

/// Collects a random-interaction dataset in simulation, as `dexwm collect`: `hand` is a
/// built-in name or a `Hand`; `config` a dict with the `pushing`, `push_sampler`,
/// `reshaping`, `reshape_sampler` tables of the CLI's `--config`. Runs on dexwm_py's
/// thread pool with the GIL released. Returns the number of episodes in the file.
#[pyfunction]
#[pyo3(signature = (hand, task, episodes, out, *, seed = 0, steps = None, config = None, resume = false))]
#[allow(clippy::too_many_arguments)]
fn collect(
    py: Python<'_>,
    hand: &Bound<'_, PyAny>,
    task: &str,
    episodes: usize,
    out: PathBuf,
    seed: u64,
    steps: Option<usize>,
    config: Option<Bound<'_, PyAny>>,
    resume: bool,
) -> PyResult<usize> {
    let hand = if let Ok(h) = hand.cast::<crate::kin::Hand>() {
        h.get().inner().clone()
    } else {
        let name: String =
            hand.extract().map_err(|_| PyValueError::new_err("hand: expected a built-in hand name or a Hand"))?;
        dexwm_kin::builtin_hand(&name).map_err(crate::errors::kin_err)?
    };
    let task = task.parse::<dexwm_data::Task>().map_err(PyValueError::new_err)?;
    let config: dexwm_sim::CollectConfig = match config {
        Some(c) => {
            serde_json::from_value(to_json(py, &c)?).map_err(|e| PyValueError::new_err(format!("config: {e}")))?
        }
        None => dexwm_sim::CollectConfig::default(),
    };
    let config = config.with_steps(steps);
    let stop = AtomicBool::new(false);
    let report = crate::threads::run(py, || {
        dexwm_sim::collect_file(&hand, task, &config, seed, episodes, &out, resume, &stop, &|_| {}, &|_| {})
    })?
    .map_err(crate::errors::sim_err)?;
    Ok(report.written)
}
