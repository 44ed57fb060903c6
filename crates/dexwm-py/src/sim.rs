//! dexwm-sim from Python: `collect` (exactly as `dexwm collect`), and the
//! `ReshapingScene` and `PushingScene` to step by hand.

use crate::convert::{points_array, to_json};
use crate::errors::sim_err;
use numpy::IntoPyArray;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::Arc;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(collect, m)?)?;
    m.add_function(wrap_pyfunction!(mpm_substeps, m)?)?;
    m.add_class::<ReshapingScene>()?;
    m.add_class::<PushingScene>()?;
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
    let hand = hand_arg(hand)?;
    let task = task.parse::<dexwm_data::Task>().map_err(PyValueError::new_err)?;
    let config: dexwm_sim::CollectConfig = config_arg(py, config.as_ref(), "config")?;
    let config = config.with_steps(steps);
    // Ctrl-C stops after the episode in flight; the file keeps every finished episode.
    let report = crate::threads::run_stoppable(py, |stop| {
        let job = dexwm_sim::CollectJob { hand: &hand, task, config: &config, seed, episodes, out: &out, resume };
        dexwm_sim::collect_file(&job, stop, &|_| {}, &|_| {})
    })?
    .map_err(sim_err)?;
    Ok(report.written)
}

/// Runs dexwm's MLS-MPM alone on clay particles at `x` `(N, 3)` (unit-cube
/// coordinates, at rest, undeformed, each of volume `particle_volume`) for
/// `substeps`, with the `solver` and `material` tables of `[reshaping.solver]`
/// and `[reshaping.material]` (dicts; None: the defaults) and, optionally, a
/// rigid ball (`sphere`: a dict of `centre`, `radius`, `velocity`, `friction`)
/// moving at a constant velocity. For checking the solver against other MPM
/// codes. Returns the positions after, `(N, 3)`.
#[pyfunction]
#[pyo3(signature = (x, substeps, *, particle_volume, solver = None, material = None, sphere = None))]
fn mpm_substeps(
    py: Python<'_>,
    x: &Bound<'_, PyAny>,
    substeps: usize,
    particle_volume: f64,
    solver: Option<Bound<'_, PyAny>>,
    material: Option<Bound<'_, PyAny>>,
    sphere: Option<Bound<'_, PyAny>>,
) -> PyResult<Py<PyAny>> {
    use dexwm_sim::mpm::{Clay, Material, Mpm, Solver, Sphere};
    use nalgebra::{Matrix3, Vector3};
    let points = crate::convert::points(x, "x", None)?;
    if let Some(p) = points.iter().find(|p| !p.iter().all(|c| (0.0..=1.0).contains(c))) {
        return Err(PyValueError::new_err(format!("x: every point must lie in the unit cube, got {p:?}")));
    }
    if !(particle_volume.is_finite() && particle_volume > 0.0) {
        return Err(PyValueError::new_err(format!("particle_volume: must be positive, got {particle_volume}")));
    }
    let solver: Solver = config_arg(py, solver.as_ref(), "solver")?;
    let material: Material = config_arg(py, material.as_ref(), "material")?;
    let mut ball: Option<Sphere> = sphere.as_ref().map(|s| from_dict(py, s, "sphere")).transpose()?;
    let n = points.len();
    let volume = particle_volume as f32;
    let mut clay = Clay {
        x: points.iter().map(|p| Vector3::from(*p)).collect(),
        v: vec![Vector3::zeros(); n],
        c: vec![Matrix3::zeros(); n],
        f: vec![Matrix3::identity(); n],
        mass: volume * material.density as f32,
        volume,
    };
    let dt = solver.dt as f32;
    let mut mpm = Mpm::new(solver, material).map_err(sim_err)?;
    crate::threads::run(py, || {
        for _ in 0..substeps {
            mpm.substep(&mut clay, ball.as_slice());
            if let Some(b) = ball.as_mut() {
                b.advance(dt);
            }
        }
    })?;
    points_array(py, clay.x.iter().map(|p| [p.x, p.y, p.z]).collect())
}

