//! PSYONIC Ability Hand "extended mode" frames (ICD rev 1.8): 8-bit
//! two's-complement checksums, six i16 channels in the order index, middle,
//! ring, pinky, thumb flexor, thumb rotator, and the three reply variants.

use crate::error::{HwError, Result};

/// Default slave address.
pub const DEFAULT_ADDRESS: u8 = 0x50;
/// Channels of every six-vector.
pub const CHANNELS: usize = 6;
/// Raw position units per degree: ±32767 is ±150°.
pub const RAW_PER_DEGREE: f64 = 32767.0 / 150.0;
/// Frame header that leaves API mode.
pub const EXIT_API: u8 = 0x7C;
/// Register write and read headers.
pub const REG_WRITE: u8 = 0xDE;
/// Register read header.
pub const REG_READ: u8 = 0xDA;
/// Length of reply variants 1 and 2.
pub const REPLY_LEN_V12: usize = 72;
/// Length of reply variant 3.
pub const REPLY_LEN_V3: usize = 39;
/// Register-write success word on the wire.
pub const REG_OK: [u8; 4] = [0xA4, 0xFE, 0x11, 0x4E];
/// Register-write failure word on the wire.
pub const REG_FAIL: [u8; 4] = [0xFF, 0xFF, 0x17, 0xFA];

/// The checksum that makes the byte sum of a frame zero.
pub fn checksum(bytes: &[u8]) -> u8 {
    0u8.wrapping_sub(bytes.iter().fold(0u8, |a, b| a.wrapping_add(*b)))
}

/// Whether the 8-bit sum of a frame, checksum included, is zero.
pub fn checksum_ok(frame: &[u8]) -> bool {
    frame.iter().fold(0u8, |a, b| a.wrapping_add(*b)) == 0
}

/// The control mode in a header's high nibble.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Position targets (degrees).
    Position = 0x10,
    /// Velocity targets.
    Velocity = 0x20,
    /// Motor current targets.
    Torque = 0x30,
    /// PWM duty.
    Voltage = 0x40,
    /// No motion; refreshes the API watchdog.
    ReadOnly = 0xA0,
}

/// Reply layout, from a header's low nibble.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// Positions, currents, touch.
    V1 = 0,
    /// Positions, rotor velocities, touch.
    V2 = 1,
    /// Positions, currents, rotor velocities.
    V3 = 2,
}

impl Variant {
    /// The variant of a header byte, if its low nibble names one.
    pub fn of_header(h: u8) -> Option<Self> {
        match h & 0x0F {
            0 => Some(Variant::V1),
            1 => Some(Variant::V2),
            2 => Some(Variant::V3),
            _ => None,
        }
    }

    /// Reply length in bytes (logical, checksum included).
    pub fn reply_len(self) -> usize {
        if self == Variant::V3 { REPLY_LEN_V3 } else { REPLY_LEN_V12 }
    }
}

/// Whether `h` is a control or read-only header (one that selects a reply variant).
pub fn is_reply_header(h: u8) -> bool {
    matches!(h >> 4, 1..=4 | 0xA) && Variant::of_header(h).is_some()
}

/// Degrees → raw position, truncated toward zero and clamped to ±32767 (the vendor encoder).
pub fn degrees_to_raw(deg: f64) -> i16 {
    (deg * RAW_PER_DEGREE).trunc().clamp(-32767.0, 32767.0) as i16
}

/// Raw position → degrees.
pub fn raw_to_degrees(raw: i16) -> f64 {
    raw as f64 / RAW_PER_DEGREE
}

/// A logical control frame (checksum appended): `[addr][mode|variant][6 × i16][chk]`.
pub fn control_frame(addr: u8, mode: Mode, variant: Variant, values: &[i16; CHANNELS]) -> Vec<u8> {
    let mut f = Vec::with_capacity(15);
    f.push(addr);
    f.push(mode as u8 | variant as u8);
    for v in values {
        f.extend(v.to_le_bytes());
    }
    f.push(checksum(&f));
    f
}

/// A logical header-only frame (read-only probe, exit API, misc).
pub fn short_frame(addr: u8, header: u8) -> Vec<u8> {
    vec![addr, header, checksum(&[addr, header])]
}

/// A logical register-read frame.
pub fn register_read_frame(addr: u8, register: u32) -> Vec<u8> {
    let mut f = vec![addr, REG_READ];
    f.extend(register.to_le_bytes());
    f.push(checksum(&f));
    f
}

