//! LEAP Hand driver: 16 XC330 servos on one Dynamixel Protocol 2.0 bus,
//! brought up as the vendor API does (current-based position mode, capped
//! goal current), with the servos' bus watchdog armed.
//!
//! Safe state: hold — goals set to the present positions, torque stays on
//! with the current cap. If the host stops sending for longer than the bus
//! watchdog (100 ms by default), every servo stops where it is by itself.

use super::{Core, DriverOptions, FaultCounts, Hand, HandState};
use crate::codec::dynamixel::{self as dx, Packet, xc330 as addr};
use crate::error::{HwError, Result};
use crate::link::{Link, read_until};
use std::f64::consts::PI;
use std::time::Instant;

/// Servo IDs in joint order; the built-in hand names its joints by ID.
pub const IDS: [u8; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15];
const NAMES: [&str; 16] = ["0", "1", "2", "3", "4", "5", "6", "7", "8", "9", "10", "11", "12", "13", "14", "15"];
/// Current cap of the vendor's "lite" setting (mA).
pub const GOAL_CURRENT_MA: u16 = 350;
/// Bus watchdog in 20 ms units (5 = 100 ms).
pub const BUS_WATCHDOG_UNITS: u8 = 5;
/// rad/s per velocity unit (0.229 rpm).
pub const RAD_S_PER_UNIT: f64 = 0.229 * 2.0 * PI / 60.0;

/// LEAP raw pulses → the built-in hand's joint angle (LEAP's home 2048 is π; the model's 0).
pub fn raw_to_rad(raw: i32) -> f64 {
    raw as f64 * 2.0 * PI / 4096.0 - PI
}

/// Joint angle → raw pulses.
pub fn rad_to_raw(q: f64) -> i32 {
    ((q + PI) * 4096.0 / (2.0 * PI)).round() as i32
}

/// A LEAP Hand.
pub struct LeapHand {
    core: Core,
    parser: dx::Parser,
}

impl LeapHand {
    /// Pings every servo, configures them and reads the state.
    pub fn open(link: Box<dyn Link>, hand: &dexwm_kin::Hand, options: &DriverOptions) -> Result<Self> {
        let mut h = Self { core: Core::new(link, hand, &NAMES, options)?, parser: dx::Parser::default() };
        for id in IDS {
            let p = h.transact(&dx::ping(id), 1, &format!("ping of servo {id}"))?;
            let (e, _) = p[0].status()?;
            h.check_error(id, e)?;
        }
        let all = |v: &[u8]| IDS.iter().map(|&id| (id, v.to_vec())).collect::<Vec<_>>();
        let per_id = |f: &dyn Fn(u8) -> Vec<u8>| IDS.iter().map(|&id| (id, f(id))).collect::<Vec<_>>();
        let mcp_side = |id: u8| id == 0 || id == 4 || id == 8;
        h.sync_write(addr::TORQUE_ENABLE as u16, &all(&[0]))?;
        h.sync_write(addr::OPERATING_MODE as u16, &all(&[5]))?;
        h.sync_write(
            addr::POSITION_P as u16,
            &per_id(&|id| (if mcp_side(id) { 450u16 } else { 600 }).to_le_bytes().to_vec()),
        )?;
        h.sync_write(addr::POSITION_I as u16, &all(&0u16.to_le_bytes()))?;
        h.sync_write(
            addr::POSITION_D as u16,
            &per_id(&|id| (if mcp_side(id) { 150u16 } else { 200 }).to_le_bytes().to_vec()),
        )?;
        h.sync_write(addr::GOAL_CURRENT as u16, &all(&GOAL_CURRENT_MA.to_le_bytes()))?;
        // Clear a tripped watchdog, then arm it.
        h.sync_write(addr::BUS_WATCHDOG as u16, &all(&[0]))?;
        // Goals start at the present positions, so torque-on does not jump.
        let s = h.read_state()?;
        let goals: Vec<(u8, Vec<u8>)> = IDS
            .iter()
            .enumerate()
            .map(|(k, &id)| (id, rad_to_raw(s.position[h.core.map[k]]).to_le_bytes().to_vec()))
            .collect();
        h.sync_write(addr::GOAL_POSITION as u16, &goals)?;
        h.sync_write(addr::TORQUE_ENABLE as u16, &all(&[1]))?;
        h.sync_write(addr::BUS_WATCHDOG as u16, &all(&[BUS_WATCHDOG_UNITS]))?;
        // Check what the bring-up wrote: Sync Write has no replies.
        let modes = h.fast_read(addr::OPERATING_MODE as u16, 1)?;
        if let Some((id, _, d)) = modes.iter().find(|(_, _, d)| d[0] != 5) {
            return Err(HwError::Device {
                device: format!("servo {id}"),
                reason: format!("operating mode is {} after setting 5", d[0]),
            });
        }
        h.core.safety.reset(&s.position, Instant::now());
        Ok(h)
    }

