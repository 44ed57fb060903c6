//! XHand emulator (experimental protocol): `02` stores the 12 joint targets
//! (clamped to the vendor limits) and answers with the full state frame;
//! `13` answers a version string; other hands' frames and bad CRCs are ignored.

use super::Device;
use crate::codec::xhand::{self as xh, HeaderOrder, JOINTS, JointCommand, JointState};
use std::time::Instant;

/// Vendor joint limits (degrees) in device order, from its calibration example.
pub const LIMITS_DEG: [(f64, f64); JOINTS] = [
    (0.0, 105.0),
    (-60.0, 90.0),
    (-10.0, 105.0),
    (-10.0, 10.0),
    (0.0, 110.0),
    (0.0, 110.0),
    (0.0, 110.0),
    (0.0, 110.0),
    (0.0, 110.0),
    (0.0, 110.0),
    (0.0, 110.0),
    (0.0, 110.0),
];
/// Time constant of the emulated tracking.
pub const TRACKING_TAU: f64 = 0.05;
/// What `13` answers.
pub const VERSION: &str = "dexwm-xhand-emulator 1.0";

/// State of an emulated XHand.
#[derive(Debug, Clone)]
pub struct XHandDevice {
    /// Hand ID (frames to `0x80 | id` are for this hand).
    pub hand_id: u8,
    /// Joint positions (rad), device order.
    pub position: [f64; JOINTS],
    /// Targets after the clamp (rad).
    pub target: [f64; JOINTS],
    /// Modes per joint.
    pub mode: [u16; JOINTS],
    /// Every command received, as sent (rad).
    pub received: Vec<[f64; JOINTS]>,
    /// Header order of replies.
    pub order: HeaderOrder,
    parser: xh::Parser,
    last_tick: Option<Instant>,
}

impl Default for XHandDevice {
    fn default() -> Self {
        Self {
            hand_id: 0,
            position: [0.0; JOINTS],
            target: [0.0; JOINTS],
            mode: [0; JOINTS],
            received: Vec::new(),
            order: HeaderOrder::default(),
            parser: xh::Parser::default(),
            last_tick: None,
        }
    }
}

impl XHandDevice {
    /// Frames dropped for a bad CRC.
    pub fn crc_errors(&self) -> u64 {
        self.parser.stats.crc_errors
    }

    fn state(&self) -> Vec<u8> {
        let mut data = Vec::with_capacity(xh::STATE_DATA_LEN);
        for (k, &(lo, hi)) in LIMITS_DEG.iter().enumerate() {
            let frac = ((self.position[k].to_degrees() - lo) / (hi - lo)).clamp(0.0, 1.0);
            JointState {
                id: k as u8,
                position: self.position[k] as f32,
                torque: ((self.target[k] - self.position[k]).abs() * 1000.0).min(65535.0) as u16,
                mode: self.mode[k] as u8,
                encoder: (frac * 4095.0) as u16,
                temperature: 30,
                errors: [0; 3],
            }
            .encode(&mut data);
        }
        data.resize(xh::STATE_DATA_LEN, 0);
        xh::encode(self.order, xh::HAND0 | self.hand_id, xh::HOST, xh::CMD_SET, &data)
    }
}

impl Device for XHandDevice {
    fn receive(&mut self, bytes: &[u8], now: Instant) -> Vec<Vec<u8>> {
        self.tick(now);
        let frames = self.parser.push(bytes);
        let mut out = Vec::new();
        for f in frames {
            if f.dst != xh::HAND0 | self.hand_id {
                continue;
            }
            match f.cmd {
                xh::CMD_SET if f.data.len() == JOINTS * xh::COMMAND_LEN => {
                    let mut sent = [0.0; JOINTS];
                    for c in f.data.chunks(xh::COMMAND_LEN).map(JointCommand::decode) {
                        let k = c.id as usize;
                        if k < JOINTS {
                            sent[k] = c.position as f64;
                            let (lo, hi) = LIMITS_DEG[k];
                            self.target[k] = (c.position as f64).clamp(lo.to_radians(), hi.to_radians());
                            self.mode[k] = c.mode;
                        }
                    }
                    self.received.push(sent);
                    out.push(self.state());
                }
                xh::CMD_VERSION => out.push(xh::encode(
                    self.order,
                    xh::HAND0 | self.hand_id,
                    xh::HOST,
                    xh::CMD_VERSION,
                    VERSION.as_bytes(),
                )),
                _ => {}
            }
        }
        out
    }

    fn tick(&mut self, now: Instant) {
        let dt = self.last_tick.map(|t| now.saturating_duration_since(t).as_secs_f64()).unwrap_or(0.0);
        self.last_tick = Some(now);
        let a = 1.0 - (-dt / TRACKING_TAU).exp();
        for k in 0..JOINTS {
            if self.mode[k] == 3 {
                self.position[k] += (self.target[k] - self.position[k]) * a;
            }
        }
    }
}
