//! The hand spec: what a URDF cannot say. Written in TOML next to the URDF.
//!
//! ```toml
//! name = "leap"
//! actuated = ["1", "0", "2", "3"]        # joint order of q; default: every independent joint in tree order
//! rest = { "12" = 0.2 }                  # rest values (default 0, clamped into the limits)
//! palm = "palm_lower"                    # the palm link
//!
//! [mount]                                # the arm: world pose of the URDF root
//! xyz = [0.0, 0.0, 0.2]                  # rest wrist position (m)
//! rpy = [0.0, 1.5708, 0.0]               # fixed orientation of the root in the wrist frame
//! actuated = ["x", "y", "z", "yaw"]      # mount coordinates that lead q
//!
//! [[fingers]]
//! name = "index"                         # thumb, index, middle, ring or little
//! joints = ["1", "0", "2", "3"]
//! tip = "index_tip_head"                 # fingertip link
//!
//! [particles]
//! reshaping = 200                        # particles per task
//! pushing = 50
//! surface_samples = 20000                # dense surface samples before FPS
//! seed = 0
//! density = { palm_lower = 0.5 }         # per-link sampling weight (default 1)
//! ```

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One coordinate of the arm that carries the hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MountAxis {
    /// World x (m).
    X,
    /// World y (m).
    Y,
    /// World z (m).
    Z,
    /// Rotation about world x (rad).
    Roll,
    /// Rotation about world y (rad).
    Pitch,
    /// Rotation about world z (rad).
    Yaw,
}

impl MountAxis {
    /// All six, in the order they lead q.
    pub const ALL: [MountAxis; 6] = [Self::X, Self::Y, Self::Z, Self::Roll, Self::Pitch, Self::Yaw];

    /// Joint name of the coordinate in q, e.g. `mount_yaw`.
    pub fn joint_name(self) -> &'static str {
        match self {
            Self::X => "mount_x",
            Self::Y => "mount_y",
            Self::Z => "mount_z",
            Self::Roll => "mount_roll",
            Self::Pitch => "mount_pitch",
            Self::Yaw => "mount_yaw",
        }
    }
}

fn default_mount_axes() -> Vec<MountAxis> {
    vec![MountAxis::X, MountAxis::Y, MountAxis::Z, MountAxis::Yaw]
}

/// Where the hand sits: the wrist pose of an arm, of which planners move some coordinates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountSpec {
    /// Rest wrist position in the world (m).
    #[serde(default = "default_mount_xyz")]
    pub xyz: [f64; 3],
    /// Fixed orientation (roll, pitch, yaw, fixed axes) of the URDF root in the wrist frame.
    #[serde(default)]
    pub rpy: [f64; 3],
    /// Mount coordinates that are part of q, in the order of [`MountAxis::ALL`].
    #[serde(default = "default_mount_axes")]
    pub actuated: Vec<MountAxis>,
}

fn default_mount_xyz() -> [f64; 3] {
    [0.0, 0.0, 0.2]
}

impl Default for MountSpec {
    fn default() -> Self {
        Self { xyz: default_mount_xyz(), rpy: [0.0; 3], actuated: default_mount_axes() }
    }
}

/// The digits motion primitives refer to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Finger {
    /// Thumb.
    Thumb,
    /// Index finger.
    Index,
    /// Middle finger.
    Middle,
    /// Ring finger.
    Ring,
    /// Little finger.
    Little,
}

impl Finger {
    /// The name in hand specs (`thumb`, `index`, `middle`, `ring`, `little`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Thumb => "thumb",
            Self::Index => "index",
            Self::Middle => "middle",
            Self::Ring => "ring",
            Self::Little => "little",
        }
    }
}

/// A finger group: its joints (a subset of the actuated joints) and fingertip link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FingerSpec {
    /// Which digit.
    pub name: Finger,
    /// Its actuated joints, base to tip.
    pub joints: Vec<String>,
    /// Its fingertip link.
    pub tip: String,
}

/// How particles are drawn on the hand's surface.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticleSpec {
    /// Particles for Plasticine Reshaping (the paper: 200).
    #[serde(default = "default_reshaping")]
    pub reshaping: usize,
    /// Particles for Object Pushing (the paper: 50).
    #[serde(default = "default_pushing")]
    pub pushing: usize,
    /// Dense surface samples drawn by area before farthest-point sampling.
    #[serde(default = "default_samples")]
    pub surface_samples: usize,
    /// Seed of the surface sampling.
    #[serde(default)]
    pub seed: u64,
    /// Per-link weight of the sampling density (default 1; 0 excludes a link).
    #[serde(default)]
    pub density: BTreeMap<String, f64>,
}

fn default_reshaping() -> usize {
    200
}
fn default_pushing() -> usize {
    50
}
fn default_samples() -> usize {
    20_000
}

impl Default for ParticleSpec {
    fn default() -> Self {
        Self {
            reshaping: default_reshaping(),
            pushing: default_pushing(),
            surface_samples: default_samples(),
            seed: 0,
            density: BTreeMap::new(),
        }
    }
}

/// Everything about a hand that its URDF does not say. Every field has a
/// default, so `HandSpec::default_for("name")` serves any URDF: all
/// independent joints actuated in tree order, the default mount, no finger
/// groups, 200/50 particles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandSpec {
    /// Hand name.
    pub name: String,
    /// One line about the hand and where its numbers come from.
    #[serde(default)]
    pub description: String,
    /// Actuated joints in q order; `None` means every independent joint in tree order.
    #[serde(default)]
    pub actuated: Option<Vec<String>>,
    /// Rest values by joint name (default 0, clamped into the limits).
    #[serde(default)]
    pub rest: BTreeMap<String, f64>,
    /// The palm link.
    #[serde(default)]
    pub palm: Option<String>,
    /// The arm mount.
    #[serde(default)]
    pub mount: MountSpec,
    /// Finger groups for motion primitives.
    #[serde(default)]
    pub fingers: Vec<FingerSpec>,
    /// Particle sampling.
    #[serde(default)]
    pub particles: ParticleSpec,
}

impl HandSpec {
    /// The spec with every default, for a URDF with no spec file.
    pub fn default_for(name: &str) -> Self {
        Self {
            name: name.to_string(),
            description: String::new(),
            actuated: None,
            rest: BTreeMap::new(),
            palm: None,
            mount: MountSpec::default(),
            fingers: Vec::new(),
            particles: ParticleSpec::default(),
        }
    }

    /// Parses TOML; `source` names the file (or `<built-in NAME>`) in errors.
    pub fn from_toml(text: &str, source: &std::path::Path) -> Result<Self, crate::KinError> {
        toml::from_str(text).map_err(|e| crate::KinError::Spec { path: source.to_path_buf(), reason: e.to_string() })
    }

    /// Writes TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// The finger group of `finger`, if the spec has one.
    pub fn finger(&self, finger: Finger) -> Option<&FingerSpec> {
        self.fingers.iter().find(|f| f.name == finger)
    }
}
