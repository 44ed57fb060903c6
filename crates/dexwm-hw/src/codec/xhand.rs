//! Robotera XHand RS-485 frames, as far as public sources document them
//! (experimental: the header byte order and command codes come from a
//! third-party driver): `[head1 head2][src][dst][cmd][len u16][data][crc u16]`
//! with a CRC-16/XMODEM over everything before it.

use crate::error::{HwError, Result};

/// Host address.
pub const HOST: u8 = 0xFE;
/// Address of hand 0 (`0x80 | hand id`).
pub const HAND0: u8 = 0x80;
/// Set the 12 joint commands (reply: full state).
pub const CMD_SET: u8 = 0x02;
/// Read the version string.
pub const CMD_VERSION: u8 = 0x13;
/// Joints.
pub const JOINTS: usize = 12;
/// Bytes of one joint command.
pub const COMMAND_LEN: usize = 24;
/// Bytes of one joint state.
pub const STATE_LEN: usize = 24;
/// Bytes of one fingertip sensor block.
pub const SENSOR_LEN: usize = 384;
/// Fingertip sensor blocks.
pub const SENSORS: usize = 5;
/// Data bytes of a state reply.
pub const STATE_DATA_LEN: usize = JOINTS * STATE_LEN + SENSORS * SENSOR_LEN;
/// Longest data accepted.
pub const MAX_DATA: usize = 8192 + 32;

/// The two header byte orders seen in public drivers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HeaderOrder {
    /// `55 AA` (the working third-party driver).
    #[default]
    H55AA,
    /// `AA 55` (an earlier draft).
    HAA55,
}

impl HeaderOrder {
    fn bytes(self) -> [u8; 2] {
        match self {
            HeaderOrder::H55AA => [0x55, 0xAA],
            HeaderOrder::HAA55 => [0xAA, 0x55],
        }
    }
}

/// CRC-16/XMODEM (poly 0x1021, init 0, no reflection).
pub fn crc16_xmodem(data: &[u8]) -> u16 {
    let mut crc = 0u16;
    for &b in data {
        crc ^= (b as u16) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 { (crc << 1) ^ 0x1021 } else { crc << 1 };
        }
    }
    crc
}

/// A frame on the wire.
pub fn encode(order: HeaderOrder, src: u8, dst: u8, cmd: u8, data: &[u8]) -> Vec<u8> {
    let mut f = Vec::with_capacity(data.len() + 9);
    f.extend(order.bytes());
    f.extend([src, dst, cmd]);
    f.extend((data.len() as u16).to_le_bytes());
    f.extend_from_slice(data);
    let crc = crc16_xmodem(&f);
    f.extend(crc.to_le_bytes());
    f
}

/// One joint's command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointCommand {
    /// Joint index 0–11.
    pub id: u16,
    /// Gains.
    pub kp: i16,
    /// Integral gain.
    pub ki: i16,
    /// Derivative gain.
    pub kd: i16,
    /// Position target (rad).
    pub position: f32,
    /// Torque limit.
    pub tor_max: u16,
    /// 0 passive, 3 position, 5 force.
    pub mode: u16,
}

impl JointCommand {
    /// A position command with the vendor's default gains.
    pub fn position(id: u16, position: f32) -> Self {
        Self { id, kp: 100, ki: 0, kd: 10, position, tor_max: 300, mode: 3 }
    }

    /// The packed 24 bytes.
    pub fn encode(&self, out: &mut Vec<u8>) {
        out.extend(self.id.to_le_bytes());
        out.extend(self.kp.to_le_bytes());
        out.extend(self.ki.to_le_bytes());
        out.extend(self.kd.to_le_bytes());
        out.extend(self.position.to_le_bytes());
        out.extend(self.tor_max.to_le_bytes());
        out.extend(self.mode.to_le_bytes());
        out.extend([0u8; 8]);
    }

    /// Reads 24 packed bytes.
    pub fn decode(b: &[u8]) -> Self {
        let u = |i: usize| u16::from_le_bytes([b[i], b[i + 1]]);
        Self {
            id: u(0),
            kp: u(2) as i16,
            ki: u(4) as i16,
            kd: u(6) as i16,
            position: f32::from_le_bytes([b[8], b[9], b[10], b[11]]),
            tor_max: u(12),
            mode: u(14),
        }
    }
}

