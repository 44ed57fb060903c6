//! Straight-line pushes placed relative to the box: the planner's pushing
//! action (the random collector samples the same line with noise on top).

use crate::error::{Result, config_err};
use crate::pushing::PushingSetup;
use dexwm_kin::FkScratch;
use serde::{Deserialize, Serialize};

/// Where and how one straight-line push runs, relative to the box.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PushPlacement {
    /// Push direction in the table plane (rad, world frame).
    pub direction: f64,
    /// Sideways offset of the line from the box centre (m, to the left of the direction).
    pub offset: f64,
    /// Yaw of the hand relative to the push direction (rad).
    pub yaw: f64,
    /// Distance the wrist travels along the line (m).
    pub distance: f64,
    /// Start gap between the hand's front and the box (m).
    pub gap: f64,
}

/// Start configuration and per-step joint targets of a push.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PushPlan {
    /// Start configuration, above the table.
    pub q0: Vec<f64>,
    /// Target configuration of each model step, within limits and above the table.
    pub targets: Vec<Vec<f64>>,
}

/// The start of a push line: the wrist `gap` behind the box face it meets
/// (the hand's front measured along `direction` with `posture`), offset `side`
/// to the left, yawed `yaw`, at the lowest height the table allows.
#[allow(clippy::too_many_arguments)]
pub(crate) fn push_start(
    setup: &PushingSetup,
    posture: &[f64],
    box_xy: [f64; 2],
    box_yaw: f64,
    direction: f64,
    yaw: f64,
    side: f64,
    gap: f64,
    scratch: &mut FkScratch,
) -> Result<Vec<f64>> {
    let hand = setup.hand();
    let config = setup.config();
    let index = |name: &str| hand.q_index(name);
    let set = |q: &mut [f64], i: Option<usize>, v: f64| {
        if let Some(i) = i {
            q[i] = v;
        }
    };
    let (ix, iy, iyaw) = (index("mount_x"), index("mount_y"), index("mount_yaw"));
    let d = [direction.cos(), direction.sin()];
    let mut q0 = posture.to_vec();
    set(&mut q0, ix, 0.0);
    set(&mut q0, iy, 0.0);
    set(&mut q0, iyaw, yaw);
    let x0 = hand.particles(&setup.hand_particles, &q0)?;
    let front = x0.iter().map(|p| p[0] as f64 * d[0] + p[1] as f64 * d[1]).fold(f64::NEG_INFINITY, f64::max);
    let rel = direction - box_yaw;
    let box_extent = (config.box_size[0] / 2.0 * rel.cos()).abs() + (config.box_size[1] / 2.0 * rel.sin()).abs();
    let back = front + box_extent + gap;
    set(&mut q0, ix, box_xy[0] - d[0] * back - d[1] * side);
    set(&mut q0, iy, box_xy[1] - d[1] * back + d[0] * side);
    let iz = index("mount_z").unwrap_or(0);
    q0[iz] = -1.0;
    setup.clamp_above_table(&mut q0, scratch);
    Ok(q0)
}

/// A push of the box at `box_xy` with `box_yaw` over `steps` model steps: the
/// hand in its rest posture (fingers extended) moves `distance` along the
/// line at constant speed.
pub fn place_push(
    setup: &PushingSetup,
    box_xy: [f64; 2],
    box_yaw: f64,
    placement: &PushPlacement,
    steps: usize,
) -> Result<PushPlan> {
    let p = placement;
    if ![p.direction, p.offset, p.yaw, p.distance, p.gap, box_xy[0], box_xy[1], box_yaw].iter().all(|v| v.is_finite()) {
        return Err(config_err("push placement", format!("must be finite: {p:?} at {box_xy:?}, yaw {box_yaw}")));
    }
    if steps == 0 {
        return Err(config_err("push steps", "must be at least 1"));
    }
    let hand = setup.hand();
    let mut scratch = hand.scratch();
    let posture = hand.rest_q();
    let yaw = p.direction + p.yaw;
    let q0 = push_start(setup, &posture, box_xy, box_yaw, p.direction, yaw, p.offset, p.gap, &mut scratch)?;
    let d = [p.direction.cos(), p.direction.sin()];
    let (ix, iy) = (hand.q_index("mount_x"), hand.q_index("mount_y"));
    let targets = (1..=steps)
        .map(|t| {
            let along = p.distance * t as f64 / steps as f64;
            let mut q = q0.clone();
            if let (Some(ix), Some(iy)) = (ix, iy) {
                q[ix] += d[0] * along;
                q[iy] += d[1] * along;
            }
            setup.clamp_above_table(&mut q, &mut scratch);
            q
        })
        .collect();
    Ok(PushPlan { q0, targets })
}
