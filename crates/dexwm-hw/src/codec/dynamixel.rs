//! Dynamixel Protocol 2.0 packets (ROBOTIS e-manual): header `FF FF FD 00`,
//! ID, LEN, instruction, parameters with `FF FF FD` byte stuffing, and a
//! CRC-16/UMTS over the stuffed packet.

use crate::error::{HwError, Result};

/// Packet header.
pub const HEADER: [u8; 4] = [0xFF, 0xFF, 0xFD, 0x00];
/// Broadcast ID.
pub const BROADCAST: u8 = 0xFE;

/// Instruction codes.
#[allow(missing_docs)]
pub mod inst {
    pub const PING: u8 = 0x01;
    pub const READ: u8 = 0x02;
    pub const WRITE: u8 = 0x03;
    pub const REG_WRITE: u8 = 0x04;
    pub const ACTION: u8 = 0x05;
    pub const FACTORY_RESET: u8 = 0x06;
    pub const REBOOT: u8 = 0x08;
    pub const CLEAR: u8 = 0x10;
    pub const STATUS: u8 = 0x55;
    pub const SYNC_READ: u8 = 0x82;
    pub const SYNC_WRITE: u8 = 0x83;
    pub const FAST_SYNC_READ: u8 = 0x8A;
    pub const BULK_READ: u8 = 0x92;
    pub const BULK_WRITE: u8 = 0x93;
}

/// Error numbers of the status packet's ERR byte (bits 0–6); bit 7 is the hardware alert.
#[allow(missing_docs)]
pub mod err {
    pub const RESULT_FAIL: u8 = 1;
    pub const INSTRUCTION: u8 = 2;
    pub const CRC: u8 = 3;
    pub const DATA_RANGE: u8 = 4;
    pub const DATA_LENGTH: u8 = 5;
    pub const DATA_LIMIT: u8 = 6;
    pub const ACCESS: u8 = 7;
    pub const ALERT: u8 = 0x80;
}

/// XC330-M288-T control table addresses (e-manual), the ones the LEAP Hand uses.
#[allow(missing_docs)]
pub mod xc330 {
    pub const MODEL: usize = 0;
    pub const FIRMWARE: usize = 6;
    pub const ID: usize = 7;
    pub const BAUD: usize = 8;
    pub const RETURN_DELAY: usize = 9;
    pub const OPERATING_MODE: usize = 11;
    pub const CURRENT_LIMIT: usize = 38;
    pub const TORQUE_ENABLE: usize = 64;
    pub const STATUS_RETURN_LEVEL: usize = 68;
    pub const HARDWARE_ERROR: usize = 70;
    pub const POSITION_D: usize = 80;
    pub const POSITION_I: usize = 82;
    pub const POSITION_P: usize = 84;
    pub const BUS_WATCHDOG: usize = 98;
    pub const GOAL_CURRENT: usize = 102;
    pub const GOAL_POSITION: usize = 116;
    pub const MOVING: usize = 122;
    pub const PRESENT_CURRENT: usize = 126;
    pub const PRESENT_VELOCITY: usize = 128;
    pub const PRESENT_POSITION: usize = 132;
    pub const PRESENT_TEMPERATURE: usize = 146;
}

