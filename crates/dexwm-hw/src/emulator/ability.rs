//! PSYONIC Ability Hand emulator: PPP-framed extended-mode API, first-order
//! finger tracking, the 300 ms API watchdog.

use super::Device;
use crate::codec::ppp::{Unstuffer, stuff};
use crate::codec::psyonic::{self as ah, CHANNELS, Variant};
use std::time::{Duration, Instant};

/// The API-mode watchdog of the hand.
pub const API_TIMEOUT: Duration = Duration::from_millis(300);
/// Time constant of the emulated finger tracking.
pub const TRACKING_TAU: f64 = 0.05;
/// Gear ratios (rotor / joint) per channel.
pub const GEAR: [f64; CHANNELS] = [649.0, 649.0, 649.0, 649.0, 649.0, 162.45];

/// State of an emulated Ability Hand.
#[derive(Debug, Clone)]
pub struct AbilityDevice {
    /// Slave address.
    pub address: u8,
    /// Joint positions (degrees).
    pub position_deg: [f64; CHANNELS],
    /// Joint velocities (degrees/s).
    pub velocity_deg: [f64; CHANNELS],
    /// Current position targets (degrees), after the hand's own clamp.
    pub target_deg: [f64; CHANNELS],
    /// Every position command received, as sent (degrees, before the clamp).
    pub received: Vec<[f64; CHANNELS]>,
    /// Whether the hand obeys the API (a valid control frame in the last 300 ms).
    pub api_mode: bool,
    /// Times the 300 ms watchdog returned the hand to its own mode.
    pub watchdog_trips: u64,
    /// Frames dropped for a bad checksum or another address.
    pub dropped: u64,
    /// Times the host sent "exit API mode".
    pub exits: u64,
    variant: Variant,
    last_valid: Option<Instant>,
    last_tick: Option<Instant>,
    unstuffer: Unstuffer,
    registers: std::collections::HashMap<u32, i32>,
}

impl Default for AbilityDevice {
    fn default() -> Self {
        Self {
            address: ah::DEFAULT_ADDRESS,
            position_deg: [0.0; CHANNELS],
            velocity_deg: [0.0; CHANNELS],
            target_deg: [0.0; CHANNELS],
            received: Vec::new(),
            api_mode: false,
            watchdog_trips: 0,
            dropped: 0,
            exits: 0,
            variant: Variant::V1,
            last_valid: None,
            last_tick: None,
            unstuffer: Unstuffer::default(),
            registers: Default::default(),
        }
    }
}

/// The hand's own range per channel (degrees): fingers 0…100, thumb rotator −100…0.
fn clamp_channel(k: usize, deg: f64) -> f64 {
    if k == 5 { deg.clamp(-100.0, 0.0) } else { deg.clamp(0.0, 100.0) }
}

impl AbilityDevice {
    fn reply(&self, header: u8) -> Vec<u8> {
        let pos = self.position_deg.map(ah::degrees_to_raw);
        let mut current = [0i16; CHANNELS];
        let mut rotor = [0i16; CHANNELS];
        for k in 0..CHANNELS {
            current[k] = ((self.target_deg[k] - self.position_deg[k]) * 20.0).clamp(-3000.0, 3000.0) as i16;
            rotor[k] = (self.velocity_deg[k].to_radians() * GEAR[k] * 4.0).clamp(-32767.0, 32767.0) as i16;
        }
        let frame = ah::encode_reply(header, &pos, &current, &rotor, &[0; 30], 0);
        let mut out = Vec::with_capacity(frame.len() + 8);
        stuff(&frame, &mut out);
        out
    }

    fn handle(&mut self, frame: &[u8], now: Instant) -> Option<Vec<u8>> {
        if frame[0] != self.address || !ah::checksum_ok(frame) {
            self.dropped += 1;
            return None;
        }
        let header = frame[1];
        self.last_valid = Some(now);
        match header {
            ah::EXIT_API => {
                self.api_mode = false;
                self.exits += 1;
            }
            ah::REG_WRITE if frame.len() >= 11 => {
                let reg = u32::from_le_bytes([frame[2], frame[3], frame[4], frame[5]]);
                let v = i32::from_le_bytes([frame[6], frame[7], frame[8], frame[9]]);
                self.registers.insert(reg, v);
                let mut out = Vec::new();
                stuff(&ah::REG_OK, &mut out);
                return Some(out);
            }
            ah::REG_READ if frame.len() >= 7 => {
                let reg = u32::from_le_bytes([frame[2], frame[3], frame[4], frame[5]]);
                let mut f = u32::from_le_bytes(ah::REG_OK).to_le_bytes().to_vec();
                f.extend(self.registers.get(&reg).copied().unwrap_or(0).to_le_bytes());
                f.push(ah::checksum(&f));
                let mut out = Vec::new();
                stuff(&f, &mut out);
                return Some(out);
            }
            h if ah::is_reply_header(h) => {
                self.variant = Variant::of_header(h).unwrap_or(Variant::V1);
                if h >> 4 == 0x1 && frame.len() >= 15 {
                    let mut sent = [0.0; CHANNELS];
                    for (k, s) in sent.iter_mut().enumerate() {
                        *s = ah::raw_to_degrees(i16::from_le_bytes([frame[2 + 2 * k], frame[3 + 2 * k]]));
                        self.target_deg[k] = clamp_channel(k, *s);
                    }
                    self.received.push(sent);
                    self.api_mode = true;
                } else if h >> 4 != 0xA {
                    // Velocity, torque and voltage modes: accepted, the emulated fingers hold.
                    self.api_mode = true;
                }
                return Some(self.reply(h));
            }
            _ => {}
        }
        // Misc and unknown headers are answered in the last reply variant.
        Some(self.reply(0x10 | self.variant as u8))
    }
}

impl Device for AbilityDevice {
    fn receive(&mut self, bytes: &[u8], now: Instant) -> Vec<Vec<u8>> {
        self.tick(now);
        let frames = self.unstuffer.push_all(bytes);
        frames.into_iter().filter_map(|f| self.handle(&f, now)).collect()
    }

    fn tick(&mut self, now: Instant) {
        let dt = self.last_tick.map(|t| now.saturating_duration_since(t).as_secs_f64()).unwrap_or(0.0);
        self.last_tick = Some(now);
        if self.api_mode && self.last_valid.is_some_and(|t| now.saturating_duration_since(t) > API_TIMEOUT) {
            self.api_mode = false;
            self.watchdog_trips += 1;
        }
        let a = 1.0 - (-dt / TRACKING_TAU).exp();
        for k in 0..CHANNELS {
            // Out of API mode the hand holds where it is (its own grip mode is not emulated).
            let goal = if self.api_mode { self.target_deg[k] } else { self.position_deg[k] };
            let step = (goal - self.position_deg[k]) * a;
            self.position_deg[k] += step;
            self.velocity_deg[k] = if dt > 0.0 { step / dt } else { 0.0 };
        }
    }
}