/// A decoded hand reply.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    /// The header byte.
    pub header: u8,
    /// The layout.
    pub variant: Variant,
    /// Joint positions (degrees), channel order.
    pub position_deg: [f64; CHANNELS],
    /// Motor currents (raw), variants 1 and 3.
    pub current: Option<[i16; CHANNELS]>,
    /// Rotor velocities (raw, rad/s × 4), variants 2 and 3.
    pub rotor_velocity: Option<[i16; CHANNELS]>,
    /// Thirty 12-bit touch values, variants 1 and 2.
    pub touch: Option<[u16; 30]>,
    /// Over-temperature / torque-limit bits per channel.
    pub limiting: u8,
}

fn i16_at(f: &[u8], i: usize) -> i16 {
    i16::from_le_bytes([f[i], f[i + 1]])
}

/// Decodes a logical reply frame (unstuffed), checking its length and checksum.
pub fn decode_reply(frame: &[u8]) -> Result<Reply> {
    let header = *frame.first().ok_or_else(|| HwError::Frame("empty Ability reply".into()))?;
    let variant = Variant::of_header(header)
        .ok_or_else(|| HwError::Frame(format!("Ability reply header {header:02X} names no reply variant")))?;
    if frame.len() != variant.reply_len() {
        return Err(HwError::Frame(format!(
            "Ability reply variant {} is {} bytes, got {}",
            variant as u8 + 1,
            variant.reply_len(),
            frame.len()
        )));
    }
    if !checksum_ok(frame) {
        return Err(HwError::Checksum(format!("Ability reply {header:02X}: byte sum is not zero")));
    }
    let mut pos = [0.0; CHANNELS];
    let mut second = [0i16; CHANNELS];
    for k in 0..CHANNELS {
        pos[k] = raw_to_degrees(i16_at(frame, 1 + 4 * k));
        second[k] = i16_at(frame, 3 + 4 * k);
    }
    let (current, rotor_velocity, touch, limiting) = match variant {
        Variant::V3 => {
            let mut vel = [0i16; CHANNELS];
            for (k, v) in vel.iter_mut().enumerate() {
                *v = i16_at(frame, 25 + 2 * k);
            }
            (Some(second), Some(vel), None, frame[37])
        }
        _ => {
            let mut touch = [0u16; 30];
            for g in 0..15 {
                let (a, b, c) = (frame[25 + 3 * g] as u16, frame[26 + 3 * g] as u16, frame[27 + 3 * g] as u16);
                touch[2 * g] = a | (b & 0x0F) << 8;
                touch[2 * g + 1] = (b >> 4) | c << 4;
            }
            let (cur, vel) = if variant == Variant::V1 { (Some(second), None) } else { (None, Some(second)) };
            (cur, vel, Some(touch), frame[70])
        }
    };
    Ok(Reply { header, variant, position_deg: pos, current, rotor_velocity, touch, limiting })
}

/// Encodes a reply (the emulator's side): header, per-channel position and
/// second field (current or rotor velocity), the tail, checksum.
pub fn encode_reply(
    header: u8,
    position_raw: &[i16; CHANNELS],
    current: &[i16; CHANNELS],
    rotor_velocity: &[i16; CHANNELS],
    touch: &[u16; 30],
    limiting: u8,
) -> Vec<u8> {
    let variant = Variant::of_header(header).unwrap_or(Variant::V1);
    let mut f = Vec::with_capacity(variant.reply_len());
    f.push(header);
    for k in 0..CHANNELS {
        f.extend(position_raw[k].to_le_bytes());
        let second = if variant == Variant::V2 { rotor_velocity[k] } else { current[k] };
        f.extend(second.to_le_bytes());
    }
    match variant {
        Variant::V3 => {
            for v in rotor_velocity {
                f.extend(v.to_le_bytes());
            }
        }
        _ => {
            for g in 0..15 {
                let (v0, v1) = (touch[2 * g] & 0x0FFF, touch[2 * g + 1] & 0x0FFF);
                f.extend([(v0 & 0xFF) as u8, ((v0 >> 8) | (v1 & 0x0F) << 4) as u8, (v1 >> 4) as u8]);
            }
        }
    }
    f.push(limiting);
    f.push(checksum(&f));
    f
}
