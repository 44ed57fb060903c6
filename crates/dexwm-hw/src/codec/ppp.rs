//! PPP/HDLC-style byte stuffing of the PSYONIC Ability Hand's UART frames:
//! `7E` delimits frames, `7D` escapes the next byte (xor `20`).

/// Frame delimiter.
pub const FLAG: u8 = 0x7E;
/// Escape byte.
pub const ESC: u8 = 0x7D;
/// Xor mask of escaped bytes.
pub const MASK: u8 = 0x20;
/// Longest frame the unstuffer buffers before it gives up on a frame.
pub const MAX_FRAME: usize = 512;

/// Appends the stuffed form of `frame` (flags included) to `out`.
pub fn stuff(frame: &[u8], out: &mut Vec<u8>) {
    out.push(FLAG);
    for &b in frame {
        if b == FLAG || b == ESC {
            out.extend([ESC, b ^ MASK]);
        } else {
            out.push(b);
        }
    }
    out.push(FLAG);
}

/// Byte-by-byte unstuffer that absorbs junk between frames.
#[derive(Debug, Clone, Default)]
pub struct Unstuffer {
    buf: Vec<u8>,
    escape: bool,
    /// Frames dropped for exceeding [`MAX_FRAME`].
    pub overflows: u64,
}

impl Unstuffer {
    /// Feeds one byte; returns a completed logical frame (at least 3 bytes).
    pub fn push(&mut self, b: u8) -> Option<Vec<u8>> {
        match b {
            FLAG => {
                self.escape = false;
                let frame = std::mem::take(&mut self.buf);
                (frame.len() >= 3).then_some(frame)
            }
            ESC => {
                self.escape = true;
                None
            }
            _ => {
                let b = if std::mem::take(&mut self.escape) { b ^ MASK } else { b };
                if self.buf.len() >= MAX_FRAME {
                    self.buf.clear();
                    self.overflows += 1;
                }
                self.buf.push(b);
                None
            }
        }
    }

    /// Feeds many bytes; returns the frames they complete.
    pub fn push_all(&mut self, bytes: &[u8]) -> Vec<Vec<u8>> {
        bytes.iter().filter_map(|&b| self.push(b)).collect()
    }
}
