//! The paper's three reshaping motion primitives, and a fourth of ours (a
//! fingertip drawn through the clay), for any hand with finger groups: each
//! maps a small parameter vector to a sequence of joint targets. Data
//! collection samples them at random; the planner optimises their parameters.

use crate::error::{KinError, Result};
use crate::hand::Hand;
use crate::spec::Finger;
use serde::{Deserialize, Serialize};

/// A motion primitive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Skill {
    /// Rotation about z plus the index finger and thumb closing on each other.
    FingersPinch,
    /// Rotation about z plus a translation along z (pressing down with the palm).
    PalmPress,
    /// Rotation about z plus the thumb's own joints.
    ThumbPinch,
    /// The index finger curled to point down, lowered into the clay and drawn
    /// along the table plane in the direction the hand faces: it carves a
    /// groove and carries the clay ahead of it, which none of the paper's three
    /// does (they press down and squeeze). Ours, not the paper's.
    FingerStroke,
}

impl Skill {
    /// All four.
    pub const ALL: [Skill; 4] = [Skill::FingersPinch, Skill::PalmPress, Skill::ThumbPinch, Skill::FingerStroke];

    /// The paper's three, which the embedded models were trained on.
    pub const PAPER: [Skill; 3] = [Skill::FingersPinch, Skill::PalmPress, Skill::ThumbPinch];

    /// The mount coordinates every skill moves or is placed by.
    pub const MOUNT: [&str; 4] = ["mount_x", "mount_y", "mount_z", "mount_yaw"];

    /// The name in configs and summaries (`fingers_pinch`, `palm_press`, `thumb_pinch`).
    pub fn name(self) -> &'static str {
        match self {
            Self::FingersPinch => "fingers_pinch",
            Self::PalmPress => "palm_press",
            Self::ThumbPinch => "thumb_pinch",
            Self::FingerStroke => "finger_stroke",
        }
    }

    /// The skill called `name` in configs and summaries.
    pub fn from_name(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|s| s.name() == name)
            .ok_or_else(|| KinError::UnknownSkill { name: name.into(), known: Self::ALL.map(Skill::name).join(", ") })
    }

    /// The finger groups of the hand spec the skill closes (a stroke curls its
    /// index before it starts, [`stroke_start`], and holds it).
    pub fn fingers(self) -> &'static [Finger] {
        match self {
            Self::FingersPinch => &[Finger::Index, Finger::Thumb],
            Self::ThumbPinch => &[Finger::Thumb],
            Self::FingerStroke => &[Finger::Index],
            Self::PalmPress => &[],
        }
    }

    /// What `hand` lacks to carry the skill out, one line each: mount
    /// coordinates missing from q, finger groups missing from the spec. Empty
    /// where the hand has all it needs.
    pub fn missing(self, hand: &Hand) -> Vec<String> {
        let mut missing: Vec<String> = Self::MOUNT
            .iter()
            .filter(|name| hand.q_index(name).is_none())
            .map(|name| format!("the mount coordinate {name} in q (the spec's [mount] actuated)"))
            .collect();
        for f in self.fingers() {
            if hand.spec().finger(*f).is_none() {
                let name = f.name();
                missing.push(format!(
                    "the {name} finger group ([[fingers]] with name = \"{name}\", its joints and tip link)"
                ));
            }
        }
        missing
    }
}

/// Parameters of one primitive execution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SkillParams {
    /// Which primitive.
    pub skill: Skill,
    /// Total rotation of the wrist about world z over the execution (rad);
    /// [`twist_about`] turns it about a contact point instead.
    pub yaw: f64,
    /// Closing fraction of the moving fingers in [0, 1] (pinches; for a stroke,
    /// how far its start pose curls the index), 0 for a press.
    pub close: f64,
    /// Downward travel of the wrist (m), for a press and a stroke; 0 for pinches.
    pub depth: f64,
    /// Travel of the wrist along the table plane (m), for a stroke: in the
    /// direction from the wrist to the index tip, after the descent; 0 for the others.
    #[serde(default)]
    pub travel: f64,
}

impl std::str::FromStr for Skill {
    type Err = KinError;
    fn from_str(name: &str) -> Result<Self> {
        Self::from_name(name)
    }
}

impl SkillParams {
    /// `skill` with the amounts it uses and the others zero: a press does not
    /// close, a pinch has no depth, and only a stroke travels.
    pub fn of(skill: Skill, yaw: f64, close: f64, depth: f64, travel: f64) -> Self {
        match skill {
            Skill::PalmPress => Self { skill, yaw, close: 0.0, depth, travel: 0.0 },
            Skill::FingerStroke => Self { skill, yaw, close, depth, travel },
            Skill::FingersPinch | Skill::ThumbPinch => Self { skill, yaw, close, depth: 0.0, travel: 0.0 },
        }
    }
}

