//! dexwm-data from Python: `Dataset`, `DatasetWriter`, `read_ply`, `write_ply`.

use crate::convert::{f32_array, from_json, points, points_array, step_array, to_json};
use crate::errors::{DataError, data_err};
use dexwm_data as data;
use pyo3::exceptions::{PyIndexError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use std::path::PathBuf;
use std::sync::Mutex;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Dataset>()?;
    m.add_class::<DatasetWriter>()?;
    m.add_function(wrap_pyfunction!(read_ply, m)?)?;
    m.add_function(wrap_pyfunction!(write_ply, m)?)?;
    m.add_function(wrap_pyfunction!(perceive, m)?)?;
    Ok(())
}

/// Object particles from one frame of fixed depth cameras, as `dexwm perceive`:
/// `cameras` is the cameras JSON, `frames` the folder of `<camera>.png` depth
/// images; `config` a dict of the pipeline's parameters; `exclude` `(M, 3)`
/// points of the hand to mask out; `dump` a folder for every stage's PLY.
/// Returns `(particles (n, 3) float32, report)` with the stage counts and the
/// coverage of each camera, and `warnings` (an object that overhangs its
/// footprint under `close_resting`).
#[pyfunction]
#[pyo3(signature = (cameras, frames, n = 300, *, config = None, exclude = None, dump = None))]
fn perceive(
    py: Python<'_>,
    cameras: PathBuf,
    frames: PathBuf,
    n: usize,
    config: Option<Bound<'_, PyAny>>,
    exclude: Option<Bound<'_, PyAny>>,
    dump: Option<PathBuf>,
) -> PyResult<(Py<PyAny>, Py<PyAny>)> {
    use data::perception;
    let config: perception::PerceptionConfig = match config {
        Some(c) => serde_json::from_value(crate::convert::to_json(py, &c)?)
            .map_err(|e| pyo3::exceptions::PyValueError::new_err(format!("config: {e}")))?,
        None => perception::PerceptionConfig::default(),
    };
    let exclude = match exclude {
        Some(e) => crate::convert::points(&e, "exclude", None)?,
        None => Vec::new(),
    };
    let out = py
        .detach(|| -> data::Result<perception::Perceived> {
            let cams = perception::read_cameras(&cameras)?;
            let images = cams
                .iter()
                .map(|c| perception::read_depth_png(frames.join(format!("{}.png", c.name))))
                .collect::<data::Result<Vec<_>>>()?;
            perception::perceive(&cams, &images, n, &config, &frames, dump.as_deref(), &exclude)
        })
        .map_err(data_err)?;
    let report = serde_json::json!({"stages": out.stages, "coverage": out.coverage, "warnings": out.warnings});
    Ok((crate::convert::points_array(py, out.particles)?, crate::convert::from_json(py, &report)?))
}

fn info_dict<'py>(py: Python<'py>, e: &data::EpisodeEntry) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let i = &e.info;
    d.set_item("index", e.index)?;
    d.set_item("steps", e.steps())?;
    d.set_item("hand", &i.hand)?;
    d.set_item("task", i.task.as_str())?;
    d.set_item("domain", i.domain.as_str())?;
    d.set_item("joint_names", &i.joint_names)?;
    d.set_item("n_hand", i.n_hand)?;
    d.set_item("n_object", i.n_object)?;
    d.set_item("object_correspondence", i.object_correspondence)?;
    d.set_item("step_dt", i.step_dt)?;
    d.set_item("seed", i.seed)?;
    d.set_item("params", from_json(py, &i.params)?)?;
    Ok(d)
}

fn episode_dict<'py>(py: Python<'py>, e: data::Episode) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("hand", step_array(py, e.hand)?)?;
    d.set_item("object", step_array(py, e.object)?)?;
    d.set_item("q", step_array(py, e.q)?)?;
    d.set_item("u", step_array(py, e.u)?)?;
    d.set_item("particle_action", step_array(py, e.particle_action)?)?;
    if let Some(pose) = e.object_pose {
        d.set_item("object_pose", step_array(py, pose)?)?;
    }
    Ok(d)
}

/// A dexwm `.mcap` dataset opened for reading.
///
/// `episodes` lists the episode headers as dicts; `episode(i)` returns the
/// arrays of one episode: `hand`, `object` and `particle_action` of shape
/// `(T, N, 3)`, `q` and `u` of shape `(T, dof)`, all float32.
#[pyclass(module = "dexwm_py", frozen)]
pub struct Dataset {
    inner: data::DatasetReader,
}