const fn crc_table() -> [u16; 256] {
    let mut t = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = (i as u16) << 8;
        let mut k = 0;
        while k < 8 {
            c = if c & 0x8000 != 0 { (c << 1) ^ 0x8005 } else { c << 1 };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
}

static CRC_TABLE: [u16; 256] = crc_table();

/// CRC-16/UMTS (poly 0x8005, init 0, no reflection), continuing from `crc`.
pub fn crc16_update(mut crc: u16, data: &[u8]) -> u16 {
    for &b in data {
        crc = (crc << 8) ^ CRC_TABLE[(((crc >> 8) as u8) ^ b) as usize];
    }
    crc
}

/// CRC-16/UMTS of `data`.
pub fn crc16(data: &[u8]) -> u16 {
    crc16_update(0, data)
}

/// Inserts `FD` after every `FF FF FD` of `region` (instruction through last parameter).
pub fn stuff(region: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(region.len() + 4);
    for &b in region {
        out.push(b);
        if out.len() >= 3 && out[out.len() - 3..] == [0xFF, 0xFF, 0xFD] && b == 0xFD {
            // Only sequences of the original bytes count: an inserted FD is never followed by a
            // match that includes it, because the pattern starts with FF.
            out.push(0xFD);
        }
    }
    out
}

/// The exact inverse of [`stuff`]: after a byte that completes `FF FF FD`, drop a following `FD`.
pub fn unstuff(region: &[u8]) -> Vec<u8> {
    let mut out: Vec<u8> = Vec::with_capacity(region.len());
    let mut i = 0;
    while i < region.len() {
        let b = region[i];
        out.push(b);
        i += 1;
        if b == 0xFD
            && out.len() >= 3
            && out[out.len() - 3..out.len() - 1] == [0xFF, 0xFF]
            && region.get(i) == Some(&0xFD)
        {
            i += 1;
        }
    }
    out
}

/// A packet as it goes on the wire: header, `id`, LEN, the stuffed
/// `[instruction, params…]`, CRC.
pub fn encode(id: u8, instruction: u8, params: &[u8]) -> Vec<u8> {
    let mut region = Vec::with_capacity(params.len() + 1);
    region.push(instruction);
    region.extend_from_slice(params);
    let region = stuff(&region);
    let len = (region.len() + 2) as u16;
    let mut p = Vec::with_capacity(region.len() + 9);
    p.extend(HEADER);
    p.push(id);
    p.extend(len.to_le_bytes());
    p.extend(region);
    let crc = crc16(&p);
    p.extend(crc.to_le_bytes());
    p
}

/// A status packet: instruction `55`, the error byte, then parameters (stuffed together).
pub fn encode_status(id: u8, error: u8, params: &[u8]) -> Vec<u8> {
    let mut body = Vec::with_capacity(params.len() + 1);
    body.push(error);
    body.extend_from_slice(params);
    encode(id, inst::STATUS, &body)
}

/// Ping.
pub fn ping(id: u8) -> Vec<u8> {
    encode(id, inst::PING, &[])
}

/// Read `len` bytes at `addr`.
pub fn read(id: u8, addr: u16, len: u16) -> Vec<u8> {
    let mut p = addr.to_le_bytes().to_vec();
    p.extend(len.to_le_bytes());
    encode(id, inst::READ, &p)
}

/// Write `data` at `addr`.
pub fn write(id: u8, addr: u16, data: &[u8]) -> Vec<u8> {
    let mut p = addr.to_le_bytes().to_vec();
    p.extend_from_slice(data);
    encode(id, inst::WRITE, &p)
}

/// Sync Write the same field of several servos (no replies).
pub fn sync_write(addr: u16, len: u16, items: &[(u8, &[u8])]) -> Result<Vec<u8>> {
    let mut p = addr.to_le_bytes().to_vec();
    p.extend(len.to_le_bytes());
    for (id, data) in items {
        if data.len() != len as usize {
            return Err(HwError::Frame(format!("sync write of {len} bytes got {} for ID {id}", data.len())));
        }
        p.push(*id);
        p.extend_from_slice(data);
    }
    Ok(encode(BROADCAST, inst::SYNC_WRITE, &p))
}

/// Sync Read (one status per ID) or Fast Sync Read (one combined status) of the same field.
pub fn sync_read(addr: u16, len: u16, ids: &[u8], fast: bool) -> Vec<u8> {
    let mut p = addr.to_le_bytes().to_vec();
    p.extend(len.to_le_bytes());
    p.extend_from_slice(ids);
    encode(BROADCAST, if fast { inst::FAST_SYNC_READ } else { inst::SYNC_READ }, &p)
}

/// A received packet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Packet {
    /// ID field.
    pub id: u8,
    /// Instruction (`55` for status packets).
    pub instruction: u8,
    /// Parameters after un-stuffing (a status packet's start with its error byte).
    pub params: Vec<u8>,
    /// Parameters exactly as received (Fast Sync Read replies are not stuffed).
    pub raw_params: Vec<u8>,
}

impl Packet {
    /// Error byte and data of a status packet.
    pub fn status(&self) -> Result<(u8, &[u8])> {
        if self.instruction != inst::STATUS || self.params.is_empty() {
            return Err(HwError::Frame(format!(
                "ID {}: expected a status packet, got instruction {:02X}",
                self.id, self.instruction
            )));
        }
        Ok((self.params[0], &self.params[1..]))
    }
}

/// What the incremental parser counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ParserStats {
    /// Packets delivered.
    pub packets: u64,
    /// Packets dropped for a wrong CRC.
    pub crc_errors: u64,
    /// Bytes skipped while hunting for a header.
    pub skipped: u64,
    /// Packets dropped for an impossible length.
    pub bad_lengths: u64,
}

/// Largest LEN accepted (a full control table read plus overhead).
pub const MAX_LEN: usize = 1024;

/// Incremental packet parser: finds headers in any byte stream, checks
/// lengths and CRCs, and never blocks on a partial packet (feed more bytes or
/// call [`Parser::reset`] after a timeout).
#[derive(Debug, Clone, Default)]
pub struct Parser {
    buf: Vec<u8>,
    /// Counters.
    pub stats: ParserStats,
    /// The last packet dropped for a bad CRC, by ID (for replying ERR 03).
    pub last_crc_error_id: Option<u8>,
}