/// One joint's reported state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointState {
    /// Joint index.
    pub id: u8,
    /// Position (rad; decoded as f32 as the third-party driver does).
    pub position: f32,
    /// Torque (units undocumented).
    pub torque: u16,
    /// Control mode (low 4 bits of the raw position word).
    pub mode: u8,
    /// 12-bit raw encoder.
    pub encoder: u16,
    /// Temperature.
    pub temperature: u16,
    /// Error words of the boards.
    pub errors: [u16; 3],
}

impl JointState {
    /// The packed 24 bytes.
    pub fn encode(&self, out: &mut Vec<u8>) {
        out.extend([self.id, 0]);
        out.extend(self.position.to_le_bytes());
        out.extend(self.torque.to_le_bytes());
        out.extend(((self.encoder & 0x0FFF) << 4 | (self.mode as u16 & 0x0F)).to_le_bytes());
        out.extend(self.temperature.to_le_bytes());
        for e in self.errors {
            out.extend(e.to_le_bytes());
        }
        out.extend([0u8; 6]);
    }

    /// Reads 24 packed bytes.
    pub fn decode(b: &[u8]) -> Self {
        let u = |i: usize| u16::from_le_bytes([b[i], b[i + 1]]);
        Self {
            id: b[0],
            position: f32::from_le_bytes([b[2], b[3], b[4], b[5]]),
            torque: u(6),
            mode: (u(8) & 0x0F) as u8,
            encoder: u(8) >> 4,
            temperature: u(10),
            errors: [u(12), u(14), u(16)],
        }
    }
}

/// A received frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    /// Header order it came with.
    pub order: [u8; 2],
    /// Source address.
    pub src: u8,
    /// Destination address.
    pub dst: u8,
    /// Command.
    pub cmd: u8,
    /// Data.
    pub data: Vec<u8>,
}

/// Joint states of a state reply's data.
pub fn decode_state(data: &[u8]) -> Result<[JointState; JOINTS]> {
    if data.len() != STATE_DATA_LEN {
        return Err(HwError::Frame(format!("XHand state data is {STATE_DATA_LEN} bytes, got {}", data.len())));
    }
    Ok(std::array::from_fn(|k| JointState::decode(&data[k * STATE_LEN..(k + 1) * STATE_LEN])))
}

/// Counters of the frame parser.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ParserStats {
    /// Frames delivered.
    pub frames: u64,
    /// Frames dropped for a wrong CRC.
    pub crc_errors: u64,
    /// Bytes skipped hunting for a header.
    pub skipped: u64,
}

/// Incremental parser accepting both header orders.
#[derive(Debug, Clone, Default)]
pub struct Parser {
    buf: Vec<u8>,
    /// Counters.
    pub stats: ParserStats,
}

impl Parser {
    /// Drops a partial frame (after a timeout).
    pub fn reset(&mut self) {
        self.stats.skipped += self.buf.len() as u64;
        self.buf.clear();
    }

    /// Feeds bytes; returns the frames they complete.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<Frame> {
        self.buf.extend_from_slice(bytes);
        let mut out = Vec::new();
        loop {
            let start = self.buf.windows(2).position(|w| w == [0x55, 0xAA] || w == [0xAA, 0x55]);
            let Some(start) = start else {
                let keep = usize::from(matches!(self.buf.last(), Some(0x55 | 0xAA)));
                let drop = self.buf.len() - keep;
                self.stats.skipped += drop as u64;
                self.buf.drain(..drop);
                return out;
            };
            self.stats.skipped += start as u64;
            self.buf.drain(..start);
            if self.buf.len() < 7 {
                return out;
            }
            let len = u16::from_le_bytes([self.buf[5], self.buf[6]]) as usize;
            if len > MAX_DATA {
                self.stats.skipped += 1;
                self.buf.drain(..1);
                continue;
            }
            let total = 9 + len;
            if self.buf.len() < total {
                return out;
            }
            let crc = u16::from_le_bytes([self.buf[total - 2], self.buf[total - 1]]);
            if crc16_xmodem(&self.buf[..total - 2]) != crc {
                // A false header inside data: skip one byte and hunt again.
                self.stats.crc_errors += 1;
                self.buf.drain(..1);
                continue;
            }
            let f: Vec<u8> = self.buf.drain(..total).collect();
            self.stats.frames += 1;
            out.push(Frame { order: [f[0], f[1]], src: f[2], dst: f[3], cmd: f[4], data: f[7..total - 2].to_vec() });
        }
    }
}