/// A built-in hand name or a `Hand`, as the Rust hand.
pub fn hand_arg(hand: &Bound<'_, PyAny>) -> PyResult<dexwm_kin::Hand> {
    if let Ok(h) = hand.cast::<crate::kin::Hand>() {
        return Ok(h.get().inner().clone());
    }
    let name: String =
        hand.extract().map_err(|_| PyValueError::new_err("hand: expected a built-in hand name or a Hand"))?;
    dexwm_kin::builtin_hand(&name).map_err(crate::errors::kin_err)
}

/// A config table (or any serde value) from a dict, with its name in errors.
fn from_dict<T: serde::de::DeserializeOwned>(py: Python<'_>, value: &Bound<'_, PyAny>, what: &str) -> PyResult<T> {
    serde_json::from_value(to_json(py, value)?).map_err(|e| PyValueError::new_err(format!("{what}: {e}")))
}

/// A config table from a dict; `None`: the defaults.
fn config_arg<T: serde::de::DeserializeOwned + Default>(
    py: Python<'_>,
    config: Option<&Bound<'_, PyAny>>,
    what: &str,
) -> PyResult<T> {
    config.map_or_else(|| Ok(T::default()), |c| from_dict(py, c, what))
}

/// A joint target from Python, checked (length, finite), clamped into the joint
/// limits and lifted above the table as the collectors do.
fn joint_target(hand: &dexwm_kin::Hand, q: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    let q: Vec<f64> = if let Ok(a) = q.extract::<numpy::PyReadonlyArray1<'_, f64>>() {
        a.as_array().to_vec()
    } else {
        q.extract().map_err(|_| {
            pyo3::exceptions::PyTypeError::new_err(format!("q: expected a float array of shape ({},)", hand.dof()))
        })?
    };
    hand.check_q(&q, "q").map_err(crate::errors::kin_err)?;
    Ok(hand.clamp(&q))
}