impl Parser {
    /// Drops any partial packet (after an inter-byte timeout).
    pub fn reset(&mut self) {
        self.stats.skipped += self.buf.len() as u64;
        self.buf.clear();
    }

    /// Whether a partial packet is buffered.
    pub fn pending(&self) -> bool {
        !self.buf.is_empty()
    }

    /// Feeds bytes; returns the complete packets they finish.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<Packet> {
        self.buf.extend_from_slice(bytes);
        let mut out = Vec::new();
        loop {
            // Hunt for FF FF FD 00 (FF FF FD FD is stuffing, not a header).
            let start = self.buf.windows(4).position(|w| w == HEADER);
            let Some(start) = start else {
                // Keep a possible header prefix at the end.
                let keep = (1..=3.min(self.buf.len()))
                    .rev()
                    .find(|&k| self.buf[self.buf.len() - k..] == HEADER[..k])
                    .unwrap_or(0);
                let drop = self.buf.len() - keep;
                self.stats.skipped += drop as u64;
                self.buf.drain(..drop);
                return out;
            };
            if start > 0 {
                self.stats.skipped += start as u64;
                self.buf.drain(..start);
            }
            if self.buf.len() < 7 {
                return out;
            }
            let len = u16::from_le_bytes([self.buf[5], self.buf[6]]) as usize;
            if !(3..=MAX_LEN).contains(&len) {
                self.stats.bad_lengths += 1;
                self.stats.skipped += 1;
                self.buf.drain(..1);
                continue;
            }
            let total = 7 + len;
            if self.buf.len() < total {
                return out;
            }
            let packet: Vec<u8> = self.buf.drain(..total).collect();
            let crc = u16::from_le_bytes([packet[total - 2], packet[total - 1]]);
            if crc16(&packet[..total - 2]) != crc {
                self.stats.crc_errors += 1;
                self.last_crc_error_id = Some(packet[4]);
                continue;
            }
            let region = &packet[7..total - 2];
            let unstuffed = unstuff(region);
            self.stats.packets += 1;
            out.push(Packet {
                id: packet[4],
                instruction: unstuffed[0],
                params: unstuffed[1..].to_vec(),
                raw_params: region[1..].to_vec(),
            });
        }
    }
}

/// Splits a Fast Sync Read reply (one status packet from ID `FE`) of `len`
/// bytes per servo into `(id, error, data)`; the per-servo CRCs are running
/// CRCs over the whole packet and are checked too.
pub fn fast_sync_read_entries(packet: &Packet, len: usize) -> Result<Vec<(u8, u8, Vec<u8>)>> {
    if packet.instruction != inst::STATUS || packet.id != BROADCAST {
        return Err(HwError::Frame(format!(
            "a fast sync read reply is a status packet from ID FE, got ID {:02X} instruction {:02X}",
            packet.id, packet.instruction
        )));
    }
    // Not stuffed: work on the bytes as received; the final CRC (the packet's) is not in them.
    let body = &packet.raw_params;
    let per = len + 4;
    if !(body.len() + 2).is_multiple_of(per) {
        return Err(HwError::Frame(format!(
            "fast sync read reply body of {} bytes is not a whole number of {per}-byte entries",
            body.len() + 2
        )));
    }
    let n = (body.len() + 2) / per;
    let mut prefix = HEADER.to_vec();
    prefix.push(packet.id);
    prefix.extend(((body.len() + 3) as u16).to_le_bytes());
    prefix.push(inst::STATUS);
    // Each entry's CRC runs over the whole packet up to its last data byte.
    let mut crc = crc16(&prefix);
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let e = &body[k * per..];
        let (error, id, data) = (e[0], e[1], e[2..2 + len].to_vec());
        crc = crc16_update(crc, &e[..2 + len]);
        if k + 1 < n {
            let sent = u16::from_le_bytes([e[2 + len], e[3 + len]]);
            if crc != sent {
                return Err(HwError::Checksum(format!("fast sync read entry of ID {id}: running CRC mismatch")));
            }
            crc = crc16_update(crc, &e[2 + len..4 + len]);
        }
        out.push((id, error, data));
    }
    Ok(out)
}

/// Builds a Fast Sync Read reply from `(id, error, data)` entries (the emulator's side).
pub fn encode_fast_sync_status(entries: &[(u8, u8, Vec<u8>)]) -> Vec<u8> {
    let body_len: usize = entries.iter().map(|(_, _, d)| d.len() + 4).sum();
    let mut p = HEADER.to_vec();
    p.push(BROADCAST);
    p.extend(((body_len + 1) as u16).to_le_bytes());
    p.push(inst::STATUS);
    for (id, error, data) in entries {
        p.push(*error);
        p.push(*id);
        p.extend_from_slice(data);
        let crc = crc16(&p);
        p.extend(crc.to_le_bytes());
    }
    p
}
