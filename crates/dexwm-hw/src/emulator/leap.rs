//! Dynamixel Protocol 2.0 bus emulator: XC330-M288-T servos with their
//! control table, the instructions the LEAP Hand and ROBOTIS's SDK use, the
//! bus watchdog and first-order position tracking.

use super::Device;
use crate::codec::dynamixel::{self as dx, Packet, err, inst, xc330 as addr};
use std::time::{Duration, Instant};

/// Size of the emulated control table.
pub const TABLE: usize = 228;
/// First RAM address: EEPROM below it is writable only with torque off.
pub const RAM_START: usize = 64;
/// XC330-M288-T model number.
pub const MODEL_XC330_M288: u16 = 1240;
/// Time constant of the emulated position tracking.
pub const TRACKING_TAU: f64 = 0.03;

/// One servo.
#[derive(Debug, Clone)]
pub struct Servo {
    /// Its ID.
    pub id: u8,
    /// The control table.
    pub table: [u8; TABLE],
    position: f64,
    /// Whether the bus watchdog tripped (goals refused until it is reset to 0).
    pub watchdog_tripped: bool,
}

impl Servo {
    /// A servo with XC330 defaults at the home position (2048).
    pub fn new(id: u8) -> Self {
        let mut s = Self { id, table: [0; TABLE], position: 2048.0, watchdog_tripped: false };
        s.set(addr::MODEL, 2, MODEL_XC330_M288 as i64);
        s.set(addr::FIRMWARE, 1, 52);
        s.set(addr::ID, 1, id as i64);
        s.set(addr::BAUD, 1, 6);
        s.set(addr::RETURN_DELAY, 1, 0);
        s.set(addr::OPERATING_MODE, 1, 3);
        s.set(addr::CURRENT_LIMIT, 2, 2352);
        s.set(addr::STATUS_RETURN_LEVEL, 1, 2);
        s.set(addr::POSITION_D, 2, 500);
        s.set(addr::POSITION_P, 2, 1100);
        s.set(addr::GOAL_POSITION, 4, 2048);
        s.set(addr::PRESENT_POSITION, 4, 2048);
        s.set(addr::PRESENT_TEMPERATURE, 1, 30);
        s
    }

    /// Reads a little-endian field.
    pub fn get(&self, a: usize, n: usize) -> i64 {
        let mut b = [0u8; 8];
        b[..n].copy_from_slice(&self.table[a..a + n]);
        let v = i64::from_le_bytes(b);
        // Sign-extend 2- and 4-byte fields.
        match n {
            2 => v as u16 as i16 as i64,
            4 => v as u32 as i32 as i64,
            _ => v,
        }
    }

    fn set(&mut self, a: usize, n: usize, v: i64) {
        self.table[a..a + n].copy_from_slice(&v.to_le_bytes()[..n]);
    }

    fn torque_on(&self) -> bool {
        self.table[addr::TORQUE_ENABLE] == 1
    }

    /// Applies a write; returns the error number (0 = fine).
    fn write(&mut self, a: usize, data: &[u8]) -> u8 {
        if a + data.len() > TABLE || data.is_empty() {
            return err::ACCESS;
        }
        // Read-only fields.
        let read_only = |x: usize| x < 7 || (addr::HARDWARE_ERROR..=addr::HARDWARE_ERROR).contains(&x) || x >= 120;
        if (a..a + data.len()).any(read_only) {
            return err::ACCESS;
        }
        if a < RAM_START && self.torque_on() {
            return err::ACCESS;
        }
        if (a..a + data.len()).contains(&addr::GOAL_POSITION) && self.watchdog_tripped {
            return err::DATA_RANGE;
        }
        if a == addr::BUS_WATCHDOG && data[0] == 0 {
            self.watchdog_tripped = false;
        }
        let goal_in = (a..a + data.len()).contains(&addr::GOAL_POSITION) && a + data.len() >= addr::GOAL_POSITION + 4;
        if goal_in {
            let o = addr::GOAL_POSITION - a;
            let g = i32::from_le_bytes([data[o], data[o + 1], data[o + 2], data[o + 3]]);
            let mode = self.table[addr::OPERATING_MODE];
            let ok = if mode == 3 { (0..=4095).contains(&g) } else { (-1_048_575..=1_048_575).contains(&g) };
            if !ok {
                return err::DATA_LIMIT;
            }
        }
        self.table[a..a + data.len()].copy_from_slice(data);
        0
    }

    fn status(&self, error: u8, params: &[u8]) -> Option<Vec<u8>> {
        let alert = if self.table[addr::HARDWARE_ERROR] != 0 { err::ALERT } else { 0 };
        Some(dx::encode_status(self.id, error | alert, params))
    }

