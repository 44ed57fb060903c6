//! dexwm-kin from Python: `Hand`, `ParticleSet`, `builtin_hands`,
//! `farthest_point_sampling`.

use crate::convert::{f32_array, points_array};
use crate::errors::kin_err;
use dexwm_kin as kin;
use numpy::ndarray::{Array1, Array3};
use numpy::{IntoPyArray, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use std::path::PathBuf;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Hand>()?;
    m.add_class::<ParticleSet>()?;
    m.add_function(wrap_pyfunction!(builtin_hands, m)?)?;
    m.add_function(wrap_pyfunction!(farthest_point_sampling, m)?)?;
    Ok(())
}

/// Names of the built-in hands.
#[pyfunction]
fn builtin_hands() -> Vec<&'static str> {
    kin::BUILTIN_HANDS.to_vec()
}

/// Indices (int64) of `k` points of `points` `(N, 3)` chosen by farthest-point sampling from `start`.
#[pyfunction]
#[pyo3(signature = (points, k, start = 0))]
fn farthest_point_sampling<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    k: usize,
    start: usize,
) -> PyResult<Py<PyAny>> {
    let (_, v) = f32_array(points, "points", &[None, Some(3)])?;
    let pts = v.as_chunks::<3>().0.to_vec();
    let idx = py.detach(|| kin::farthest_point_sampling(&pts, k, start));
    Ok(Array1::from_iter(idx.into_iter().map(|i| i as i64)).into_pyarray(py).into_any().unbind())
}

/// Reads joint vectors: `(dof,)` or `(B, dof)` of float32/float64, as f64 rows.
fn joint_rows(obj: &Bound<'_, PyAny>, name: &str, dof: usize) -> PyResult<(bool, Vec<f64>)> {
    let (shape, values): (Vec<usize>, Vec<f64>) = if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f64>>() {
        (a.shape().to_vec(), a.as_array().iter().copied().collect())
    } else if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f32>>() {
        (a.shape().to_vec(), a.as_array().iter().map(|&v| v as f64).collect())
    } else if let Ok(list) = obj.extract::<Vec<f64>>() {
        (vec![list.len()], list)
    } else {
        return Err(PyTypeError::new_err(format!("{name}: expected a float array of shape ({dof},) or (B, {dof})")));
    };
    match shape.as_slice() {
        [n] if *n == dof => Ok((false, values)),
        [_, n] if *n == dof => Ok((true, values)),
        _ => Err(PyValueError::new_err(format!("{name}: expected shape ({dof},) or (B, {dof}), got {shape:?}"))),
    }
}

/// Particles fixed on a hand's surface (see `Hand.sample_particles`).
#[pyclass(module = "dexwm_py", frozen)]
pub struct ParticleSet {
    inner: kin::ParticleSet,
}

impl ParticleSet {
    /// Wraps a Rust particle set.
    pub fn from_inner(inner: kin::ParticleSet) -> Self {
        Self { inner }
    }
}

#[pymethods]
impl ParticleSet {
    /// A particle set from its parts: the link index of each particle and its
    /// position in that link's frame `(N, 3)` (as `links` and `local_points` give).
    #[new]
    fn new(links: Vec<usize>, local_points: Vec<[f64; 3]>) -> PyResult<Self> {
        let (nl, np) = (links.len(), local_points.len());
        let local = local_points.into_iter().map(nalgebra::Point3::from).collect();
        let inner = kin::ParticleSet::from_parts(links, local).ok_or_else(|| {
            PyValueError::new_err(format!("local_points: expected shape ({nl}, 3) to match links, got ({np}, 3)"))
        })?;
        Ok(Self { inner })
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let inner = &slf.get().inner;
        let local: Vec<[f64; 3]> = inner.local_points().iter().map(|p| [p.x, p.y, p.z]).collect();
        let args = (inner.links().to_vec(), local).into_pyobject(slf.py())?.into_any();
        Ok((slf.get_type().into_any(), args))
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Link index of each particle (int64).
    #[getter]
    fn links<'py>(&self, py: Python<'py>) -> Py<PyAny> {
        Array1::from_iter(self.inner.links().iter().map(|&l| l as i64)).into_pyarray(py).into_any().unbind()
    }

    /// Position of each particle in its link frame, `(N, 3)` float64.
    #[getter]
    fn local_points<'py>(&self, py: Python<'py>) -> PyResult<Py<PyAny>> {
        let flat: Vec<f64> = self.inner.local_points().iter().flat_map(|p| [p.x, p.y, p.z]).collect();
        let a = numpy::ndarray::Array2::from_shape_vec((self.inner.len(), 3), flat)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(a.into_pyarray(py).into_any().unbind())
    }
}

/// Where a hand came from, so that it pickles (a worker process loads it again).
#[derive(Clone)]
enum Source {
    Builtin(String),
    Files { urdf: PathBuf, spec: Option<PathBuf>, package_paths: Vec<PathBuf> },
}

