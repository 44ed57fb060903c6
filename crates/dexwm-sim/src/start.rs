//! Where every front end starts a scene: the hand at its rest pose, raised
//! clear of the object, so that the first skill or push places it. One
//! definition for the CLI, the Python module, the target scripts and the tests.

use crate::error::Result;
use crate::pushing::{PushingScene, PushingSetup};
use crate::reshaping::{ReshapingScene, ReshapingSetup};
use dexwm_kin::Hand;

/// How far above its rest pose the hand starts (m): well clear of the clay
/// block and of the box.
pub const START_HEIGHT: f64 = 0.2;

/// The rest pose raised by [`START_HEIGHT`] (where the hand has a mount z).
pub fn start_q(hand: &Hand) -> Vec<f64> {
    let mut q = hand.rest_q();
    if let Some(iz) = hand.q_index("mount_z") {
        q[iz] += START_HEIGHT;
    }
    q
}

impl ReshapingSetup {
    /// The scene a closed loop or a target script starts from: the hand at
    /// [`start_q`], the clay block settled for one model step.
    pub fn start_scene(&self) -> Result<ReshapingScene<'_>> {
        let mut scene = self.scene(&start_q(self.hand()))?;
        scene.settle(1)?;
        Ok(scene)
    }
}

impl PushingSetup {
    /// The scene a closed loop starts from: the box at rest at the origin,
    /// the hand at [`start_q`].
    pub fn start_scene(&self) -> Result<PushingScene<'_>> {
        self.scene(&start_q(self.hand()), [0.0, 0.0], 0.0)
    }
}