    fn step(&mut self, dt: f64) {
        let goal = self.get(addr::GOAL_POSITION, 4) as f64;
        let before = self.position;
        if self.torque_on() {
            self.position += (goal - self.position) * (1.0 - (-dt / TRACKING_TAU).exp());
        }
        let vel = if dt > 0.0 { (self.position - before) / dt } else { 0.0 };
        // pulses/s → 0.229 rpm units.
        let vel_units = vel * 60.0 / 4096.0 / 0.229;
        let cap = self.get(addr::GOAL_CURRENT, 2).abs().max(1);
        let current =
            if self.torque_on() { ((goal - self.position) * 2.0).clamp(-(cap as f64), cap as f64) } else { 0.0 };
        self.set(addr::PRESENT_POSITION, 4, self.position.round() as i64);
        self.set(addr::PRESENT_VELOCITY, 4, vel_units.round() as i64);
        self.set(addr::PRESENT_CURRENT, 2, current.round() as i64);
        self.table[addr::MOVING] = u8::from((goal - self.position).abs() > 5.0);
    }
}

/// A bus of servos (the LEAP Hand: IDs 0–15).
#[derive(Debug, Clone)]
pub struct LeapDevice {
    /// The servos.
    pub servos: Vec<Servo>,
    /// Goal positions of every Sync Write received (ID, raw).
    pub received: Vec<Vec<(u8, i32)>>,
    /// Reply with ERR 03 to a unicast packet with a bad CRC (real firmware may stay silent).
    pub reply_crc_errors: bool,
    /// Times a bus watchdog tripped.
    pub watchdog_trips: u64,
    parser: dx::Parser,
    last_packet: Option<Instant>,
    last_tick: Option<Instant>,
    last_byte: Option<Instant>,
}

impl LeapDevice {
    /// The LEAP Hand's 16 servos at home.
    pub fn new() -> Self {
        Self::with_ids(0..16)
    }

    /// Servos with the given IDs.
    pub fn with_ids(ids: impl IntoIterator<Item = u8>) -> Self {
        Self {
            servos: ids.into_iter().map(Servo::new).collect(),
            received: Vec::new(),
            reply_crc_errors: true,
            watchdog_trips: 0,
            parser: dx::Parser::default(),
            last_packet: None,
            last_tick: None,
            last_byte: None,
        }
    }

    fn servo(&mut self, id: u8) -> Option<&mut Servo> {
        self.servos.iter_mut().find(|s| s.id == id)
    }