/// A hand: kinematic tree + spec. `q` is the mount coordinates (`mount_x`,
/// `mount_y`, `mount_z`, `mount_yaw`) followed by the actuated joints.
/// `Hand("leap")` is a built-in hand, `Hand(urdf=..., spec=...)` any other. A
/// hand pickles as its name or its (absolute) file paths: the process that
/// unpickles a URDF hand must see the same files.
#[pyclass(module = "dexwm_py", frozen)]
pub struct Hand {
    inner: kin::Hand,
    source: Source,
}

impl Hand {
    /// The Rust hand.
    pub fn inner(&self) -> &kin::Hand {
        &self.inner
    }
}

#[pymethods]
impl Hand {
    #[new]
    #[pyo3(signature = (name = None, urdf = None, spec = None, package_paths = Vec::new()))]
    fn new(
        py: Python<'_>,
        name: Option<&str>,
        urdf: Option<PathBuf>,
        spec: Option<PathBuf>,
        package_paths: Vec<PathBuf>,
    ) -> PyResult<Self> {
        match (name, urdf) {
            (Some(name), None) => Self::builtin(name),
            (None, Some(urdf)) => Self::from_urdf(py, urdf, spec, package_paths),
            _ => Err(PyValueError::new_err("Hand: give either a built-in name or urdf= (with an optional spec=)")),
        }
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let py = slf.py();
        let args = match &slf.get().source {
            Source::Builtin(name) => (name.as_str(),).into_pyobject(py)?.into_any(),
            Source::Files { urdf, spec, package_paths } => {
                (None::<&str>, urdf, spec, package_paths).into_pyobject(py)?.into_any()
            }
        };
        Ok((slf.get_type().into_any(), args))
    }

    /// A built-in hand by name (see `builtin_hands()`).
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<Self> {
        Ok(Self { inner: kin::builtin_hand(name).map_err(kin_err)?, source: Source::Builtin(name.to_string()) })
    }

    /// Any hand from its URDF, with an optional hand spec (TOML) and ROS package folders.
    #[staticmethod]
    #[pyo3(signature = (urdf, spec = None, package_paths = Vec::new()))]
    fn from_urdf(py: Python<'_>, urdf: PathBuf, spec: Option<PathBuf>, package_paths: Vec<PathBuf>) -> PyResult<Self> {
        let resolver = kin::MeshResolver { package_paths: package_paths.clone(), ..Default::default() };
        let inner = py.detach(|| kin::Hand::from_files(&urdf, spec.as_deref(), &resolver)).map_err(kin_err)?;
        // Absolute paths, so that a worker with another working directory loads the same files.
        let absolute = |p: &PathBuf| std::path::absolute(p).unwrap_or_else(|_| p.clone());
        let source = Source::Files {
            urdf: absolute(&urdf),
            spec: spec.as_ref().map(absolute),
            package_paths: package_paths.iter().map(absolute).collect(),
        };
        Ok(Self { inner, source })
    }

