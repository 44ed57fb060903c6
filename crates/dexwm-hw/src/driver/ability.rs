//! PSYONIC Ability Hand driver: position commands and read-only probes in
//! PPP framing, replies of variant 1 (positions, currents, touch).
//!
//! Safe state: leave API mode (`7C`); the hand's own controller takes over
//! and holds its grip. Its firmware also leaves API mode by itself 300 ms
//! after the last valid frame, so a dead host never leaves it driven.

use super::{Core, DriverOptions, FaultCounts, Hand, HandState};
use crate::codec::ppp::{Unstuffer, stuff};
use crate::codec::psyonic::{self as ah, Mode, Reply, Variant};
use crate::error::{HwError, Result};
use crate::link::{Link, read_until};
use std::time::Instant;

/// The built-in hand's joints in the device's channel order
/// (index, middle, ring, pinky, thumb flexor, thumb rotator).
pub const CHANNEL_JOINTS: [&str; ah::CHANNELS] =
    ["index_q1", "middle_q1", "ring_q1", "pinky_q1", "thumb_q2", "thumb_q1"];
/// Amperes per raw current unit (the vendor wrappers' constant).
pub const RAW_PER_AMP: f64 = 620.606079;

/// A PSYONIC Ability Hand.
pub struct AbilityHand {
    core: Core,
    address: u8,
    unstuffer: Unstuffer,
}

impl AbilityHand {
    /// Opens the hand on `link` and reads its state.
    pub fn open(link: Box<dyn Link>, hand: &dexwm_kin::Hand, options: &DriverOptions) -> Result<Self> {
        let mut h = Self {
            core: Core::new(link, hand, &CHANNEL_JOINTS, options)?,
            address: ah::DEFAULT_ADDRESS,
            unstuffer: Unstuffer::default(),
        };
        let s = h.read_state()?;
        h.core.safety.reset(&s.position, Instant::now());
        Ok(h)
    }

    /// Sends a logical frame and waits for a valid reply, with retries.
    fn transact(&mut self, frame: &[u8], what: &str) -> Result<Reply> {
        let mut wire = Vec::with_capacity(frame.len() + 4);
        stuff(frame, &mut wire);
        for attempt in 0..=self.core.options.retries {
            if attempt > 0 {
                self.core.faults.retries += 1;
            }
            self.core.link.write_all(&wire)?;
            let mut got: Option<Reply> = None;
            let (unstuffer, faults) = (&mut self.unstuffer, &mut self.core.faults);
            read_until(self.core.link.as_mut(), self.core.options.timeout, &mut |bytes| {
                for f in unstuffer.push_all(bytes) {
                    match ah::decode_reply(&f) {
                        Ok(r) => got = Some(r),
                        Err(HwError::Checksum(_)) => faults.checksum_errors += 1,
                        Err(_) => faults.bad_frames += 1,
                    }
                }
                got.is_some()
            })?;
            if let Some(r) = got {
                return Ok(r);
            }
            self.core.faults.timeouts += 1;
            // A partial frame of the lost reply must not prefix the next one.
            self.unstuffer = Unstuffer::default();
        }
        Err(self.core.timeout(&format!("the Ability Hand ({what})")))
    }

    fn state(&self, r: &Reply) -> HandState {
        let mut position = vec![0.0; self.core.joints.len()];
        let mut effort = vec![0.0; self.core.joints.len()];
        for (k, &j) in self.core.map.iter().enumerate() {
            position[j] = r.position_deg[k].to_radians();
            effort[j] = r.current.map(|c| c[k] as f64 / RAW_PER_AMP).unwrap_or(0.0);
        }
        HandState {
            position,
            velocity: None,
            effort: r.current.map(|_| effort),
            touch: r.touch.map(|t| t.iter().map(|&v| v as f64).collect()),
        }
    }
}

impl Hand for AbilityHand {
    fn name(&self) -> &str {
        &self.core.name
    }

    fn joint_names(&self) -> &[String] {
        &self.core.joints
    }

    fn read_state(&mut self) -> Result<HandState> {
        let r = self.transact(&ah::short_frame(self.address, Mode::ReadOnly as u8 | Variant::V1 as u8), "read")?;
        Ok(self.state(&r))
    }

    fn command(&mut self, q: &[f64]) -> Result<HandState> {
        let target = self.core.safety.filter(q, Instant::now(), &mut self.core.faults)?;
        let raw: [i16; ah::CHANNELS] =
            std::array::from_fn(|k| ah::degrees_to_raw(target[self.core.map[k]].to_degrees()));
        let r =
            self.transact(&ah::control_frame(self.address, Mode::Position, Variant::V1, &raw), "position command")?;
        Ok(self.state(&r))
    }

    fn stop(&mut self) -> Result<()> {
        self.transact(&ah::short_frame(self.address, ah::EXIT_API), "exit API mode").map(|_| ())
    }

    fn faults(&self) -> FaultCounts {
        let mut f = self.core.faults;
        f.skipped_bytes += self.unstuffer.overflows;
        f
    }

    fn last_target(&self) -> Option<&[f64]> {
        self.core.safety.last()
    }
}

impl Drop for AbilityHand {
    fn drop(&mut self) {
        let _ = self.stop();
    }
}
