//! Deployment from Python: the closed loop of dexwm-plan on a plant whose
//! devices are Python objects (`deploy_reshaping`), and the pseudo-real
//! renderer as a depth camera (`render_depth`, `write_depth_png`).

use crate::convert::{from_json, points, points_array, to_json};
use dexwm_plan as plan;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rand::SeedableRng;
use std::path::PathBuf;
use std::sync::Mutex;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(deploy_reshaping, m)?)?;
    m.add_function(wrap_pyfunction!(render_depth, m)?)?;
    m.add_function(wrap_pyfunction!(write_depth_png, m)?)?;
    m.add_function(wrap_pyfunction!(default_cameras, m)?)?;
    Ok(())
}

/// Devices in Python: an object with `q()`, `move_to(q)`, `observe(hand, n)`
/// and `stop()`. The first Python exception is kept, to be raised as itself.
struct PyDevices<'e> {
    devices: Py<PyAny>,
    error: &'e Mutex<Option<PyErr>>,
}

impl PyDevices<'_> {
    fn call<T>(&mut self, what: &str, f: impl FnOnce(&Bound<'_, PyAny>) -> PyResult<T>) -> plan::Result<T> {
        Python::attach(|py| f(self.devices.bind(py))).map_err(|e| {
            let message = format!("{what}: {e}");
            if let Ok(mut first) = self.error.lock() {
                first.get_or_insert(e);
            }
            plan::PlanError::Hardware(message)
        })
    }
}

impl plan::Hardware for PyDevices<'_> {
    fn q(&mut self) -> plan::Result<Vec<f64>> {
        self.call("q()", |d| d.call_method0("q")?.extract())
    }

    fn move_to(&mut self, q: &[f64]) -> plan::Result<Vec<f64>> {
        self.call("move_to(q)", |d| d.call_method1("move_to", (q.to_vec(),))?.extract())
    }

    fn observe(&mut self, hand: &[[f32; 3]], n: usize) -> plan::Result<Vec<[f32; 3]>> {
        self.call("observe(hand, n)", |d| {
            let py = d.py();
            let seen = d.call_method1("observe", (points_array(py, hand.to_vec())?, n))?;
            points(&seen, "observe(hand, n)", Some(n))
        })
    }

    fn stop(&mut self) -> plan::Result<()> {
        self.call("stop()", |d| d.call_method0("stop").map(drop))
    }
}

/// Closed-loop reshaping on devices, as `dexwm plan` on the simulator:
/// `devices` has `q()` (the hand model's measured configuration: mount
/// coordinates, then joints), `move_to(q)` (moves within its own limits and
/// returns the measured configuration), `observe(hand, n)` (`n` clay particles
/// as perceived, `hand` the hand's particles to mask out) and `stop()`. The
/// world model plans (`model`: a path, a `WorldModel`, or the embedded
/// default) with the closed-loop preset `preset`, the entries of `config` (the
/// fields of `dexwm plan --config`: `max_skills`, `min_improvement`, a
/// `planner` dict…) and the keyword overrides; each skill is carried out step by step, observed after every step
/// and recorded as a real-domain episode. Writes `trajectory.mcap`,
/// `target.ply`, `final.ply`, `final.png`, `final_particles.png` and
/// `summary.json` into `out`; returns the summary with `final` (the last
/// observation) and `lines` (what `dexwm plan` prints of a run). An exception raised by the devices stops them and is raised
/// again as itself. Ctrl-C stops the devices at the next model step, observes,
/// writes every file and then raises KeyboardInterrupt.
#[pyfunction]
#[pyo3(signature = (devices, target, out, *, hand = None, model = None, preset = "quick", config = None, max_skills = None, samples = None, iterations = None, seed = 0, travel_height = None, sim_config = None, target_file = None))]
#[allow(clippy::too_many_arguments)]
fn deploy_reshaping(
    py: Python<'_>,
    devices: Py<PyAny>,
    target: &Bound<'_, PyAny>,
    out: PathBuf,
    hand: Option<&Bound<'_, PyAny>>,
    model: Option<&Bound<'_, PyAny>>,
    preset: &str,
    config: Option<&Bound<'_, PyAny>>,
    max_skills: Option<usize>,
    samples: Option<usize>,
    iterations: Option<usize>,
    seed: u64,
    travel_height: Option<f64>,
    sim_config: Option<&Bound<'_, PyAny>>,
    target_file: Option<PathBuf>,
) -> PyResult<Py<PyAny>> {
    let kin = match hand {
        Some(h) => crate::sim::hand_arg(h)?,
        None => dexwm_kin::builtin_hand("ability").map_err(crate::errors::kin_err)?,
    };
    let sim_config: dexwm_sim::ReshapingConfig = match sim_config {
        Some(c) => {
            serde_json::from_value(to_json(py, c)?).map_err(|e| PyValueError::new_err(format!("sim_config: {e}")))?
        }
        None => dexwm_sim::ReshapingConfig::default(),
    };
    let setup = py.detach(|| dexwm_sim::ReshapingSetup::new(&kin, sim_config)).map_err(crate::errors::sim_err)?;
    let target = points(target, "target", Some(setup.config().n_object))?;
    let base = crate::plan::preset(preset, dexwm_data::Task::Reshaping)?;
    let base = match config {
        Some(c) => crate::plan::merged(py, &base, c, "closed-loop settings", true)?,
        None => base,
    };
    let planner = crate::plan::planner_config(py, base.planner.clone(), None, samples, iterations, None, Some(seed))?;
    let config = plan::ClosedLoopConfig { planner, max_skills: max_skills.unwrap_or(base.max_skills), ..base };
    config.validate().map_err(crate::plan::closed_loop_err)?;
    let model_paths = crate::plan::model_paths(model);
    let net = crate::plan::dynamics_model(model, "model", dexwm_data::Task::Reshaping)?
        .ok_or_else(|| PyValueError::new_err("deploy needs a world model"))?;
    let hardware_config = plan::HardwareConfig { travel_height };
    let started = std::time::Instant::now();
    let error = Mutex::new(None);
    let run = crate::threads::run_stoppable(py, |stop| -> plan::Result<(serde_json::Value, Vec<[f32; 3]>)> {
        let devices = PyDevices { devices, error: &error };
        let mut plant = plan::HardwarePlant::new(&setup, devices, &hardware_config)?.stopping_on(stop);
        let start = plan::Plant::observe(&plant);
        let dynamics = plan::Dynamics::Model(&net);
        let report = plan::closed_loop(&mut plant, dynamics, &target, &config, stop, &mut |_| {})?;
        let info = plan::RunInfo {
            hand: kin.name(),
            model: &model_paths,
            dynamics,
            target: target_file.as_deref(),
            seconds: started.elapsed().as_secs_f64(),
            threads: rayon::current_num_threads(),
        };
        let summary = plan::RunSummary::of(&plant, &report, &target, &config, &info)?;
        let end = plan::Plant::observe(&plant);
        let files =
            plan::RunFiles { hand: &kin, target: &target, start: &start, end: &end, episodes: &report.episodes };
        plan::write_run(&out, &files, &summary)?;
        let mut value = serde_json::to_value(&summary).map_err(|e| plan::PlanError::Input(e.to_string()))?;
        // What `dexwm plan` prints: the summary line, then a line per executed skill.
        let skills = report.updates.iter().flat_map(|u| &u.executed).map(plan::Carried::describe);
        value["lines"] = std::iter::once(summary.line()).chain(skills).collect();
        Ok((value, end))
    })?;
    // The devices' own exception, where one ended the run.
    let raised = error.into_inner().ok().flatten();
    let (summary, end) = match (run, raised) {
        (Err(_), Some(e)) => return Err(e),
        (run, _) => run.map_err(crate::plan::closed_loop_err)?,
    };
    let out = from_json(py, &summary)?;
    out.bind(py).set_item("final", points_array(py, end)?)?;
    Ok(out)
}