#[pymethods]
impl Dataset {
    #[new]
    fn new(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let inner = py.detach(|| data::DatasetReader::open(&path)).map_err(data_err)?;
        Ok(Self { inner })
    }

    /// The file.
    #[getter]
    fn path(&self) -> PathBuf {
        self.inner.path().to_path_buf()
    }

    /// Episode headers, in file order (built on each access: keep the list, or use `header(i)`).
    #[getter]
    fn episodes<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.inner.episodes().iter().map(|e| info_dict(py, e)).collect()
    }

    /// The header of episode `index` alone.
    fn header<'py>(&self, py: Python<'py>, index: usize) -> PyResult<Bound<'py, PyDict>> {
        let episodes = self.inner.episodes();
        let e = episodes.get(index).ok_or_else(|| {
            PyIndexError::new_err(format!(
                "{}: no episode {index} (the file holds {})",
                self.inner.path().display(),
                episodes.len()
            ))
        })?;
        info_dict(py, e)
    }

    /// Why the file had to be recovered by a scan (its writer did not finish), or None.
    #[getter]
    fn recovery(&self) -> Option<String> {
        self.inner.recovery().map(str::to_string)
    }

    /// Attached files (URDFs, hand specs) as name -> bytes.
    #[getter]
    fn attachments<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for a in self.inner.attachments() {
            d.set_item(&a.name, PyBytes::new(py, &a.data))?;
        }
        Ok(d)
    }

    fn __len__(&self) -> usize {
        self.inner.episodes().len()
    }

    /// All steps of episode `index`.
    fn episode<'py>(&self, py: Python<'py>, index: usize) -> PyResult<Bound<'py, PyDict>> {
        let e = py.detach(|| self.inner.episode(index)).map_err(data_err)?;
        episode_dict(py, e)
    }

    /// Steps `start..stop` of episode `index`.
    fn steps<'py>(&self, py: Python<'py>, index: usize, start: usize, stop: usize) -> PyResult<Bound<'py, PyDict>> {
        let e = py.detach(|| self.inner.steps(index, start..stop)).map_err(data_err)?;
        episode_dict(py, e)
    }

    fn __repr__(&self) -> String {
        format!("Dataset({:?}, episodes={})", self.inner.path(), self.inner.episodes().len())
    }
}

/// Writes a dexwm dataset step by step; use as a context manager or call
/// `finish()`. Completed episodes survive a crash.
#[pyclass(module = "dexwm_py", frozen)]
pub struct DatasetWriter {
    inner: Mutex<Option<data::DatasetWriter>>,
}

impl DatasetWriter {
    fn with<T>(&self, f: impl FnOnce(&mut data::DatasetWriter) -> data::Result<T>) -> PyResult<T> {
        let mut guard = self.inner.lock().map_err(|_| DataError::new_err("writer lock poisoned"))?;
        let w = guard.as_mut().ok_or_else(|| DataError::new_err("the writer is finished"))?;
        f(w).map_err(data_err)
    }
}

#[pymethods]
impl DatasetWriter {
    #[new]
    fn new(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let w = py.detach(|| data::DatasetWriter::create(&path)).map_err(data_err)?;
        Ok(Self { inner: Mutex::new(Some(w)) })
    }

    /// Starts an episode; returns its index.
    #[pyo3(signature = (*, hand, task, domain, joint_names, n_hand, n_object, object_correspondence, step_dt, seed = 0, params = None))]
    #[allow(clippy::too_many_arguments)]
    fn begin_episode(
        &self,
        py: Python<'_>,
        hand: String,
        task: &str,
        domain: &str,
        joint_names: Vec<String>,
        n_hand: usize,
        n_object: usize,
        object_correspondence: bool,
        step_dt: f64,
        seed: u64,
        params: Option<Bound<'_, PyAny>>,
    ) -> PyResult<usize> {
        let task = task.parse::<data::Task>().map_err(PyValueError::new_err)?;
        let domain = domain.parse::<data::Domain>().map_err(PyValueError::new_err)?;
        let params = match params {
            Some(p) => to_json(py, &p)?,
            None => serde_json::json!({}),
        };
        let info = data::EpisodeInfo {
            hand,
            task,
            domain,
            joint_names,
            n_hand,
            n_object,
            object_correspondence,
            step_dt,
            seed,
            params,
        };
        self.with(|w| w.begin_episode(info))
    }