    fn handle(&mut self, p: &Packet) -> Vec<Vec<u8>> {
        let broadcast = p.id == dx::BROADCAST;
        let u16_at = |i: usize| p.params.get(i..i + 2).map(|b| u16::from_le_bytes([b[0], b[1]]) as usize);
        match p.instruction {
            inst::PING => {
                let ids: Vec<u8> = if broadcast { self.servos.iter().map(|s| s.id).collect() } else { vec![p.id] };
                ids.iter()
                    .filter_map(|&id| {
                        let s = self.servo(id)?;
                        let mut params = (s.get(addr::MODEL, 2) as u16).to_le_bytes().to_vec();
                        params.push(s.table[addr::FIRMWARE]);
                        s.status(0, &params)
                    })
                    .collect()
            }
            inst::READ if !broadcast => {
                let Some(s) = self.servo(p.id) else { return vec![] };
                if s.table[addr::STATUS_RETURN_LEVEL] == 0 {
                    return vec![];
                }
                match (u16_at(0), u16_at(2)) {
                    (Some(a), Some(n)) if a + n <= TABLE => s.status(0, &s.table[a..a + n]).into_iter().collect(),
                    (Some(_), Some(_)) => s.status(err::ACCESS, &[]).into_iter().collect(),
                    _ => s.status(err::DATA_LENGTH, &[]).into_iter().collect(),
                }
            }
            inst::WRITE => {
                let Some(a) = u16_at(0) else { return vec![] };
                let data = p.params[2..].to_vec();
                let ids: Vec<u8> = if broadcast { self.servos.iter().map(|s| s.id).collect() } else { vec![p.id] };
                let mut out = Vec::new();
                for id in ids {
                    if let Some(s) = self.servo(id) {
                        let e = s.write(a, &data);
                        if !broadcast && s.table[addr::STATUS_RETURN_LEVEL] >= 2 {
                            out.extend(s.status(e, &[]));
                        }
                    }
                }
                out
            }
            inst::REBOOT => {
                let Some(s) = self.servo(p.id) else { return vec![] };
                let id = s.id;
                let keep = s.table;
                *s = Servo::new(id);
                // EEPROM survives a reboot; RAM resets (torque off).
                s.table[..RAM_START].copy_from_slice(&keep[..RAM_START]);
                if broadcast { vec![] } else { s.status(0, &[]).into_iter().collect() }
            }
            inst::SYNC_WRITE if broadcast => {
                let (Some(a), Some(n)) = (u16_at(0), u16_at(2)) else { return vec![] };
                let mut goals = Vec::new();
                for chunk in p.params[4..].chunks(n + 1) {
                    if chunk.len() != n + 1 {
                        break;
                    }
                    if a == addr::GOAL_POSITION && n == 4 {
                        goals.push((chunk[0], i32::from_le_bytes([chunk[1], chunk[2], chunk[3], chunk[4]])));
                    }
                    if let Some(s) = self.servo(chunk[0]) {
                        s.write(a, &chunk[1..]);
                    }
                }
                if !goals.is_empty() {
                    self.received.push(goals);
                }
                vec![]
            }
            inst::SYNC_READ | inst::FAST_SYNC_READ if broadcast => {
                let (Some(a), Some(n)) = (u16_at(0), u16_at(2)) else { return vec![] };
                if a + n > TABLE {
                    return vec![];
                }
                let ids = p.params[4..].to_vec();
                if p.instruction == inst::SYNC_READ {
                    ids.iter()
                        .filter_map(|&id| {
                            let s = self.servo(id)?;
                            s.status(0, &s.table[a..a + n])
                        })
                        .collect()
                } else {
                    let entries: Vec<(u8, u8, Vec<u8>)> = ids
                        .iter()
                        .filter_map(|&id| {
                            let s = self.servo(id)?;
                            let alert = if s.table[addr::HARDWARE_ERROR] != 0 { err::ALERT } else { 0 };
                            Some((id, alert, s.table[a..a + n].to_vec()))
                        })
                        .collect();
                    if entries.is_empty() { vec![] } else { vec![dx::encode_fast_sync_status(&entries)] }
                }
            }
            _ if broadcast => vec![],
            _ => {
                let Some(s) = self.servo(p.id) else { return vec![] };
                s.status(err::INSTRUCTION, &[]).into_iter().collect()
            }
        }
    }
}

impl Default for LeapDevice {
    fn default() -> Self {
        Self::new()
    }
}

/// Longest gap inside an instruction packet before the servo drops it.
pub const INTER_BYTE_TIMEOUT: Duration = Duration::from_micros(1500);

impl Device for LeapDevice {
    fn receive(&mut self, bytes: &[u8], now: Instant) -> Vec<Vec<u8>> {
        self.tick(now);
        if self.parser.pending()
            && self.last_byte.is_some_and(|t| now.saturating_duration_since(t) > INTER_BYTE_TIMEOUT * 20)
        {
            // A pty adds scheduling delays; allow 20× the wire timeout before dropping a partial packet.
            self.parser.reset();
        }
        self.last_byte = Some(now);
        let crc_before = self.parser.stats.crc_errors;
        let packets = self.parser.push(bytes);
        let mut out = Vec::new();
        if self.parser.stats.crc_errors > crc_before
            && self.reply_crc_errors
            && let Some(id) = self.parser.last_crc_error_id.filter(|&id| id != dx::BROADCAST)
            && let Some(s) = self.servo(id)
        {
            out.extend(s.status(err::CRC, &[]));
        }
        for p in &packets {
            self.last_packet = Some(now);
            out.extend(self.handle(p));
        }
        out
    }

    fn tick(&mut self, now: Instant) {
        let dt = self.last_tick.map(|t| now.saturating_duration_since(t).as_secs_f64()).unwrap_or(0.0);
        self.last_tick = Some(now);
        let silent = self.last_packet.map(|t| now.saturating_duration_since(t));
        for s in &mut self.servos {
            let wd = s.table[addr::BUS_WATCHDOG];
            if (1..=127).contains(&wd)
                && !s.watchdog_tripped
                && silent.is_some_and(|d| d > Duration::from_millis(20 * wd as u64))
            {
                // The servo stops where it is and refuses goals until the watchdog is cleared.
                s.watchdog_tripped = true;
                let here = s.position.round() as i64;
                s.set(addr::GOAL_POSITION, 4, here);
                s.table[addr::BUS_WATCHDOG] = 0xFF;
                self.watchdog_trips += 1;
            }
            s.step(dt);
        }
    }
}