/// Share of a stroke's steps that lower the finger (at least one); the rest draw it along.
pub const STROKE_DESCENT: f64 = 0.25;

/// Where a flexion joint moves when its finger closes: toward the end of its
/// range farther from zero; joints whose range is symmetric about zero
/// (abduction, axial rotation) do not move.
pub fn closed_value(hand: &Hand, qi: usize) -> f64 {
    let (lo, hi) = (hand.lower()[qi], hand.upper()[qi]);
    if !(lo.is_finite() && hi.is_finite()) || (lo + hi).abs() < 0.25 * (hi - lo) {
        return hand.rest_q()[qi];
    }
    if hi.abs() >= lo.abs() { hi } else { lo }
}

/// Joint targets of `params` over `steps` model steps from `q0` (`steps` rows of `dof`),
/// interpolated linearly and clamped into the joint limits.
pub fn skill_targets(hand: &Hand, q0: &[f64], params: &SkillParams, steps: usize) -> Result<Vec<Vec<f64>>> {
    hand.check_q(q0, "q0")?;
    if ![params.yaw, params.close, params.depth, params.travel].iter().all(|v| v.is_finite()) {
        return Err(KinError::Particles {
            hand: hand.name().into(),
            reason: format!("skill parameters must be finite: {params:?}"),
        });
    }
    let (iyaw, iz) = (mount_index(hand, "mount_yaw")?, mount_index(hand, "mount_z")?);
    if params.skill == Skill::FingerStroke {
        return stroke_targets(hand, q0, params, steps);
    }
    let fingers = params.skill.fingers();
    let mut moving = Vec::new();
    for f in fingers {
        let group = hand.spec().finger(*f).ok_or_else(|| KinError::Particles {
            hand: hand.name().into(),
            reason: format!("{:?} needs a {f:?} finger group in the hand spec", params.skill),
        })?;
        for j in &group.joints {
            if let Some(qi) = hand.q_index(j) {
                moving.push((qi, closed_value(hand, qi)));
            }
        }
    }
    let close = params.close.clamp(0.0, 1.0);
    let mut out = Vec::with_capacity(steps);
    for t in 1..=steps {
        let s = t as f64 / steps as f64;
        let mut q = q0.to_vec();
        q[iyaw] += params.yaw * s;
        q[iz] -= params.depth * s;
        for &(qi, closed) in &moving {
            q[qi] = q0[qi] + (closed - q0[qi]) * close * s;
        }
        out.push(hand.clamp(&q));
    }
    Ok(out)
}

/// A stroke's targets: the wrist lowered by `depth` over the first
/// [`STROKE_DESCENT`] of the steps, then carried `travel` along the table
/// plane toward where the index tip points, turning by `yaw` about the wrist
/// as it goes; the fingers hold `q0`.
fn stroke_targets(hand: &Hand, q0: &[f64], params: &SkillParams, steps: usize) -> Result<Vec<Vec<f64>>> {
    let (ix, iy, iz, iyaw) = (
        mount_index(hand, "mount_x")?,
        mount_index(hand, "mount_y")?,
        mount_index(hand, "mount_z")?,
        mount_index(hand, "mount_yaw")?,
    );
    let heading = stroke_heading(hand, q0)?;
    let descent = ((steps as f64 * STROKE_DESCENT).round() as usize).clamp(1, steps.max(1));
    let mut out = Vec::with_capacity(steps);
    for t in 1..=steps {
        let down = (t as f64 / descent as f64).min(1.0);
        let along = if steps > descent { (t.saturating_sub(descent)) as f64 / (steps - descent) as f64 } else { down };
        let mut q = q0.to_vec();
        q[iz] -= params.depth * down;
        q[ix] += params.travel * along * heading[0];
        q[iy] += params.travel * along * heading[1];
        q[iyaw] += params.yaw * t as f64 / steps as f64;
        out.push(hand.clamp(&q));
    }
    Ok(out)
}

