//! dexwm-plan from Python: `chamfer`, `emd`, `cd_emd`, `linear_sum_assignment`,
//! `letter_target`, `Planner` (one planning update at a time) and
//! `plan_reshaping` (the closed loop).

use crate::convert::points;
use dexwm_graph::DpiNet;
use dexwm_plan as plan;
use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::sync::Arc;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(chamfer, m)?)?;
    m.add_function(wrap_pyfunction!(emd, m)?)?;
    m.add_function(wrap_pyfunction!(cd_emd, m)?)?;
    m.add_function(wrap_pyfunction!(linear_sum_assignment, m)?)?;
    m.add_function(wrap_pyfunction!(letter_target, m)?)?;
    m.add_function(wrap_pyfunction!(letter_floor, m)?)?;
    m.add_function(wrap_pyfunction!(read_target, m)?)?;
    m.add_function(wrap_pyfunction!(plan_reshaping, m)?)?;
    m.add_class::<Planner>()?;
    Ok(())
}

fn plan_err(e: plan::PlanError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Planner failures keep the class of their cause.
pub fn closed_loop_err(e: plan::PlanError) -> PyErr {
    match e {
        plan::PlanError::Sim(s) => crate::errors::sim_err(s),
        plan::PlanError::Model(g) => crate::errors::graph_err(g),
        plan::PlanError::Kinematics(k) => crate::errors::kin_err(k),
        plan::PlanError::Data(d) => crate::errors::data_err(d),
        plan::PlanError::Input(m) => PyValueError::new_err(m),
        other => crate::errors::PlanningError::new_err(other.to_string()),
    }
}

/// A letter target (A to Z; the paper uses X, R, T and A) of clay with the default block's volume: `(points, 3)` float32.
#[pyfunction]
#[pyo3(signature = (letter, points = 300))]
fn letter_target(py: Python<'_>, letter: char, points: usize) -> PyResult<Py<PyAny>> {
    let cloud = plan::letter(letter, &plan::LetterConfig { points, ..Default::default() }).map_err(plan_err)?;
    crate::convert::points_array(py, cloud)
}

/// The same-shape floor of a letter target: CD + EMD (a float per lattice
/// spacing of `FLOOR_SPACINGS`, 1.3, 1.7 and 2.5 mm) between the letter target
/// and the same letter sampled again, what clay of exactly its shape scores.
#[pyfunction]
#[pyo3(signature = (letter, points = 300))]
fn letter_floor(letter: char, points: usize) -> PyResult<Vec<f64>> {
    let floors = plan::letter_floor(letter, &plan::LetterConfig { points, ..Default::default() }).map_err(plan_err)?;
    Ok(floors.iter().map(|d| d.total).collect())
}

/// The target cloud of a PLY file with `n` points, as `dexwm plan --target`
/// reads it: farthest-point sampled where the file has more, refused where it
/// has fewer. `(n, 3)` float32.
#[pyfunction]
#[pyo3(signature = (path, n = 300))]
fn read_target(py: Python<'_>, path: std::path::PathBuf, n: usize) -> PyResult<Py<PyAny>> {
    let cloud = py.detach(|| plan::read_target(&path, n)).map_err(closed_loop_err)?;
    crate::convert::points_array(py, cloud)
}

/// Closed-loop reshaping toward `target` `(N, 3)`, as `dexwm plan` without its files: the
/// world model (`model`: a path, a list of paths for an ensemble, or the embedded default) or the simulator
/// (`dynamics="simulator"`) plans, the simulator carries out. Runs with the GIL released on
/// dexwm_py's thread pool. Returns a dict: `start`, `end` (cd, emd, total), `success`,
/// `ending`, `skills`, `steps`, `final` (the object particles), `updates` (every plan),
/// and with `dense_target` (`(M, 3)`, M at most the clay's particle count) `dense`: the
/// start and end of the whole clay, reduced to M points, against it.
#[pyfunction]
#[pyo3(signature = (target, *, hand = "ability", model = None, preset = "quick", max_skills = None, samples = None, iterations = None, optimizer = None, seed = 0, dynamics = "model", dense_target = None))]
#[allow(clippy::too_many_arguments)]
fn plan_reshaping(
    py: Python<'_>,
    target: &Bound<'_, PyAny>,
    hand: &str,
    model: Option<&Bound<'_, PyAny>>,
    preset: &str,
    max_skills: Option<usize>,
    samples: Option<usize>,
    iterations: Option<usize>,
    optimizer: Option<&str>,
    seed: u64,
    dynamics: &str,
    dense_target: Option<&Bound<'_, PyAny>>,
) -> PyResult<Py<PyAny>> {
    let kin = dexwm_kin::builtin_hand(hand).map_err(crate::errors::kin_err)?;
    let setup =
        dexwm_sim::ReshapingSetup::new(&kin, dexwm_sim::ReshapingConfig::default()).map_err(crate::errors::sim_err)?;
    let target = points(target, "target", Some(setup.config().n_object))?;
    let dense_target = dense_target.map(|d| points(d, "dense_target", None)).transpose()?;
    let base = self::preset(preset, dexwm_data::Task::Reshaping)?;
    let planner = planner_config(py, base.planner.clone(), None, samples, iterations, optimizer, Some(seed))?;
    let config = plan::ClosedLoopConfig { planner, max_skills: max_skills.unwrap_or(base.max_skills), ..base };
    let model_paths = model_paths(model);
    let net = dynamics_model(model, dynamics, dexwm_data::Task::Reshaping)?;
    let started = std::time::Instant::now();
    let run = crate::threads::run_stoppable(py, |stop| -> plan::Result<(serde_json::Value, Vec<[f32; 3]>)> {
        let mut scene = setup.start_scene()?;
        let dense_start = dense_target.as_ref().and_then(|_| plan::Plant::dense_object(&scene));
        let dynamics = dynamics_of(net.as_deref().map(Vec::as_slice));
        let report = plan::closed_loop(&mut scene, dynamics, &target, &config, stop, &mut |_| {})?;
        let info = plan::RunInfo {
            hand: kin.name(),
            model: &model_paths,
            dynamics,
            target: None,
            seconds: started.elapsed().as_secs_f64(),
            threads: rayon::current_num_threads(),
        };
        let mut summary = plan::RunSummary::of(&scene, &report, &target, &config, &info)?;
        if let (Some(dense), Some(start), Some(end)) = (&dense_target, &dense_start, plan::Plant::dense_object(&scene))
        {
            summary = summary.with_dense(start, &end, dense)?;
        }
        let value = serde_json::to_value(&summary).map_err(|e| plan::PlanError::Input(e.to_string()))?;
        Ok((value, scene.object_particles()))
    })?;
    let (summary, end) = run.map_err(closed_loop_err)?;
    let out = crate::convert::from_json(py, &summary)?;
    out.bind(py).set_item("final", crate::convert::points_array(py, end)?)?;
    Ok(out)
}

/// The world models where there are some, else the simulator.
fn dynamics_of(models: Option<&[DpiNet]>) -> plan::Dynamics<'_> {
    models.map_or(plan::Dynamics::Simulator, plan::Dynamics::Model)
}