    fn check_error(&mut self, id: u8, error: u8) -> Result<()> {
        if error == 0 {
            return Ok(());
        }
        self.core.faults.device_errors += 1;
        let reason = match error & 0x7F {
            0 => "hardware alert (read Hardware Error Status, reboot to clear)".to_string(),
            n => format!("error {n}{}", if error & dx::err::ALERT != 0 { " with hardware alert" } else { "" }),
        };
        Err(HwError::Device { device: format!("servo {id}"), reason })
    }

    fn sync_write(&mut self, a: u16, items: &[(u8, Vec<u8>)]) -> Result<()> {
        let len = items.first().map(|(_, d)| d.len()).unwrap_or(0) as u16;
        let refs: Vec<(u8, &[u8])> = items.iter().map(|(id, d)| (*id, d.as_slice())).collect();
        self.core.link.write_all(&dx::sync_write(a, len, &refs)?)
    }

    /// Sends `packet` and collects `expect` packets, with retries.
    fn transact(&mut self, packet: &[u8], expect: usize, what: &str) -> Result<Vec<Packet>> {
        for attempt in 0..=self.core.options.retries {
            if attempt > 0 {
                self.core.faults.retries += 1;
            }
            let before = self.parser.stats;
            self.core.link.write_all(packet)?;
            let mut got = Vec::new();
            let parser = &mut self.parser;
            let done = read_until(self.core.link.as_mut(), self.core.options.timeout, &mut |bytes| {
                got.extend(parser.push(bytes));
                got.len() >= expect
            })?;
            self.core.faults.checksum_errors += self.parser.stats.crc_errors - before.crc_errors;
            self.core.faults.skipped_bytes += self.parser.stats.skipped - before.skipped;
            if done {
                return Ok(got);
            }
            self.core.faults.timeouts += 1;
            self.parser.reset();
        }
        Err(self.core.timeout(what))
    }

    /// Fast Sync Read of `len` bytes at `a` from every servo.
    fn fast_read(&mut self, a: u16, len: u16) -> Result<Vec<(u8, u8, Vec<u8>)>> {
        for attempt in 0..=self.core.options.retries {
            let p = self.transact(&dx::sync_read(a, len, &IDS, true), 1, "fast sync read")?;
            match dx::fast_sync_read_entries(&p[0], len as usize) {
                Ok(e) if e.len() == IDS.len() => return Ok(e),
                Ok(e) => {
                    self.core.faults.bad_frames += 1;
                    if attempt == self.core.options.retries {
                        return Err(HwError::Frame(format!("fast sync read answered for {} of 16 servos", e.len())));
                    }
                }
                Err(e) => {
                    self.core.faults.checksum_errors += 1;
                    if attempt == self.core.options.retries {
                        return Err(e);
                    }
                }
            }
            self.core.faults.retries += 1;
        }
        Err(HwError::Frame("fast sync read failed".into()))
    }
}

impl Hand for LeapHand {
    fn name(&self) -> &str {
        &self.core.name
    }

    fn joint_names(&self) -> &[String] {
        &self.core.joints
    }

    fn read_state(&mut self) -> Result<HandState> {
        let entries = self.fast_read(addr::PRESENT_CURRENT as u16, 10)?;
        let n = self.core.joints.len();
        let (mut position, mut velocity, mut effort) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        for (id, error, d) in &entries {
            let k = IDS
                .iter()
                .position(|i| i == id)
                .ok_or_else(|| HwError::Frame(format!("reply from unknown servo {id}")))?;
            if error & dx::err::ALERT != 0 {
                self.core.faults.device_errors += 1;
            }
            let j = self.core.map[k];
            effort[j] = i16::from_le_bytes([d[0], d[1]]) as f64 / 1000.0;
            velocity[j] = i32::from_le_bytes([d[2], d[3], d[4], d[5]]) as f64 * RAD_S_PER_UNIT;
            position[j] = raw_to_rad(i32::from_le_bytes([d[6], d[7], d[8], d[9]]));
        }
        Ok(HandState { position, velocity: Some(velocity), effort: Some(effort), touch: None })
    }

    fn command(&mut self, q: &[f64]) -> Result<HandState> {
        let target = self.core.safety.filter(q, Instant::now(), &mut self.core.faults)?;
        let goals: Vec<(u8, Vec<u8>)> = IDS
            .iter()
            .enumerate()
            .map(|(k, &id)| (id, rad_to_raw(target[self.core.map[k]]).to_le_bytes().to_vec()))
            .collect();
        self.sync_write(addr::GOAL_POSITION as u16, &goals)?;
        self.read_state()
    }

    fn stop(&mut self) -> Result<()> {
        let s = self.read_state()?;
        let goals: Vec<(u8, Vec<u8>)> = IDS
            .iter()
            .enumerate()
            .map(|(k, &id)| (id, rad_to_raw(s.position[self.core.map[k]]).to_le_bytes().to_vec()))
            .collect();
        self.sync_write(addr::GOAL_POSITION as u16, &goals)
    }

    fn faults(&self) -> FaultCounts {
        self.core.faults
    }

    fn last_target(&self) -> Option<&[f64]> {
        self.core.safety.last()
    }
}

impl Drop for LeapHand {
    fn drop(&mut self) {
        let _ = self.stop();
    }
}
