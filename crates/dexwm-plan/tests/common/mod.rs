//! A small clay scene shared by the planner tests: a 4 × 4 × 3 cm block on a 32³ grid.

use dexwm_kin::Skill;
use dexwm_kin::builtin_hand;
use dexwm_sim::mpm::Solver;
use dexwm_sim::{ReshapingConfig, ReshapingSetup, SkillPlacement};

/// The Ability Hand over a small block, 100 tracked particles, 30 substeps per
/// step, skills at their own speed: these tests are about the planner, and
/// the hand-speed cap would more than double their simulation.
pub fn small_setup() -> ReshapingSetup {
    let hand = builtin_hand("ability").expect("built-in hand");
    let config = ReshapingConfig {
        domain_size: 0.2,
        block_size: [0.04, 0.04, 0.03],
        substeps_per_step: 30,
        max_hand_speed: None,
        n_object: 100,
        solver: Solver { grid: 32, ..Solver::default() },
        ..ReshapingConfig::default()
    };
    ReshapingSetup::new(&hand, config).expect("valid small setup")
}

/// A palm press at the clay's centre that changes it measurably.
#[allow(dead_code)] // not every test crate that shares this module presses
pub fn press() -> SkillPlacement {
    SkillPlacement {
        skill: Skill::PalmPress,
        yaw0: 0.4,
        yaw: 0.2,
        close: 0.0,
        depth: 0.014,
        travel: 0.0,
        offset: [0.0, 0.0],
        clearance: 0.002,
        press_to_contact: false,
    }
}