/// What `model` names (a path, a `WorldModel`, or a list of them), for the
/// run's summary: each path, and `<WorldModel>` for a model given in memory.
pub fn model_paths(model: Option<&Bound<'_, PyAny>>) -> Vec<std::path::PathBuf> {
    let Some(m) = model else { return Vec::new() };
    let name = |item: &Bound<'_, PyAny>| item.extract::<std::path::PathBuf>().unwrap_or_else(|_| "<WorldModel>".into());
    if m.is_instance_of::<pyo3::types::PyList>() || m.is_instance_of::<pyo3::types::PyTuple>() {
        m.try_iter().map(|items| items.flatten().map(|item| name(&item)).collect()).unwrap_or_default()
    } else {
        vec![name(m)]
    }
}

/// One model argument: a `WorldModel` or a path.
fn one_model(m: &Bound<'_, PyAny>) -> PyResult<DpiNet> {
    match m.cast::<crate::graph::WorldModel>() {
        Ok(w) => Ok(w.get().inner().clone()),
        Err(_) => {
            let path: std::path::PathBuf = m.extract().map_err(|_| {
                PyValueError::new_err("model: expected a path, a WorldModel, a list of them (an ensemble) or None")
            })?;
            DpiNet::load(&path).map_err(crate::errors::graph_err)
        }
    }
}

/// The closed-loop preset `name` of `task` (its planner and its budget of skills).
pub fn preset(name: &str, task: dexwm_data::Task) -> PyResult<plan::ClosedLoopConfig> {
    plan::ClosedLoopConfig::preset(name, task)
        .ok_or_else(|| PyValueError::new_err(format!("preset: unknown {name:?}; use quick, middle or paper")))
}