    /// Appends one step: `hand` (n_hand, 3), `object` (n_object, 3), `q` and `u` (dof,),
    /// `particle_action` (n_hand, 3), and for rigid objects `object_pose` (7,) as
    /// x, y, z, qx, qy, qz, qw; float32 or float64.
    #[pyo3(signature = (hand, object, q, u, particle_action, object_pose = None))]
    fn write_step(
        &self,
        hand: &Bound<'_, PyAny>,
        object: &Bound<'_, PyAny>,
        q: &Bound<'_, PyAny>,
        u: &Bound<'_, PyAny>,
        particle_action: &Bound<'_, PyAny>,
        object_pose: Option<Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let hand = points(hand, "hand", None)?;
        let object = points(object, "object", None)?;
        let (_, q) = f32_array(q, "q", &[None])?;
        let (_, u) = f32_array(u, "u", &[None])?;
        let pa = points(particle_action, "particle_action", None)?;
        let object_pose = match object_pose {
            Some(p) => {
                let (_, v) = f32_array(&p, "object_pose", &[Some(7)])?;
                let mut a = [0.0f32; 7];
                a.copy_from_slice(&v);
                Some(a)
            }
            None => None,
        };
        self.with(|w| {
            w.write_step(&data::StepRecord {
                hand: &hand,
                object: &object,
                q: &q,
                u: &u,
                particle_action: &pa,
                object_pose,
            })
        })
    }

    /// Closes the open episode; returns its index.
    fn end_episode(&self) -> PyResult<usize> {
        self.with(|w| w.end_episode())
    }

    /// Stores a file as an attachment (once per name).
    fn attach(&self, name: &str, media_type: &str, data: &[u8]) -> PyResult<()> {
        self.with(|w| w.attach(name, media_type, data))
    }

    /// Writes the index and closes the file; returns the number of complete episodes.
    fn finish(&self, py: Python<'_>) -> PyResult<usize> {
        let w = self.inner.lock().map_err(|_| DataError::new_err("writer lock poisoned"))?.take();
        let w = w.ok_or_else(|| DataError::new_err("the writer is finished"))?;
        let report = py.detach(|| w.finish()).map_err(data_err)?;
        Ok(report.episodes)
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    fn __exit__(
        &self,
        py: Python<'_>,
        _exc_type: Option<Bound<'_, PyAny>>,
        _exc: Option<Bound<'_, PyAny>>,
        _tb: Option<Bound<'_, PyAny>>,
    ) -> PyResult<bool> {
        let open = self.inner.lock().map(|g| g.is_some()).unwrap_or(false);
        if open {
            self.finish(py)?;
        }
        Ok(false)
    }
}

/// Reads a PLY file: returns `(points, properties)` with points `(N, 3)`
/// float32 and properties a dict of name -> `(N,)` float32.
#[pyfunction]
fn read_ply<'py>(py: Python<'py>, path: PathBuf) -> PyResult<(Py<PyAny>, Bound<'py, PyDict>)> {
    let cloud = py.detach(|| data::read_ply(&path)).map_err(data_err)?;
    let props = PyDict::new(py);
    for (name, values) in cloud.properties {
        props.set_item(name, numpy::PyArray1::from_vec(py, values))?;
    }
    Ok((points_array(py, cloud.points)?, props))
}

/// Writes `points` `(N, 3)` and optional per-point `properties` as PLY
/// (binary little-endian unless `ascii`).
#[pyfunction]
#[pyo3(signature = (path, points, properties = None, *, ascii = false))]
fn write_ply(
    py: Python<'_>,
    path: PathBuf,
    points: &Bound<'_, PyAny>,
    properties: Option<Bound<'_, PyDict>>,
    ascii: bool,
) -> PyResult<()> {
    let pts = crate::convert::points(points, "points", None)?;
    let n = pts.len();
    let mut cloud = data::Cloud::from_points(pts);
    if let Some(props) = properties {
        for (k, v) in props.iter() {
            let name: String = k.extract()?;
            let (_, values) = f32_array(&v, &format!("properties[{name:?}]"), &[Some(n)])?;
            cloud.properties.push((name, values));
        }
    }
    let encoding = if ascii { data::PlyEncoding::Ascii } else { data::PlyEncoding::BinaryLittleEndian };
    py.detach(|| data::write_ply(&path, &cloud, encoding)).map_err(data_err)
}
