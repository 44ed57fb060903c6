#![doc = include_str!("../README.md")]

mod builtin;
mod error;
mod fps;
mod geometry;
mod hand;
mod model;
mod particles;
mod skills;
mod spec;

pub use builtin::{BUILTIN_HANDS, builtin_hand, builtin_sources};
pub use error::{KinError, Result};
pub use fps::farthest_point_sampling;
pub use geometry::{Shape, ShapeKind, TriMesh, load_mesh, sample_surface};
pub use hand::{FkScratch, Hand};
pub use model::{GeometrySource, Joint, JointKind, KinematicModel, Link, MeshResolver, Mimic, pose_from_urdf};
pub use particles::ParticleSet;
pub use skills::{Skill, SkillParams, closed_value, skill_targets};
pub use spec::{Finger, FingerSpec, HandSpec, MountAxis, MountSpec, ParticleSpec};