/// A planner config: a preset's planner, then the entries of `config` (a dict with the
/// fields of the `[planner]` table of `dexwm plan --config`), then the keyword overrides.
pub fn planner_config(
    py: Python<'_>,
    mut planner: plan::PlannerConfig,
    config: Option<&Bound<'_, PyAny>>,
    samples: Option<usize>,
    iterations: Option<usize>,
    optimizer: Option<&str>,
    seed: Option<u64>,
) -> PyResult<plan::PlannerConfig> {
    if let Some(c) = config {
        // Entries override the preset.
        planner = merged(py, &planner, c, "planner settings", false)?;
    }
    planner.samples = samples.unwrap_or(planner.samples);
    planner.iterations = iterations.unwrap_or(planner.iterations);
    planner.seed = seed.unwrap_or(planner.seed);
    if let Some(name) = optimizer {
        planner.optimizer = name.parse().map_err(|e| PyValueError::new_err(format!("optimizer: {e}")))?;
    }
    planner.validate().map_err(plan_err)?;
    Ok(planner)
}

/// `base` with the entries of the dict `config` over its fields (as JSON);
/// with `nested`, a dict given for a field that is itself a table is merged
/// into it, one level deep, instead of replacing it. `what` names the dict in errors.
pub fn merged<T: serde::Serialize + serde::de::DeserializeOwned>(
    py: Python<'_>,
    base: &T,
    config: &Bound<'_, PyAny>,
    what: &str,
    nested: bool,
) -> PyResult<T> {
    let bad = |e: serde_json::Error| PyValueError::new_err(format!("config: {e}"));
    let mut merged = serde_json::to_value(base).map_err(bad)?;
    let (serde_json::Value::Object(fields), serde_json::Value::Object(entries)) =
        (&mut merged, crate::convert::to_json(py, config)?)
    else {
        return Err(PyValueError::new_err(format!("config: expected a dict of {what}")));
    };
    for (key, value) in entries {
        match (fields.get_mut(&key), value) {
            (Some(serde_json::Value::Object(inner)), serde_json::Value::Object(extra)) if nested => inner.extend(extra),
            (_, value) => {
                fields.insert(key, value);
            }
        }
    }
    serde_json::from_value(merged).map_err(bad)
}

/// The planner's dynamics: `model` (a path, a `WorldModel`, a list of them for
/// an ensemble, or None for the embedded defaults) for `dynamics="model"`,
/// nothing for `"simulator"`.
pub fn dynamics_model(
    model: Option<&Bound<'_, PyAny>>,
    dynamics: &str,
    task: dexwm_data::Task,
) -> PyResult<Option<Arc<Vec<DpiNet>>>> {
    match dynamics {
        "simulator" => Ok(None),
        "model" => {
            let nets = match model {
                None => match task {
                    dexwm_data::Task::Reshaping => plan::default_reshaping_models(),
                    dexwm_data::Task::Pushing => plan::default_pushing_model().map(|m| vec![m]),
                }
                .map_err(closed_loop_err)?,
                Some(m) if m.is_instance_of::<pyo3::types::PyList>() || m.is_instance_of::<pyo3::types::PyTuple>() => {
                    let nets = m.try_iter()?.map(|item| one_model(&item?)).collect::<PyResult<Vec<_>>>()?;
                    if nets.is_empty() {
                        return Err(PyValueError::new_err("model: an ensemble needs at least one model"));
                    }
                    nets
                }
                Some(m) => vec![one_model(m)?],
            };
            Ok(Some(Arc::new(nets)))
        }
        d => Err(PyValueError::new_err(format!("dynamics: unknown {d:?}; use model or simulator"))),
    }
}

/// Sampling-based MPC over skills, one planning update at a time: `plan(scene,
/// target)` plans from the scene's observed clay and returns the update (the best
/// skill sequence, its decoded placements, predicted costs, per-iteration
/// statistics, timing); the distributions carry over to the next call (warm
/// start) until `reset()`. `scene.execute_skill(update["placements"][0])` carries
/// out the first skill. Dynamics: the world model (`model`: a path, a
/// `WorldModel`, or the embedded default) or the simulator itself
/// (`dynamics="simulator"`, each candidate branches the scene). `preset="quick"`
/// is the task's quick preset (pushing: 96 samples, pairs of pushes, 5
/// iterations, execute both), `"paper"` the paper's (both tasks).
#[pyclass(module = "dexwm_py")]
pub struct Planner {
    config: plan::PlannerConfig,
    task: dexwm_data::Task,
    model: Option<Arc<Vec<DpiNet>>>,
    warm: Option<plan::WarmStart>,
    updates: u64,
}