/// A scene's start: `q` as given (checked and clamped), or the library's start
/// ([`dexwm_sim::start_q`]: the rest pose raised clear of the object).
fn start_q(hand: &dexwm_kin::Hand, q: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<f64>> {
    if let Some(q) = q {
        return joint_target(hand, q);
    }
    Ok(dexwm_sim::start_q(hand))
}

/// A scene's hand: the argument (see [`hand_arg`]), or the Ability Hand.
fn hand_or_ability(hand: Option<&Bound<'_, PyAny>>) -> PyResult<dexwm_kin::Hand> {
    match hand {
        Some(h) => hand_arg(h),
        None => dexwm_kin::builtin_hand("ability").map_err(crate::errors::kin_err),
    }
}

type Reshaping<'a> = dexwm_sim::ReshapingScene<'a>;
self_cell::self_cell!(
    /// A reshaping scene together with the setup it borrows.
    struct ReshapingCell {
        owner: Arc<dexwm_sim::ReshapingSetup>,
        #[covariant]
        dependent: Reshaping,
    }
);

/// A Plasticine Reshaping scene (MLS-MPM clay on a table, the hand as a moving
/// collider): step it with joint targets and read the particles. `config` is the
/// `reshaping` table of `dexwm collect --config`; `q` the hand's start (default: the
/// rest pose 0.2 m up). `copy()` branches the simulation.
#[pyclass(module = "dexwm_py")]
pub struct ReshapingScene {
    cell: ReshapingCell,
}

impl ReshapingScene {
    /// The Rust scene.
    pub fn scene(&self) -> &dexwm_sim::ReshapingScene<'_> {
        self.cell.borrow_dependent()
    }

    /// The Rust scene, mutable.
    pub fn with_scene_mut<R>(&mut self, f: impl FnOnce(&mut dexwm_sim::ReshapingScene<'_>) -> R) -> R {
        self.cell.with_dependent_mut(|_, s| f(s))
    }
}

#[pymethods]
impl ReshapingScene {
    #[new]
    #[pyo3(signature = (hand = None, *, q = None, config = None))]
    fn new(
        py: Python<'_>,
        hand: Option<&Bound<'_, PyAny>>,
        q: Option<&Bound<'_, PyAny>>,
        config: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let hand = hand_or_ability(hand)?;
        let config: dexwm_sim::ReshapingConfig = config_arg(py, config, "config")?;
        let q = start_q(&hand, q)?;
        let setup = py.detach(|| dexwm_sim::ReshapingSetup::new(&hand, config)).map_err(sim_err)?;
        let cell = ReshapingCell::try_new(Arc::new(setup), |s| s.scene(&q)).map_err(sim_err)?;
        Ok(Self { cell })
    }

    /// The hand's configuration, `(dof,)` float64.
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> Py<PyAny> {
        self.scene().q().to_vec().into_pyarray(py).into_any().unbind()
    }

    /// The hand's name.
    #[getter]
    fn hand(&self) -> String {
        self.scene().setup().hand().name().to_string()
    }

    /// MPM substeps run so far.
    #[getter]
    fn substeps(&self) -> u64 {
        self.scene().substeps()
    }

    /// One model step: the hand moves linearly to the joint target `q` (clamped into
    /// the limits and lifted above the table). Returns the target it used. Refused
    /// (SimulationError) where the hand would move more than the MPM grid allows.
    fn step<'py>(&mut self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Py<PyAny>> {
        let mut target = joint_target(self.scene().setup().hand(), q)?;
        self.scene().setup().clamp_above_table(&mut target);
        py.detach(|| self.with_scene_mut(|s| s.step_to(&target))).map_err(sim_err)?;
        Ok(target.into_pyarray(py).into_any().unbind())
    }

    /// Moves the hand to `q` as a hand on an arm gets there: simulated over one
    /// model step where the move fits one, through the air otherwise (raised by up
    /// to `max_lift` m where the hand would enclose clay). Returns the lift.
    #[pyo3(signature = (q, max_lift = 0.03))]
    fn move_hand(&mut self, py: Python<'_>, q: &Bound<'_, PyAny>, max_lift: f64) -> PyResult<f64> {
        let q = joint_target(self.scene().setup().hand(), q)?;
        py.detach(|| self.with_scene_mut(|s| s.move_hand(&q, max_lift))).map_err(sim_err)
    }

    /// Runs `steps` model steps with the hand still.
    #[pyo3(signature = (steps = 1))]
    fn settle(&mut self, py: Python<'_>, steps: usize) -> PyResult<()> {
        py.detach(|| self.with_scene_mut(|s| s.settle(steps))).map_err(sim_err)
    }

    /// Moves the hand to `q` without simulating the clay (refused where it would overlap the clay).
    fn place_hand(&mut self, q: &Bound<'_, PyAny>) -> PyResult<()> {
        let target = joint_target(self.scene().setup().hand(), q)?;
        self.with_scene_mut(|s| s.place_hand(&target)).map_err(sim_err)
    }

    /// Carries out one skill placement (a dict as in `Planner.plan(...)["placements"]`)
    /// next to the clay as observed now, over `steps` model steps (default: the
    /// planner's 8). Returns the lift the placement needed, or None where the hand
    /// could not be placed.
    #[pyo3(signature = (placement, steps = 8))]
    fn execute_skill(&mut self, py: Python<'_>, placement: &Bound<'_, PyAny>, steps: usize) -> PyResult<Option<f64>> {
        let placement: dexwm_sim::SkillPlacement = from_dict(py, placement, "placement")?;
        py.detach(|| {
            self.with_scene_mut(|s| -> dexwm_sim::Result<Option<f64>> {
                let observed = s.object_particles();
                let plan =
                    dexwm_sim::place_skill(s.setup(), &dexwm_sim::Obstacle::Cloud(&observed), &placement, steps)?;
                s.execute_skill(&plan, &mut |_, _| Ok(()))
            })
        })
        .map_err(sim_err)
    }

    /// Places one skill (a dict as in `Planner.plan(...)["placements"]`) next to
    /// `object` `(N, 3)` (default: the clay as observed now) over `steps` model
    /// steps, as the planner does for every candidate: returns the start
    /// configuration `(dof,)` and the joint target of each step `(steps, dof)`,
    /// float64. With `Hand.particles(scene.hand_particle_set, q)` this is what a
    /// planner written in Python needs to turn a skill into particle actions.
    #[pyo3(signature = (placement, steps = 8, object = None))]
    fn place_skill<'py>(
        &self,
        py: Python<'py>,
        placement: &Bound<'py, PyAny>,
        steps: usize,
        object: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Py<PyAny>, Py<PyAny>)> {
        let placement: dexwm_sim::SkillPlacement = from_dict(py, placement, "placement")?;
        let setup = self.scene().setup();
        let object = match object {
            Some(o) => crate::convert::points(o, "object", None)?,
            None => self.scene().object_particles(),
        };
        let plan =
            dexwm_sim::place_skill(setup, &dexwm_sim::Obstacle::Cloud(&object), &placement, steps).map_err(sim_err)?;
        let dof = plan.q0.len();
        let targets = numpy::ndarray::Array2::from_shape_vec((plan.targets.len(), dof), plan.targets.concat())
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok((plan.q0.into_pyarray(py).into_any().unbind(), targets.into_pyarray(py).into_any().unbind()))
    }

    /// The particle set the scene's hand particles follow (links and local
    /// points): `Hand.particles(set, q)` gives them at any configuration.
    #[getter]
    fn hand_particle_set(&self) -> crate::kin::ParticleSet {
        crate::kin::ParticleSet::from_inner(self.scene().setup().hand_particles.clone())
    }

    /// The tracked object particles `(N, 3)` float32 (the model's and the planner's view).
    fn object_particles<'py>(&self, py: Python<'py>) -> PyResult<Py<PyAny>> {
        points_array(py, self.scene().object_particles())
    }

    /// Every clay particle `(M, 3)` float32.
    fn clay_particles<'py>(&self, py: Python<'py>) -> PyResult<Py<PyAny>> {
        points_array(py, self.scene().clay_world())
    }

    /// The hand's particles `(Nh, 3)` float32 at its configuration.
    fn hand_particles<'py>(&self, py: Python<'py>) -> PyResult<Py<PyAny>> {
        points_array(py, self.scene().hand_particles().map_err(sim_err)?)
    }

    /// An independent copy of the scene (the simulation branches).
    fn copy(&self) -> PyResult<Self> {
        let cell = ReshapingCell::try_new(Arc::clone(self.cell.borrow_owner()), |s| self.scene().with_setup(s))
            .map_err(sim_err)?;
        Ok(Self { cell })
    }

    fn __copy__(&self) -> PyResult<Self> {
        self.copy()
    }

    fn __repr__(&self) -> String {
        format!("ReshapingScene(hand={:?}, substeps={})", self.hand(), self.scene().substeps())
    }
}