    /// Hand name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name().to_string()
    }

    /// Length of q.
    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }

    /// Number of leading mount coordinates in q.
    #[getter]
    fn mount_dof(&self) -> usize {
        self.inner.mount_dof()
    }

    /// Names of the q coordinates.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.inner.joint_names().to_vec()
    }

    /// Lower limits of q (-inf where unlimited).
    #[getter]
    fn lower<'py>(&self, py: Python<'py>) -> Py<PyAny> {
        self.inner.lower().to_vec().into_pyarray(py).into_any().unbind()
    }

    /// Upper limits of q (+inf where unlimited).
    #[getter]
    fn upper<'py>(&self, py: Python<'py>) -> Py<PyAny> {
        self.inner.upper().to_vec().into_pyarray(py).into_any().unbind()
    }

    /// What was repaired in the URDF text to read it (a `<limit>` without
    /// `velocity`, a second `<material>`, an undefined `world` link…), one line each.
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.inner.warnings().to_vec()
    }

    /// The spec as TOML.
    #[getter]
    fn spec_toml(&self) -> String {
        self.inner.spec().to_toml()
    }

    /// The URDF text.
    #[getter]
    fn urdf(&self) -> String {
        self.inner.urdf_text().to_string()
    }

    /// The rest configuration, `(dof,)` float64.
    fn rest_q<'py>(&self, py: Python<'py>) -> Py<PyAny> {
        self.inner.rest_q().into_pyarray(py).into_any().unbind()
    }

    /// Particles on the hand's surface; `n` defaults to the spec's reshaping count.
    #[pyo3(signature = (n = None))]
    fn sample_particles(&self, py: Python<'_>, n: Option<usize>) -> PyResult<ParticleSet> {
        let n = n.unwrap_or(self.inner.spec().particles.reshaping);
        let inner = py.detach(|| kin::ParticleSet::sample(&self.inner, n)).map_err(kin_err)?;
        Ok(ParticleSet { inner })
    }

    /// Φ(q): `(N, 3)` float32 for q of shape `(dof,)`, `(B, N, 3)` for `(B, dof)`.
    /// q is clamped into the joint limits.
    fn particles<'py>(&self, py: Python<'py>, particles: &ParticleSet, q: &Bound<'py, PyAny>) -> PyResult<Py<PyAny>> {
        let (batched, qs) = joint_rows(q, "q", self.inner.dof())?;
        if !batched {
            let x = py.detach(|| self.inner.particles(&particles.inner, &qs)).map_err(kin_err)?;
            return points_array(py, x);
        }
        let n = particles.inner.len();
        let rows = qs.len() / self.inner.dof().max(1);
        let mut out = vec![[0.0f32; 3]; rows * n];
        crate::threads::run(py, || self.inner.particles_batch(&particles.inner, &qs, &mut out))?.map_err(kin_err)?;
        let a = Array3::from_shape_vec((rows, n, 3), out.into_flattened())
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(a.into_pyarray(py).into_any().unbind())
    }

    /// Particle action Φ(q + u) − Φ(q), `(N, 3)` float32.
    fn particle_action<'py>(
        &self,
        py: Python<'py>,
        particles: &ParticleSet,
        q: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Py<PyAny>> {
        let (_, q) = joint_rows(q, "q", self.inner.dof())?;
        let (_, u) = joint_rows(u, "u", self.inner.dof())?;
        if q.len() != self.inner.dof() || u.len() != self.inner.dof() {
            return Err(PyValueError::new_err(format!("q and u must each have shape ({},)", self.inner.dof())));
        }
        let a = py.detach(|| self.inner.particle_action(&particles.inner, &q, &u)).map_err(kin_err)?;
        points_array(py, a)
    }

    /// Joint targets of one motion primitive (`skill`: "fingers_pinch", "palm_press",
    /// "thumb_pinch" or "finger_stroke") from `q0` over `steps` model steps: `(steps, dof)`
    /// float64, interpolated linearly and clamped into the limits. `yaw`: wrist rotation
    /// about z (rad); `close`: closing fraction of pinches in [0, 1]; `depth`:
    /// downward travel of a press or a stroke (m); `travel`: a stroke's travel
    /// along the table toward where the index points (m; its curl is in `q0`).
    #[pyo3(signature = (q0, skill, *, yaw = 0.0, close = 0.0, depth = 0.0, travel = 0.0, steps = 8))]
    #[allow(clippy::too_many_arguments)]
    fn skill_targets<'py>(
        &self,
        py: Python<'py>,
        q0: &Bound<'py, PyAny>,
        skill: &str,
        yaw: f64,
        close: f64,
        depth: f64,
        travel: f64,
        steps: usize,
    ) -> PyResult<Py<PyAny>> {
        let (batched, q0) = joint_rows(q0, "q0", self.inner.dof())?;
        if batched {
            return Err(PyValueError::new_err(format!("q0: expected shape ({},)", self.inner.dof())));
        }
        let skill = kin::Skill::from_name(skill).map_err(|e| PyValueError::new_err(format!("skill: {e}")))?;
        let params = kin::SkillParams { skill, yaw, close, depth, travel };
        let rows = kin::skill_targets(&self.inner, &q0, &params, steps).map_err(kin_err)?;
        let a = numpy::ndarray::Array2::from_shape_vec((rows.len(), self.inner.dof()), rows.concat())
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(a.into_pyarray(py).into_any().unbind())
    }

    /// World pose of every link as `(L, 4, 4)` float64 homogeneous matrices.
    fn link_poses<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Py<PyAny>> {
        let (batched, q) = joint_rows(q, "q", self.inner.dof())?;
        if batched {
            return Err(PyValueError::new_err(format!("q: expected shape ({},)", self.inner.dof())));
        }
        let poses = self.inner.link_poses(&q).map_err(kin_err)?;
        let flat: Vec<f64> = poses
            .iter()
            .flat_map(|p| {
                let m = p.to_homogeneous();
                (0..4).flat_map(move |r| (0..4).map(move |c| m[(r, c)]))
            })
            .collect();
        let a = Array3::from_shape_vec((poses.len(), 4, 4), flat).map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(a.into_pyarray(py).into_any().unbind())
    }

    /// Names of the links, in the order of `link_poses` and `ParticleSet.links`.
    #[getter]
    fn link_names(&self) -> Vec<String> {
        self.inner.model().links().iter().map(|l| l.name.clone()).collect()
    }

    /// Names of the URDF's moving joints that have their own coordinate, in file order.
    #[getter]
    fn urdf_joint_names(&self) -> Vec<String> {
        let m = self.inner.model();
        m.independent_joints().iter().map(|&k| m.joints()[k].name.clone()).collect()
    }

    fn __repr__(&self) -> String {
        format!("Hand({:?}, dof={})", self.inner.name(), self.inner.dof())
    }
}
