//! Where and how one reshaping skill runs next to the clay: the placement
//! the random sampler draws and the planner optimises, its joint targets
//! ([`place_skill`]) and its execution in the simulator
//! ([`ReshapingScene::execute_skill`]). The pushing twin is `push_placement`.

use crate::error::{Result, config_err};
use crate::reshaping::{ReshapingScene, ReshapingSetup};
use dexwm_kin::{Finger, Skill, SkillParams, skill_targets, stroke_start, twist_about};
use serde::{Deserialize, Serialize};

/// A fingertip's position in the table plane, where the hand has that finger.
type TipXY = Option<[f64; 2]>;

/// A placed skill: its start configuration and joint targets.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReshapePlan {
    /// The skill and its parameters.
    pub params: SkillParams,
    /// Start configuration.
    pub q0: Vec<f64>,
    /// Target configuration of each step, above the table.
    pub targets: Vec<Vec<f64>>,
    /// Number of targets the table clamp raised.
    pub table_clamps: usize,
}

impl ReshapePlan {
    /// The joint targets with the wrist raised by `lift` (m), as where the hand
    /// was set down over clay higher than the plan saw.
    pub fn lifted_targets(&self, setup: &ReshapingSetup, lift: f64) -> Vec<Vec<f64>> {
        let iz = setup.hand().q_index("mount_z");
        self.targets
            .iter()
            .map(|t| {
                let mut t = t.clone();
                if let Some(iz) = iz {
                    t[iz] += lift;
                }
                t
            })
            .collect()
    }
}

/// What the hand starts next to: the clay as a block at the origin (data
/// collection) or as observed particles (planning).
#[derive(Debug, Clone, Copy)]
pub enum Obstacle<'a> {
    /// A block of these edge lengths resting on the table, centred at the origin.
    Block([f64; 3]),
    /// Object particles; a hand particle closer than the clearance plus
    /// [`CLOUD_CONTACT_MARGIN`] to one of them touches.
    Cloud(&'a [[f32; 3]]),
}

/// How far from an observed object particle the clay's surface may be (m):
/// about half the spacing of a few hundred particles over a hand-sized block.
pub const CLOUD_CONTACT_MARGIN: f64 = 0.004;

impl Obstacle<'_> {
    /// Centre in the table plane.
    fn centre(&self) -> [f64; 2] {
        match self {
            Obstacle::Block(_) => [0.0, 0.0],
            Obstacle::Cloud(x) => {
                let n = x.len().max(1) as f64;
                [x.iter().map(|p| p[0] as f64).sum::<f64>() / n, x.iter().map(|p| p[1] as f64).sum::<f64>() / n]
            }
        }
    }

    /// Height of the highest point.
    fn top(&self) -> f64 {
        match self {
            Obstacle::Block(b) => b[2],
            Obstacle::Cloud(x) => x.iter().map(|p| p[2] as f64).fold(0.0, f64::max),
        }
    }

    /// Whether any of `hand` comes within `clearance` of the object.
    fn touches(&self, hand: &[[f32; 3]], clearance: f64) -> bool {
        match self {
            Obstacle::Block([bx, by, bz]) => hand.iter().any(|p| {
                let (px, py, pz) = (p[0] as f64, p[1] as f64, p[2] as f64);
                px.abs() < bx / 2.0 + clearance && py.abs() < by / 2.0 + clearance && pz < bz + clearance
            }),
            Obstacle::Cloud(x) => {
                let r2 = (clearance + CLOUD_CONTACT_MARGIN).powi(2);
                hand.iter().any(|p| {
                    x.iter().any(|o| {
                        let d = [(p[0] - o[0]) as f64, (p[1] - o[1]) as f64, (p[2] - o[2]) as f64];
                        d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < r2
                    })
                })
            }
        }
    }
}

/// Where and how one skill runs, relative to the object: the parameters the
/// random sampler draws and the planner optimises.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SkillPlacement {
    /// The primitive.
    pub skill: Skill,
    /// Wrist yaw at the start (rad).
    pub yaw0: f64,
    /// Rotation over the skill (rad): a twist about the vertical axis through the contact point.
    pub yaw: f64,
    /// Closing fraction of pinches in [0, 1]; for a stroke, how far the index curls before it starts.
    pub close: f64,
    /// Downward travel of a press or a stroke (m), from the start height.
    pub depth: f64,
    /// How far a stroke draws the finger along the table plane (m); 0 for the other skills.
    #[serde(default)]
    pub travel: f64,
    /// Offset of the skill's contact point from the object's centre in the table
    /// plane (m); for a stroke, where the curled hand's lowest point starts.
    pub offset: [f64; 2],
    /// Start height of the hand's lowest point above the object's top (m).
    pub clearance: f64,
    /// Where set, a press starts where the hand first comes within the clearance
    /// of the object, lowered as pinches are: the hand's lowest point is a
    /// fingertip, which may lie beyond the object's edge, and a press started
    /// with it just above the top may never touch the object. Off by default,
    /// the press every embedded model was trained on.
    #[serde(default)]
    pub press_to_contact: bool,
}

