#![doc = include_str!("../README.md")]

mod builtin;
mod error;
mod geometry;
mod hand;
mod hand_mesh;
mod mesh_sequence;
mod model;
mod particles;
mod skills;
mod spec;
mod urdf_text;

pub use builtin::{BUILTIN_HANDS, builtin_hand, builtin_sources};
/// Farthest-point sampling lives with the other point-cloud functions in dexwm-data.
pub use dexwm_cloud::farthest_point_sampling;
pub use error::{KinError, Result};
pub use geometry::{Shape, ShapeKind, TriMesh, load_mesh, sample_surface};
pub use hand::{FkScratch, Hand};
pub use hand_mesh::HandMesh;
pub use mesh_sequence::MeshSequence;
pub use model::{GeometrySource, Joint, JointKind, KinematicModel, Link, MeshResolver, Mimic, pose_from_urdf};
pub use particles::ParticleSet;
pub use skills::{
    STROKE_DESCENT, Skill, SkillParams, closed_value, index_tip, skill_targets, stroke_heading, stroke_start,
    twist_about,
};
pub use spec::{Finger, FingerSpec, HandSpec, MountAxis, MountSpec, ParticleSpec};
