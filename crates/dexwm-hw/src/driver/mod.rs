//! The [`Hand`] trait the planner and the CLI drive, the safety layer every
//! driver applies, and the three drivers.

mod ability;
mod leap;
mod xhand;

pub use ability::AbilityHand;
pub use leap::LeapHand;
pub use xhand::XHandHand;

use crate::error::{HwError, Result};
use crate::link::SerialLink;
use serde::Serialize;
use std::time::{Duration, Instant};

/// What a hand reports, in the kinematic hand's actuated-joint order and SI units.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HandState {
    /// Joint positions (rad).
    pub position: Vec<f64>,
    /// Joint velocities (rad/s), where the device reports them.
    pub velocity: Option<Vec<f64>>,
    /// Motor currents (A) or raw effort, where reported (per hand docs).
    pub effort: Option<Vec<f64>>,
    /// Touch sensor values (raw), where reported.
    pub touch: Option<Vec<f64>>,
}

/// Faults a driver met and handled, counted since it opened.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct FaultCounts {
    /// Transactions without a complete reply in time.
    pub timeouts: u64,
    /// Frames with a bad checksum or CRC.
    pub checksum_errors: u64,
    /// Frames that parsed but made no sense (length, layout, wrong ID).
    pub bad_frames: u64,
    /// Transactions retried.
    pub retries: u64,
    /// Bytes skipped while resynchronising.
    pub skipped_bytes: u64,
    /// Error codes reported by the device.
    pub device_errors: u64,
    /// Targets moved into the joint limits.
    pub clamped: u64,
    /// Targets slowed to the speed limit.
    pub rate_limited: u64,
}

/// Options shared by the drivers.
#[derive(Debug, Clone, PartialEq)]
pub struct DriverOptions {
    /// Baud rate (`None`: the hand's default).
    pub baud: Option<u32>,
    /// Deadline of one transaction.
    pub timeout: Duration,
    /// Retries of a transaction before it fails.
    pub retries: u32,
    /// Fastest joint motion the safety layer lets through (rad/s).
    pub max_speed: f64,
}

impl Default for DriverOptions {
    fn default() -> Self {
        Self { baud: None, timeout: Duration::from_millis(50), retries: 2, max_speed: 2.0 }
    }
}

/// A hand on a serial link.
pub trait Hand: Send {
    /// The kinematic hand's name.
    fn name(&self) -> &str;
    /// Actuated joints, in the order of every vector here.
    fn joint_names(&self) -> &[String];
    /// Reads the joint state (and keeps the device's watchdog fed).
    fn read_state(&mut self) -> Result<HandState>;
    /// Sends joint targets (rad) through the safety layer; returns the state read back.
    fn command(&mut self, q: &[f64]) -> Result<HandState>;
    /// Puts the hand in its safe state (documented per driver).
    fn stop(&mut self) -> Result<()>;
    /// Faults handled so far.
    fn faults(&self) -> FaultCounts;
    /// The targets the safety layer let through last.
    fn last_target(&self) -> Option<&[f64]>;
}

/// What every driver holds: the link, the joint mapping, the safety layer, the counters.
pub(crate) struct Core {
    pub link: Box<dyn crate::link::Link>,
    pub name: String,
    pub joints: Vec<String>,
    /// Per device channel, its index among the hand's actuated joints.
    pub map: Vec<usize>,
    pub safety: Safety,
    pub faults: FaultCounts,
    pub options: DriverOptions,
}

impl Core {
    /// Maps `device_joints` onto `hand` and drops stale input on the link.
    pub fn new(
        mut link: Box<dyn crate::link::Link>,
        hand: &dexwm_kin::Hand,
        device_joints: &[&str],
        options: &DriverOptions,
    ) -> Result<Self> {
        let map = channel_map(hand, device_joints)?;
        link.flush_input()?;
        Ok(Self {
            link,
            name: hand.name().into(),
            joints: hand.joint_names()[hand.mount_dof()..].to_vec(),
            map,
            safety: Safety::new(hand, options.max_speed)?,
            faults: FaultCounts::default(),
            options: options.clone(),
        })
    }

    /// The error of a transaction that got no reply after its retries.
    pub fn timeout(&self, what: &str) -> HwError {
        HwError::Timeout {
            port: self.link.name().into(),
            what: what.into(),
            ms: self.options.timeout.as_millis() as u64 * (self.options.retries as u64 + 1),
        }
    }
}

/// Joint limits, speed limit and NaN refusal, between the caller and the wire.
#[derive(Debug, Clone)]
pub struct Safety {
    /// Lower limits (rad).
    pub lower: Vec<f64>,
    /// Upper limits (rad).
    pub upper: Vec<f64>,
    /// Fastest motion (rad/s).
    pub max_speed: f64,
    last: Option<(Vec<f64>, Instant)>,
}