/// The start configuration and joint targets of `placement` over `steps`
/// model steps next to `obstacle`: the contact point (the palm for a press,
/// the closing fingertips at the end of a pinch, the lowest point of a
/// stroke's curled hand at its start) over the object's centre plus the offset, the rotation a twist of the whole hand about that point, the
/// hand's lowest point `clearance` above the top, pinches (and presses with
/// `press_to_contact`) lowered until the hand would come within the clearance; slowed down where
/// a step would move the hand faster than the simulator allows.
pub fn place_skill(
    setup: &ReshapingSetup,
    obstacle: &Obstacle<'_>,
    placement: &SkillPlacement,
    steps: usize,
) -> Result<ReshapePlan> {
    let SkillPlacement { skill, yaw0, yaw, close, depth, travel, offset, clearance, press_to_contact } = *placement;
    if ![yaw0, yaw, close, depth, travel, offset[0], offset[1], clearance].iter().all(|v| v.is_finite()) {
        return Err(config_err("skill placement", format!("must be finite: {placement:?}")));
    }
    if steps == 0 {
        return Err(config_err("skill placement", "needs at least one step"));
    }
    let hand = setup.hand();
    let need =
        |name: &str| hand.q_index(name).ok_or_else(|| config_err("hand", format!("reshaping needs {name} in q")));
    let (ix, iy, iz, iyaw) = (need("mount_x")?, need("mount_y")?, need("mount_z")?, need("mount_yaw")?);
    let mut q0 = hand.rest_q();
    q0[ix] = 0.0;
    q0[iy] = 0.0;
    q0[iyaw] = yaw0;
    if skill == Skill::FingerStroke {
        q0 = stroke_start(hand, &q0, close)?;
    }
    // Pinches are placed by where their fingers meet at the end of the closing (the
    // twist turns the hand about that point, so it does not move it).
    let pinch_end = match skill {
        Skill::PalmPress | Skill::FingerStroke => None,
        _ => skill_targets(hand, &q0, &SkillParams::of(skill, 0.0, close, 0.0, 0.0), steps)?.pop(),
    };
    // The skill's contact point: the palm for a press; for pinches, the closing fingertips
    // at the end of the motion (between index and thumb, or the thumb alone).
    let model = hand.model();
    let tips_at = |q: &[f64]| -> Result<(TipXY, TipXY)> {
        let poses = hand.link_poses(q)?;
        let tip = |f: Finger| {
            hand.spec()
                .finger(f)
                .and_then(|g| model.link_index(&g.tip))
                .map(|l| [poses[l].translation.x, poses[l].translation.y])
        };
        Ok((tip(Finger::Index), tip(Finger::Thumb)))
    };
    let anchor = match (skill, pinch_end) {
        (Skill::FingersPinch, Some(end)) => match tips_at(&end)? {
            (Some(a), Some(b)) => Some([(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0]),
            _ => None,
        },
        (Skill::ThumbPinch, Some(end)) => tips_at(&end)?.1,
        // A stroke leads with whatever part of the curled hand is lowest (the index tip
        // on most hands), which is what goes into the clay first.
        (Skill::FingerStroke, _) => {
            let x = hand.particles(&setup.hand_particles, &q0)?;
            x.iter().min_by(|a, b| a[2].total_cmp(&b[2])).map(|p| [p[0] as f64, p[1] as f64])
        }
        _ => None,
    };
    let anchor = match anchor {
        Some(a) => a,
        None => {
            let poses = hand.link_poses(&q0)?;
            let palm =
                hand.spec().palm.as_deref().and_then(|n| model.link_index(n)).map(|l| poses[l].translation.vector);
            let x = hand.particles(&setup.hand_particles, &q0)?;
            palm.map(|p| [p.x, p.y]).unwrap_or_else(|| {
                let n = x.len() as f64;
                [x.iter().map(|p| p[0] as f64).sum::<f64>() / n, x.iter().map(|p| p[1] as f64).sum::<f64>() / n]
            })
        }
    };
    let centre = obstacle.centre();
    q0[ix] = centre[0] - anchor[0] + offset[0];
    q0[iy] = centre[1] - anchor[1] + offset[1];
    let contact = [centre[0] + offset[0], centre[1] + offset[1]];
    // Lowest hand point just above the clay top.
    let x = hand.particles(&setup.hand_particles, &q0)?;
    let low = x.iter().map(|p| p[2] as f64).fold(f64::INFINITY, f64::min);
    let top = obstacle.top();
    q0[iz] += top + clearance - low;
    let descend = match skill {
        Skill::FingerStroke => false,
        Skill::PalmPress => press_to_contact,
        Skill::FingersPinch | Skill::ThumbPinch => true,
    };
    if descend {
        // Pinches (and presses to contact) start lower where the fingers straddle the
        // clay: descend while no part of the hand comes within the clearance of the clay.
        let step = 0.002;
        let mut descended = 0.0;
        while descended + step <= top {
            q0[iz] -= step;
            if obstacle.touches(&hand.particles(&setup.hand_particles, &q0)?, clearance) {
                q0[iz] += step;
                break;
            }
            descended += step;
        }
    }
    let params = SkillParams::of(skill, yaw, close, depth, travel);
    // Targets of a parameter set, twisting about the contact point; fingers that
    // would close through the table lift the wrist instead.
    let make = |params: &SkillParams| -> Result<(Vec<Vec<f64>>, usize)> {
        let mut targets = skill_targets(hand, &q0, params, steps)?;
        twist_about(hand, &q0, &mut targets, contact)?;
        let clamps = targets.iter_mut().map(|t| setup.clamp_above_table(t)).filter(|&c| c).count();
        Ok((targets, clamps))
    };
    // Slow the skill down (scale its parameters) where a step would move the hand
    // faster than the simulator allows; the travel is not linear in the parameters.
    let limit = 0.9 * setup.max_travel_per_step();
    let mut params = params;
    let (mut targets, mut table_clamps) = make(&params)?;
    for _ in 0..8 {
        let fastest = fastest_step(setup, &q0, &targets)?;
        if fastest <= limit {
            break;
        }
        let s = 0.95 * limit / fastest;
        // A stroke's curl is its pose, not a motion: it stays.
        let close = if skill == Skill::FingerStroke { params.close } else { params.close * s };
        params =
            SkillParams { yaw: params.yaw * s, close, depth: params.depth * s, travel: params.travel * s, ..params };
        (targets, table_clamps) = make(&params)?;
    }
    Ok(ReshapePlan { params, q0, targets, table_clamps })
}

/// The largest displacement of any hand particle in each step of `targets` from `q0` (m).
fn step_travels(setup: &ReshapingSetup, q0: &[f64], targets: &[Vec<f64>]) -> Result<Vec<f64>> {
    let starts = std::iter::once(q0).chain(targets.iter().map(Vec::as_slice));
    starts.zip(targets).map(|(from, to)| setup.step_travel(from, to)).collect()
}

/// The largest displacement of any hand particle in one step of `targets` from `q0` (m).
pub fn fastest_step(setup: &ReshapingSetup, q0: &[f64], targets: &[Vec<f64>]) -> Result<f64> {
    Ok(step_travels(setup, q0, targets)?.into_iter().fold(0.0, f64::max))
}

/// The skill's peak surface speed as simulated (m/s): the fastest hand
/// particle's travel in a step over the step's duration, which
/// `max_hand_speed` stretches ([`ReshapingSetup::step_duration`]).
pub fn peak_speed(setup: &ReshapingSetup, q0: &[f64], targets: &[Vec<f64>]) -> Result<f64> {
    Ok(step_travels(setup, q0, targets)?.into_iter().map(|t| t / setup.step_duration(t)).fold(0.0, f64::max))
}

/// What [`ReshapingScene::execute_skill`] calls before each step: the scene and the step's joint target.
pub type OnStep<'f, E> = dyn FnMut(&ReshapingScene<'_>, &[f64]) -> std::result::Result<(), E> + 'f;

/// Lifts allowed when the simulator places a hand over clay the observation missed (m).
pub const MAX_PLACEMENT_LIFT: f64 = 0.03;

impl ReshapingScene<'_> {
    /// Carries out a placed skill: places the hand at its start (raised where
    /// the clay is higher than observed), then steps through the targets,
    /// calling `on_step(scene, target)` before each step. Returns the lift, or
    /// `None` where the hand cannot be placed within [`MAX_PLACEMENT_LIFT`].
    pub fn execute_skill<E: From<crate::SimError>>(
        &mut self,
        plan: &ReshapePlan,
        on_step: &mut OnStep<'_, E>,
    ) -> std::result::Result<Option<f64>, E> {
        let Ok(lift) = self.place_hand_above(&plan.q0, MAX_PLACEMENT_LIFT) else {
            return Ok(None);
        };
        for target in plan.lifted_targets(self.setup(), lift) {
            on_step(self, &target)?;
            self.step_to(&target)?;
        }
        Ok(Some(lift))
    }
}
