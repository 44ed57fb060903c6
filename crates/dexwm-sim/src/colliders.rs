//! Hand link geometry as parry/rapier shapes, shared by both simulators.

use dexwm_kin::{Hand, ShapeKind};
use nalgebra::Isometry3;
use rapier3d::prelude::*;

/// An f64 nalgebra isometry as rapier's f32 pose.
pub fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    let t = iso.translation.vector;
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    )
}

/// A link shape as a parry shape and the pose that aligns it with dexwm-kin's convention.
fn shape_collider(kind: &ShapeKind) -> Option<(SharedShape, Pose)> {
    // Parry's cylinders run along y, URDF's along z: turn them by 90° about x.
    let y_to_z = Pose::from_rotation(Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2));
    Some(match kind {
        ShapeKind::Cuboid { half } => {
            (SharedShape::cuboid(half.x as f32, half.y as f32, half.z as f32), Pose::IDENTITY)
        }
        ShapeKind::Sphere { radius } => (SharedShape::ball(*radius as f32), Pose::IDENTITY),
        ShapeKind::Cylinder { radius, half_length } => {
            (SharedShape::cylinder(*half_length as f32, *radius as f32), y_to_z)
        }
        ShapeKind::Capsule { radius, half_length } => {
            (SharedShape::capsule_z(*half_length as f32, *radius as f32), Pose::IDENTITY)
        }
        ShapeKind::Mesh(mesh) => {
            // Meshes collide as their convex hull.
            let points: Vec<Vector> =
                mesh.vertices.iter().map(|v| Vector::new(v.x as f32, v.y as f32, v.z as f32)).collect();
            (SharedShape::convex_hull(&points)?, Pose::IDENTITY)
        }
    })
}

/// Every link with geometry: its index and its shapes with their poses in the link frame.
pub fn link_colliders(hand: &Hand) -> Vec<(usize, Vec<(Pose, SharedShape)>)> {
    let mut out = Vec::new();
    for (l, link) in hand.model().links().iter().enumerate() {
        let shapes: Vec<_> = link
            .shapes
            .iter()
            .filter_map(|s| shape_collider(&s.kind).map(|(shape, inner)| (to_pose(&s.pose) * inner, shape)))
            .collect();
        if !shapes.is_empty() {
            out.push((l, shapes));
        }
    }
    out
}

/// Keeps a kinematic hand above the table (z = 0), which neither simulator
/// can do by contact: raises the wrist until every surface point clears it.
#[derive(Debug, Clone)]
pub struct TableGuard {
    particles: dexwm_kin::ParticleSet,
    clearance: f64,
    mount_z: usize,
}

impl TableGuard {
    /// A guard with `n` surface points and the given clearance (m); `None` without a `mount_z` coordinate.
    pub fn new(hand: &Hand, n: usize, clearance: f64) -> Result<Option<Self>, dexwm_kin::KinError> {
        let Some(mount_z) = hand.q_index("mount_z") else { return Ok(None) };
        Ok(Some(Self { particles: dexwm_kin::ParticleSet::sample(hand, n)?, clearance, mount_z }))
    }

    /// Raises `q`'s wrist so the hand clears the table; returns whether it moved.
    pub fn lift(&self, hand: &Hand, q: &mut [f64], scratch: &mut dexwm_kin::FkScratch) -> bool {
        let poses = hand.fk_into(q, scratch);
        let lowest = self
            .particles
            .links()
            .iter()
            .zip(self.particles.local_points())
            .map(|(&l, p)| (poses[l] * p).z)
            .fold(f64::INFINITY, f64::min);
        let deficit = self.clearance - lowest;
        if deficit > 0.0 {
            q[self.mount_z] += deficit;
            true
        } else {
            false
        }
    }
}