/// The unit direction in the table plane from the wrist to the index tip at
/// `q` (where a stroke goes); the wrist's yaw where the tip is right below it.
pub fn stroke_heading(hand: &Hand, q: &[f64]) -> Result<[f64; 2]> {
    let (ix, iy, iyaw) =
        (mount_index(hand, "mount_x")?, mount_index(hand, "mount_y")?, mount_index(hand, "mount_yaw")?);
    let tip = index_tip(hand, q)?;
    let d = [tip[0] - q[ix], tip[1] - q[iy]];
    let n = d[0].hypot(d[1]);
    Ok(if n > 1e-6 { [d[0] / n, d[1] / n] } else { [q[iyaw].cos(), q[iyaw].sin()] })
}

/// The index tip's world position at `q`.
pub fn index_tip(hand: &Hand, q: &[f64]) -> Result<[f64; 3]> {
    let group = index_group(hand)?;
    let link = hand.model().link_index(&group.tip).ok_or_else(|| KinError::Particles {
        hand: hand.name().into(),
        reason: format!("the index group's tip link {:?} is not in the model", group.tip),
    })?;
    let p = hand.link_poses(q)?[link].translation.vector;
    Ok([p.x, p.y, p.z])
}

/// A stroke's start pose: `q` with the index finger's joints `curl` of the
/// way from where they are to closed ([`closed_value`]), the rest as they are.
pub fn stroke_start(hand: &Hand, q: &[f64], curl: f64) -> Result<Vec<f64>> {
    hand.check_q(q, "q")?;
    let group = index_group(hand)?;
    let curl = if curl.is_finite() { curl.clamp(0.0, 1.0) } else { 0.0 };
    let mut out = q.to_vec();
    for j in &group.joints {
        if let Some(qi) = hand.q_index(j) {
            out[qi] = q[qi] + (closed_value(hand, qi) - q[qi]) * curl;
        }
    }
    Ok(hand.clamp(&out))
}

/// The hand spec's index finger group, which a stroke curls and leads with.
fn index_group(hand: &Hand) -> Result<&crate::spec::FingerSpec> {
    hand.spec().finger(Finger::Index).ok_or_else(|| KinError::Particles {
        hand: hand.name().into(),
        reason: "a stroke needs an index finger group in the hand spec".into(),
    })
}

/// The index in q of the mount coordinate `name`, which skills move.
fn mount_index(hand: &Hand, name: &str) -> Result<usize> {
    hand.q_index(name).ok_or_else(|| KinError::Particles {
        hand: hand.name().into(),
        reason: format!("skills need the mount coordinate {name} in q"),
    })
}

/// Makes the wrist rotation of `targets` (their `mount_yaw` relative to `q0`'s)
/// a twist about the vertical axis through `pivot` (world x, y in m) instead of
/// about the wrist: each target's `mount_x`/`mount_y` move on the arc that keeps
/// the whole hand turning rigidly about the pivot. With the pivot at the skill's
/// contact point the fingers turn in place on the clay; about the wrist, a
/// 0.6 rad turn sweeps fingertips 10 cm away from it through 6 cm of clay.
pub fn twist_about(hand: &Hand, q0: &[f64], targets: &mut [Vec<f64>], pivot: [f64; 2]) -> Result<()> {
    hand.check_q(q0, "q0")?;
    let (ix, iy, iyaw) =
        (mount_index(hand, "mount_x")?, mount_index(hand, "mount_y")?, mount_index(hand, "mount_yaw")?);
    if !pivot.iter().all(|v| v.is_finite()) {
        return Err(KinError::Particles {
            hand: hand.name().into(),
            reason: format!("pivot must be finite: {pivot:?}"),
        });
    }
    let (rx, ry) = (q0[ix] - pivot[0], q0[iy] - pivot[1]);
    for q in targets.iter_mut() {
        hand.check_q(q, "target")?;
        let (sin, cos) = (q[iyaw] - q0[iyaw]).sin_cos();
        q[ix] += pivot[0] + cos * rx - sin * ry - q0[ix];
        q[iy] += pivot[1] + sin * rx + cos * ry - q0[iy];
    }
    Ok(())
}

#[cfg(test)]
mod name_tests {
    use super::*;
    use serde::de::IntoDeserializer;
    use serde::de::value::{Error, StrDeserializer};

    #[test]
    fn skill_and_finger_names_are_the_ones_specs_and_configs_parse() {
        let de = |s: &'static str| -> StrDeserializer<'static, Error> { s.into_deserializer() };
        for skill in Skill::ALL {
            assert_eq!(Skill::deserialize(de(skill.name())).unwrap(), skill);
        }
        for f in [Finger::Thumb, Finger::Index, Finger::Middle, Finger::Ring, Finger::Little] {
            assert_eq!(Finger::deserialize(de(f.name())).unwrap(), f);
        }
    }
}