/// One depth frame of `camera` (a dict of the cameras file's fields) seeing
/// `clay` `(N, 3)` on the table, occluded by `hand` `(M, 3)` (hand particles),
/// as the pseudo-real domain renders it: a sphere of `surface_radius` (m)
/// around each clay particle, RealSense-like noise and dropouts unless
/// `noise=False`. Returns `(height, width)` uint16 in the camera's depth units:
/// a stand-in for a depth camera in tests and dry runs.
#[pyfunction]
#[pyo3(signature = (camera, clay, hand = None, *, seed = 0, noise = true, surface_radius = 0.003))]
fn render_depth(
    py: Python<'_>,
    camera: &Bound<'_, PyAny>,
    clay: &Bound<'_, PyAny>,
    hand: Option<&Bound<'_, PyAny>>,
    seed: u64,
    noise: bool,
    surface_radius: f64,
) -> PyResult<Py<PyAny>> {
    let camera: dexwm_data::perception::Camera =
        serde_json::from_value(to_json(py, camera)?).map_err(|e| PyValueError::new_err(format!("camera: {e}")))?;
    let clay = points(clay, "clay", None)?;
    let hand = hand.map(|h| points(h, "hand", None)).transpose()?.unwrap_or_default();
    let mut config =
        dexwm_sim::PseudoRealConfig { cameras: vec![camera], surface_radius, ..dexwm_sim::PseudoRealConfig::default() };
    if !noise {
        (config.noise_floor, config.noise_per_metre, config.dropout) = (0.0, 0.0, 0.0);
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut frames =
        py.detach(|| dexwm_sim::render_frames(&config, &clay, &hand, &mut rng)).map_err(crate::errors::sim_err)?;
    let frame = frames.pop().ok_or_else(|| PyValueError::new_err("camera: nothing rendered"))?;
    let image = Array2::from_shape_vec((frame.height as usize, frame.width as usize), frame.depth)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(image.into_pyarray(py).into_any().unbind())
}

/// Writes a `(height, width)` uint16 depth frame as the 16-bit PNG `dexwm perceive` reads.
#[pyfunction]
fn write_depth_png(py: Python<'_>, path: PathBuf, depth: PyReadonlyArray2<'_, u16>) -> PyResult<()> {
    let [height, width] = [depth.shape()[0], depth.shape()[1]];
    let image = dexwm_data::perception::DepthImage {
        width: width as u32,
        height: height as u32,
        depth: depth.as_array().iter().copied().collect(),
    };
    py.detach(|| dexwm_data::perception::write_depth_png(&path, &image)).map_err(crate::errors::data_err)
}

/// The pseudo-real domain's rig as a cameras file's entries (dicts): four
/// 320 x 240 cameras around the block, 30 cm out, 20 cm up.
#[pyfunction]
fn default_cameras(py: Python<'_>) -> PyResult<Py<PyAny>> {
    let rig = serde_json::to_value(dexwm_sim::default_rig()).map_err(|e| PyValueError::new_err(e.to_string()))?;
    from_json(py, &rig)
}
