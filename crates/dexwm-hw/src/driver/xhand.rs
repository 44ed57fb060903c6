//! XHand driver (experimental: the public sources document the frame and
//! payloads but not every command; see the protocol spec). Position commands
//! (`02`) are answered with the full state.
//!
//! The protocol has no read-only request: reading before any target sends
//! passive (mode 0) commands, which relax the joints until the first target.
//! Safe state: hold — position commands at the measured positions.

use super::{Core, DriverOptions, FaultCounts, Hand, HandState};
use crate::codec::xhand::{self as xh, HeaderOrder, JOINTS, JointCommand};
use crate::error::{HwError, Result};
use crate::link::{Link, read_until};
use std::time::Instant;

/// The built-in hand's joints in the device's order.
pub const DEVICE_JOINTS: [&str; JOINTS] = [
    "right_hand_thumb_bend_joint",
    "right_hand_thumb_rota_joint1",
    "right_hand_thumb_rota_joint2",
    "right_hand_index_bend_joint",
    "right_hand_index_joint1",
    "right_hand_index_joint2",
    "right_hand_mid_joint1",
    "right_hand_mid_joint2",
    "right_hand_ring_joint1",
    "right_hand_ring_joint2",
    "right_hand_pinky_joint1",
    "right_hand_pinky_joint2",
];

/// An XHand.
pub struct XHandHand {
    core: Core,
    parser: xh::Parser,
    hand_id: u8,
    order: HeaderOrder,
}

impl XHandHand {
    /// Opens the hand and reads its state.
    pub fn open(link: Box<dyn Link>, hand: &dexwm_kin::Hand, options: &DriverOptions) -> Result<Self> {
        let mut h = Self {
            core: Core::new(link, hand, &DEVICE_JOINTS, options)?,
            parser: xh::Parser::default(),
            hand_id: 0,
            order: HeaderOrder::default(),
        };
        let s = h.read_state()?;
        h.core.safety.reset(&s.position, Instant::now());
        Ok(h)
    }

    fn exchange(&mut self, commands: &[JointCommand; JOINTS]) -> Result<HandState> {
        let mut data = Vec::with_capacity(JOINTS * xh::COMMAND_LEN);
        for c in commands {
            c.encode(&mut data);
        }
        let frame = xh::encode(self.order, xh::HOST, xh::HAND0 | self.hand_id, xh::CMD_SET, &data);
        for attempt in 0..=self.core.options.retries {
            if attempt > 0 {
                self.core.faults.retries += 1;
            }
            let before = self.parser.stats;
            self.core.link.write_all(&frame)?;
            let mut got = None;
            let parser = &mut self.parser;
            let mut bad = 0;
            read_until(self.core.link.as_mut(), self.core.options.timeout, &mut |bytes| {
                for f in parser.push(bytes) {
                    if f.cmd == xh::CMD_SET && f.data.len() == xh::STATE_DATA_LEN {
                        got = xh::decode_state(&f.data).ok();
                    } else {
                        bad += 1;
                    }
                }
                got.is_some()
            })?;
            self.core.faults.bad_frames += bad;
            self.core.faults.checksum_errors += self.parser.stats.crc_errors - before.crc_errors;
            self.core.faults.skipped_bytes += self.parser.stats.skipped - before.skipped;
            if let Some(states) = got {
                let mut position = vec![0.0; JOINTS];
                let mut effort = vec![0.0; JOINTS];
                for (k, s) in states.iter().enumerate() {
                    position[self.core.map[k]] = s.position as f64;
                    effort[self.core.map[k]] = s.torque as f64;
                }
                if let Some(i) = position.iter().position(|v| !v.is_finite()) {
                    self.core.faults.bad_frames += 1;
                    return Err(HwError::Frame(format!(
                        "XHand reported a non-finite position for joint {}",
                        self.core.joints[i]
                    )));
                }
                return Ok(HandState { position, velocity: None, effort: Some(effort), touch: None });
            }
            self.core.faults.timeouts += 1;
            self.parser.reset();
        }
        Err(self.core.timeout("the XHand"))
    }

    fn position_commands(&self, q: &[f64]) -> [JointCommand; JOINTS] {
        std::array::from_fn(|k| JointCommand::position(k as u16, q[self.core.map[k]] as f32))
    }
}

impl Hand for XHandHand {
    fn name(&self) -> &str {
        &self.core.name
    }

    fn joint_names(&self) -> &[String] {
        &self.core.joints
    }

    fn read_state(&mut self) -> Result<HandState> {
        let commands = match self.core.safety.last() {
            Some(q) => self.position_commands(q),
            None => std::array::from_fn(|k| JointCommand { mode: 0, ..JointCommand::position(k as u16, 0.0) }),
        };
        self.exchange(&commands)
    }

    fn command(&mut self, q: &[f64]) -> Result<HandState> {
        let target = self.core.safety.filter(q, Instant::now(), &mut self.core.faults)?;
        let commands = self.position_commands(&target);
        self.exchange(&commands)
    }

    fn stop(&mut self) -> Result<()> {
        let s = self.read_state()?;
        let commands = self.position_commands(&s.position);
        self.exchange(&commands).map(|_| ())
    }

    fn faults(&self) -> FaultCounts {
        self.core.faults
    }

    fn last_target(&self) -> Option<&[f64]> {
        self.core.safety.last()
    }
}

impl Drop for XHandHand {
    fn drop(&mut self) {
        let _ = self.stop();
    }
}