#[pymethods]
impl Planner {
    #[new]
    #[pyo3(signature = (*, task = "reshaping", model = None, dynamics = "model", preset = "quick", config = None, samples = None, iterations = None, optimizer = None, seed = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        task: &str,
        model: Option<&Bound<'_, PyAny>>,
        dynamics: &str,
        preset: &str,
        config: Option<&Bound<'_, PyAny>>,
        samples: Option<usize>,
        iterations: Option<usize>,
        optimizer: Option<&str>,
        seed: Option<u64>,
    ) -> PyResult<Self> {
        let task = task.parse::<dexwm_data::Task>().map_err(PyValueError::new_err)?;
        let base = self::preset(preset, task)?.planner;
        let config = planner_config(py, base, config, samples, iterations, optimizer, seed)?;
        let model = dynamics_model(model, dynamics, task)?;
        Ok(Self { config, task, model, warm: None, updates: 0 })
    }

    /// The planner's settings as a dict (accepted back as `config`).
    #[getter]
    fn config(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let v = serde_json::to_value(&self.config).map_err(|e| PyValueError::new_err(e.to_string()))?;
        crate::convert::from_json(py, &v)
    }

    /// Skills each model predicts in one update: every candidate's first, then
    /// those of the candidates `keep` (successive halving) lets go on.
    #[getter]
    fn predicted_skills(&self) -> usize {
        self.config.predicted_skills()
    }

    /// Planning updates made since the last reset.
    #[getter]
    fn updates(&self) -> u64 {
        self.updates
    }

    /// Forgets the warm start and restarts the update count (and so the random streams).
    fn reset(&mut self) {
        self.warm = None;
        self.updates = 0;
    }

    /// The task it plans for: "reshaping" or "pushing".
    #[getter]
    fn task(&self) -> String {
        self.task.to_string()
    }

    /// One planning update toward `target` `(N, 3)` (N: the scene's object
    /// particles) from `scene` (a `ReshapingScene`, or a `PushingScene` for
    /// task="pushing") as observed now. Runs on dexwm_py's thread pool with the
    /// GIL released. Returns a dict: `choices`, `placements` (skills, or pushes
    /// for `PushingScene.execute_push`), `cost`, `current_cost`, `iterations`,
    /// `timing`, `seconds`.
    fn plan(&mut self, py: Python<'_>, scene: &Bound<'_, PyAny>, target: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
        let (config, warm, update) = (&self.config, self.warm.as_ref(), self.updates);
        let model = self.model.as_deref().map(Vec::as_slice);
        let (value, next) = match self.task {
            dexwm_data::Task::Reshaping => {
                let scene = scene.cast::<crate::sim::ReshapingScene>().map_err(|_| {
                    pyo3::exceptions::PyTypeError::new_err("scene: a reshaping Planner plans on a ReshapingScene")
                })?;
                let scene = scene.borrow();
                let scene = scene.scene();
                let target = points(target, "target", Some(scene.setup().config().n_object))?;
                let (result, next) = crate::threads::run(py, || {
                    plan::plan_on(scene, dynamics_of(model), config, &target, warm, update)
                })?
                .map_err(closed_loop_err)?;
                (serde_json::to_value(&result), next)
            }
            dexwm_data::Task::Pushing => {
                let scene = scene.cast::<crate::sim::PushingScene>().map_err(|_| {
                    pyo3::exceptions::PyTypeError::new_err("scene: a pushing Planner plans on a PushingScene")
                })?;
                let scene = scene.borrow();
                let plant = scene.scene();
                let target = points(target, "target", Some(scene.setup().config().n_object))?;
                let (result, next) = crate::threads::run(py, || {
                    plan::plan_on(plant, dynamics_of(model), config, &target, warm, update)
                })?
                .map_err(closed_loop_err)?;
                (serde_json::to_value(&result), next)
            }
        };
        self.warm = Some(next);
        self.updates += 1;
        crate::convert::from_json(py, &value.map_err(|e| PyValueError::new_err(e.to_string()))?)
    }

    fn __repr__(&self) -> String {
        format!(
            "Planner(task={:?}, samples={}, horizon={}, iterations={}, dynamics={:?})",
            self.task.to_string(),
            self.config.samples,
            self.config.horizon,
            self.config.iterations,
            if self.model.is_some() { "model" } else { "simulator" }
        )
    }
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

/// The planning cost J = CD + EMD of equal-size clouds `a` and `b` `(N, 3)`: what `dexwm plan`
/// scores a predicted or observed cloud by against its target.
#[pyfunction]
fn cd_emd(py: Python<'_>, a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>) -> PyResult<f64> {
    let (a, b) = (points(a, "a", None)?, points(b, "b", None)?);
    py.detach(|| plan::cost(&a, &b, None)).map(|(j, _)| j).map_err(plan_err)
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
