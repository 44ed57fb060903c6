//! Episodes as the rest of dexwm sees them: a header ([`EpisodeInfo`]), one
//! [`StepRecord`] per model step while writing, dense [`StepArray`]s when read.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Which of the paper's two manipulation tasks an episode belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Task {
    /// Object Pushing: a rigid box on a table.
    Pushing,
    /// Plasticine Reshaping: a block of clay.
    Reshaping,
}

/// Where the data came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Domain {
    /// A simulator: object particles keep their identity over time.
    Sim,
    /// Cameras and a real (or pseudo-real) hand: no correspondence guarantee.
    Real,
}

macro_rules! name_enum {
    ($ty:ident { $($variant:ident => $name:literal),+ $(,)? }) => {
        impl $ty {
            /// The lower-case name used in files and on the command line.
            pub fn as_str(self) -> &'static str {
                match self { $(Self::$variant => $name),+ }
            }
        }
        impl fmt::Display for $ty {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.pad(self.as_str())
            }
        }
        impl FromStr for $ty {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                match s {
                    $($name => Ok(Self::$variant),)+
                    other => Err(format!(
                        concat!("unknown ", stringify!($ty), " {:?}, expected one of: ", $($name, " "),+),
                        other
                    )),
                }
            }
        }
    };
}
name_enum!(Task { Pushing => "pushing", Reshaping => "reshaping" });
name_enum!(Domain { Sim => "sim", Real => "real" });

/// The header of one episode: everything a reader needs to interpret its
/// steps. Stored as an MCAP metadata record named `dexwm.episode`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeInfo {
    /// Hand name (a built-in name such as `leap`, or the URDF robot name).
    pub hand: String,
    /// Task of the episode.
    pub task: Task,
    /// Domain of the episode.
    pub domain: Domain,
    /// Names of the joints in `q` and `u`, in order.
    pub joint_names: Vec<String>,
    /// Hand particles per step.
    pub n_hand: usize,
    /// Object particles per step.
    pub n_object: usize,
    /// Whether object particle `i` is the same material point at every step
    /// (true in simulation, false for perceived clouds).
    pub object_correspondence: bool,
    /// Seconds between two model steps.
    pub step_dt: f64,
    /// Seed the episode was generated with.
    pub seed: u64,
    /// Simulator, sampler or capture parameters, recorded as given.
    pub params: serde_json::Value,
}

impl EpisodeInfo {
    /// Number of joints (the length of `q` and `u`).
    pub fn dof(&self) -> usize {
        self.joint_names.len()
    }
}

/// One model step while writing: the state at step `t` and the action taken
/// from it. Particle arrays are world-frame metres.
#[derive(Debug, Clone, Copy)]
pub struct StepRecord<'a> {
    /// Hand particles X_t^hand, `n_hand` points.
    pub hand: &'a [[f32; 3]],
    /// Object particles X_t^obj, `n_object` points.
    pub object: &'a [[f32; 3]],
    /// Joint state q_t, `dof` values.
    pub q: &'a [f32],
    /// Joint action u_t, `dof` values.
    pub u: &'a [f32],
    /// Particle action Φ(q_t + u_t) − Φ(q_t), `n_hand` displacements.
    pub particle_action: &'a [[f32; 3]],
    /// Pose of a rigid object, `[x, y, z, qx, qy, qz, qw]`, where there is one.
    pub object_pose: Option<[f32; 7]>,
}

/// A dense `steps × rows × cols` array of f32 in row-major order; for
/// particles `cols` is 3, for joints `rows` is 1.
#[derive(Debug, Clone, PartialEq)]
pub struct StepArray {
    steps: usize,
    rows: usize,
    cols: usize,
    data: Vec<f32>,
}

impl StepArray {
    /// An array of zeros.
    pub fn zeros(steps: usize, rows: usize, cols: usize) -> Self {
        Self { steps, rows, cols, data: vec![0.0; steps * rows * cols] }
    }

    /// [`Self::zeros`], or `None` where the size overflows or the memory cannot be
    /// had: for sizes read from a file, which must not abort the process.
    pub fn try_zeros(steps: usize, rows: usize, cols: usize) -> Option<Self> {
        let len = steps.checked_mul(rows)?.checked_mul(cols)?;
        let mut data = Vec::new();
        data.try_reserve_exact(len).ok()?;
        data.resize(len, 0.0);
        Some(Self { steps, rows, cols, data })
    }

    /// Wraps `data`; `None` if its length is not `steps * rows * cols`.
    pub fn from_vec(steps: usize, rows: usize, cols: usize, data: Vec<f32>) -> Option<Self> {
        (data.len() == steps * rows * cols).then_some(Self { steps, rows, cols, data })
    }

    /// `[steps, rows, cols]`.
    pub fn shape(&self) -> [usize; 3] {
        [self.steps, self.rows, self.cols]
    }

    /// Number of steps.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The values of step `t`, `rows * cols` of them; panics if `t` is out of range.
    pub fn step(&self, t: usize) -> &[f32] {
        let n = self.rows * self.cols;
        &self.data[t * n..(t + 1) * n]
    }

    /// Mutable values of step `t`.
    pub fn step_mut(&mut self, t: usize) -> &mut [f32] {
        let n = self.rows * self.cols;
        &mut self.data[t * n..(t + 1) * n]
    }

    /// Step `t` as points; `None` unless `cols == 3`.
    pub fn points(&self, t: usize) -> Option<&[[f32; 3]]> {
        (self.cols == 3).then(|| as_points(self.step(t)))
    }

    /// All values, row-major.
    pub fn as_slice(&self) -> &[f32] {
        &self.data
    }

    /// Takes the values out, row-major.
    pub fn into_vec(self) -> Vec<f32> {
        self.data
    }
}

/// A whole episode read back: its header and dense per-step arrays.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// Position of the episode in its file.
    pub index: usize,
    /// The episode header.
    pub info: EpisodeInfo,
    /// Hand particles, `T × n_hand × 3`.
    pub hand: StepArray,
    /// Object particles, `T × n_object × 3`.
    pub object: StepArray,
    /// Joint states, `T × 1 × dof`.
    pub q: StepArray,
    /// Joint actions, `T × 1 × dof`.
    pub u: StepArray,
    /// Particle actions, `T × n_hand × 3`.
    pub particle_action: StepArray,
    /// Rigid object poses `[x, y, z, qx, qy, qz, qw]`, `T × 1 × 7`, where recorded.
    pub object_pose: Option<StepArray>,
}

impl Episode {
    /// Number of steps.
    pub fn steps(&self) -> usize {
        self.hand.steps()
    }
}

/// Views a flat `[x0, y0, z0, x1, …]` slice as points; a trailing partial
/// point is dropped.
pub fn as_points(flat: &[f32]) -> &[[f32; 3]] {
    let (points, _) = flat.as_chunks::<3>();
    points
}

/// Views points as a flat `[x0, y0, z0, x1, …]` slice.
pub fn as_flat(points: &[[f32; 3]]) -> &[f32] {
    points.as_flattened()
}
