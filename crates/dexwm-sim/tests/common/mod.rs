//! What the MPM tests share.

use dexwm_sim::mpm::Collider;
use nalgebra::Vector3;

/// No hand: nothing but the table and the walls acts on the clay.
pub struct Nothing;

impl Collider for Nothing {
    fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        None
    }
    fn query(&self, _: Vector3<f32>, _: f32) -> Option<(f32, Vector3<f32>, Vector3<f32>)> {
        None
    }
    fn friction(&self) -> f32 {
        0.0
    }
}