type Pushing<'a> = dexwm_sim::PushingScene<'a>;
self_cell::self_cell!(
    /// A pushing scene together with the setup it borrows.
    struct PushingCell {
        owner: dexwm_sim::PushingSetup,
        #[covariant]
        dependent: Pushing,
    }
);

/// An Object Pushing scene (rapier: a box on a table, the hand's links as kinematic
/// bodies). `config` is the `pushing` table of `dexwm collect --config`; the box
/// starts at rest at `box_xy` with `box_yaw`; `q` is the hand's start (default: the
/// rest pose 0.2 m up).
#[pyclass(module = "dexwm_py")]
pub struct PushingScene {
    cell: PushingCell,
}

impl PushingScene {
    /// The Rust scene.
    pub fn scene(&self) -> &dexwm_sim::PushingScene<'_> {
        self.cell.borrow_dependent()
    }

    /// The Rust setup.
    pub fn setup(&self) -> &dexwm_sim::PushingSetup {
        self.cell.borrow_owner()
    }

    /// The box's particles now.
    pub fn object_particles_vec(&self) -> Vec<[f32; 3]> {
        self.scene().object_particles()
    }
}

#[pymethods]
impl PushingScene {
    #[new]
    #[pyo3(signature = (hand = None, *, q = None, box_xy = (0.0, 0.0), box_yaw = 0.0, config = None))]
    fn new(
        py: Python<'_>,
        hand: Option<&Bound<'_, PyAny>>,
        q: Option<&Bound<'_, PyAny>>,
        box_xy: (f64, f64),
        box_yaw: f64,
        config: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let hand = hand_or_ability(hand)?;
        if !(box_xy.0.is_finite() && box_xy.1.is_finite() && box_yaw.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "box_xy, box_yaw: expected finite numbers, got {box_xy:?}, {box_yaw}"
            )));
        }
        let config: dexwm_sim::PushingConfig = config_arg(py, config, "config")?;
        let mut q = start_q(&hand, q)?;
        let setup = dexwm_sim::PushingSetup::new(&hand, config).map_err(sim_err)?;
        setup.clamp_above_table(&mut q, &mut hand.scratch());
        let cell = PushingCell::try_new(setup, |s| s.scene(&q, [box_xy.0, box_xy.1], box_yaw)).map_err(sim_err)?;
        Ok(Self { cell })
    }

    /// The hand's configuration, `(dof,)` float64.
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> Py<PyAny> {
        self.scene().q().to_vec().into_pyarray(py).into_any().unbind()
    }

    /// The hand's name.
    #[getter]
    fn hand(&self) -> String {
        self.setup().hand().name().to_string()
    }

    /// Physics frames run so far.
    #[getter]
    fn frames(&self) -> u64 {
        self.scene().frames()
    }

    /// One model step: the hand moves linearly to the joint target `q` (clamped into
    /// the limits and lifted above the table) over the config's frames per step.
    /// Returns the target it used.
    fn step<'py>(&mut self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Py<PyAny>> {
        let mut target = joint_target(self.setup().hand(), q)?;
        self.setup().clamp_above_table(&mut target, &mut self.setup().hand().scratch());
        py.detach(|| self.cell.with_dependent_mut(|_, s| s.step_to(&target)));
        Ok(target.into_pyarray(py).into_any().unbind())
    }

    /// Carries out one push (a dict as in `Planner(task="pushing").plan(...)["placements"]`)
    /// against the box as observed now, over `steps` model steps: the hand is set down
    /// at the start of the line (clear of the box), then pushes.
    #[pyo3(signature = (placement, steps = 10))]
    fn execute_push(&mut self, py: Python<'_>, placement: &Bound<'_, PyAny>, steps: usize) -> PyResult<()> {
        let push: dexwm_sim::PushPlacement = from_dict(py, placement, "placement")?;
        let pose = dexwm_plan::fit_box_pose(self.setup(), &self.scene().object_particles())
            .map_err(crate::plan::closed_loop_err)?;
        let plan = dexwm_sim::place_push(self.setup(), pose.xy, pose.yaw, &push, steps).map_err(sim_err)?;
        py.detach(|| {
            self.cell.with_dependent_mut(|_, s| {
                s.place_hand(&plan.q0);
                for t in &plan.targets {
                    s.step_to(t);
                }
            })
        });
        Ok(())
    }

    /// The box pose fitted to its particles: `((x, y), yaw)`.
    fn fitted_box_pose(&self) -> PyResult<((f64, f64), f64)> {
        let p = dexwm_plan::fit_box_pose(self.setup(), &self.scene().object_particles())
            .map_err(crate::plan::closed_loop_err)?;
        Ok(((p.xy[0], p.xy[1]), p.yaw))
    }

    /// A pushing target: the box's particles `(N, 3)` float32 resting at `xy` with `yaw`.
    #[pyo3(signature = (yaw, xy = (0.0, 0.0)))]
    fn target_at<'py>(&self, py: Python<'py>, yaw: f64, xy: (f64, f64)) -> PyResult<Py<PyAny>> {
        if !(yaw.is_finite() && xy.0.is_finite() && xy.1.is_finite()) {
            return Err(PyValueError::new_err(format!("yaw, xy: expected finite numbers, got {yaw}, {xy:?}")));
        }
        points_array(py, self.setup().box_particles_at([xy.0, xy.1], yaw))
    }

    /// The box pose `[x, y, z, qx, qy, qz, qw]` float32.
    #[getter]
    fn box_pose<'py>(&self, py: Python<'py>) -> Py<PyAny> {
        self.scene().box_pose().to_vec().into_pyarray(py).into_any().unbind()
    }

    /// The box's linear and angular speed (m/s, rad/s).
    #[getter]
    fn box_speed(&self) -> (f32, f32) {
        self.scene().box_speed()
    }

    /// The object particles `(N, 3)` float32: the box's surface points moved with it.
    fn object_particles<'py>(&self, py: Python<'py>) -> PyResult<Py<PyAny>> {
        points_array(py, self.scene().object_particles())
    }

    /// The hand's particles `(Nh, 3)` float32 at its configuration.
    fn hand_particles<'py>(&self, py: Python<'py>) -> PyResult<Py<PyAny>> {
        points_array(py, self.scene().hand_particles())
    }

    fn __repr__(&self) -> String {
        format!("PushingScene(hand={:?}, frames={})", self.hand(), self.scene().frames())
    }
}