/// Longest time step the rate limit credits: after a pause, targets still ramp.
pub const MAX_RATE_STEP: Duration = Duration::from_millis(100);

impl Safety {
    /// Limits of the actuated joints of `hand`.
    pub fn new(hand: &dexwm_kin::Hand, max_speed: f64) -> Result<Self> {
        if !(max_speed.is_finite() && max_speed > 0.0) {
            return Err(HwError::Refused(format!("max speed must be positive, got {max_speed}")));
        }
        let m = hand.mount_dof();
        Ok(Self { lower: hand.lower()[m..].to_vec(), upper: hand.upper()[m..].to_vec(), max_speed, last: None })
    }

    /// Starts the rate limit from a measured position.
    pub fn reset(&mut self, from: &[f64], now: Instant) {
        self.last = Some((from.to_vec(), now));
    }

    /// The last target let through.
    pub fn last(&self) -> Option<&[f64]> {
        self.last.as_ref().map(|(q, _)| q.as_slice())
    }

    /// The target to send for `q` at `now`: refused if the size is wrong or a
    /// value is not finite; clamped into the limits; each joint moved at most
    /// `max_speed · dt` from the last target.
    pub fn filter(&mut self, q: &[f64], now: Instant, faults: &mut FaultCounts) -> Result<Vec<f64>> {
        if q.len() != self.lower.len() {
            return Err(HwError::Refused(format!(
                "{} joint targets given, the hand has {}",
                q.len(),
                self.lower.len()
            )));
        }
        if let Some(i) = q.iter().position(|v| !v.is_finite()) {
            return Err(HwError::Refused(format!("joint target {i} is {}", q[i])));
        }
        let mut out: Vec<f64> =
            q.iter().zip(self.lower.iter().zip(&self.upper)).map(|(v, (lo, hi))| v.clamp(*lo, *hi)).collect();
        if out != q {
            faults.clamped += 1;
        }
        if let Some((prev, t)) = &self.last {
            let dt = now.saturating_duration_since(*t).min(MAX_RATE_STEP).as_secs_f64();
            let step = self.max_speed * dt;
            let mut limited = false;
            for (o, p) in out.iter_mut().zip(prev) {
                let c = o.clamp(p - step, p + step);
                limited |= c != *o;
                *o = c;
            }
            faults.rate_limited += u64::from(limited);
        }
        self.last = Some((out.clone(), now));
        Ok(out)
    }
}

/// Where each device channel's joint is in the hand's actuated joints.
pub fn channel_map(hand: &dexwm_kin::Hand, device_joints: &[&str]) -> Result<Vec<usize>> {
    let names = &hand.joint_names()[hand.mount_dof()..];
    if names.len() != device_joints.len() {
        return Err(HwError::Hand {
            hand: hand.name().into(),
            reason: format!("has {} actuated joints; the device drives {}", names.len(), device_joints.len()),
        });
    }
    device_joints
        .iter()
        .map(|d| {
            names.iter().position(|n| n == d).ok_or_else(|| HwError::Hand {
                hand: hand.name().into(),
                reason: format!("has no joint {d:?}, which the device drives (joints: {})", names.join(", ")),
            })
        })
        .collect()
}

/// Which driver a hand name uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protocol {
    /// PSYONIC Ability Hand (PPP-framed UART/RS-485).
    Ability,
    /// LEAP Hand (Dynamixel Protocol 2.0).
    Leap,
    /// Robotera XHand (RS-485, experimental).
    XHand,
}

impl Protocol {
    /// The protocol of a built-in hand.
    pub fn of_hand(name: &str) -> Result<Self> {
        match name {
            "ability" => Ok(Protocol::Ability),
            "leap" => Ok(Protocol::Leap),
            "xhand" => Ok(Protocol::XHand),
            other => Err(HwError::Hand {
                hand: other.into(),
                reason: "no serial driver; drivers exist for ability, leap and xhand (experimental)".into(),
            }),
        }
    }

    /// Default baud rate.
    pub fn default_baud(self) -> u32 {
        match self {
            Protocol::Ability => 460_800,
            Protocol::Leap => 4_000_000,
            Protocol::XHand => 3_000_000,
        }
    }
}

/// Opens the driver of `hand` on `port`.
pub fn open(hand: &dexwm_kin::Hand, port: &str, options: &DriverOptions) -> Result<Box<dyn Hand>> {
    let protocol = Protocol::of_hand(hand.name())?;
    let link = SerialLink::open(port, options.baud.unwrap_or(protocol.default_baud()))?;
    Ok(match protocol {
        Protocol::Ability => Box::new(AbilityHand::open(Box::new(link), hand, options)?),
        Protocol::Leap => Box::new(LeapHand::open(Box::new(link), hand, options)?),
        Protocol::XHand => Box::new(XHandHand::open(Box::new(link), hand, options)?),
    })
}
