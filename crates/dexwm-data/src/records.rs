//! MCAP records checked before the `mcap` crate parses them. Its parsers
//! reserve every string, byte array and map by the length the record
//! declares, so one corrupt length (a string claiming 1.7 GB inside a
//! record of 200 bytes) would allocate that much before the read fails.
//! Here every length-prefixed field of every record type of the MCAP
//! specification is checked against the bytes its record holds, and a
//! chunk's uncompressed size against [`MAX_CHUNK_BYTES`], first; chunks are
//! decompressed and their records walked here too, so that no record
//! reaches `mcap` unchecked.

use mcap::records::{ChunkHeader, Record, op};
use std::borrow::Cow;

/// The largest uncompressed chunk read (dexwm writes chunks of a few
/// megabytes; the `mcap` crate's writer defaults to 768 KiB).
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// A record's fields, consumed front to back.
struct Fields<'a> {
    rest: &'a [u8],
    record: &'static str,
}

impl<'a> Fields<'a> {
    fn take(&mut self, n: u64, field: &str) -> Result<&'a [u8], String> {
        if n > self.rest.len() as u64 {
            return Err(format!("the {} record's {field} declares {n} bytes, {} remain", self.record, self.rest.len()));
        }
        let (head, tail) = self.rest.split_at(n as usize);
        self.rest = tail;
        Ok(head)
    }

    fn uint(&mut self, bytes: usize, field: &str) -> Result<u64, String> {
        let raw = self.take(bytes as u64, field)?;
        let mut le = [0u8; 8];
        le[..bytes].copy_from_slice(raw);
        Ok(u64::from_le_bytes(le))
    }

    fn skip(&mut self, bytes: u64, field: &str) -> Result<(), String> {
        self.take(bytes, field).map(|_| ())
    }

    /// A string or byte array with a `u32` (or `u64`) length prefix.
    fn prefixed(&mut self, len_bytes: usize, field: &str) -> Result<&'a [u8], String> {
        let n = self.uint(len_bytes, field)?;
        self.take(n, field)
    }

    /// A map with a `u32` byte length whose keys and values are strings.
    fn string_map(&mut self, field: &str) -> Result<(), String> {
        let mut map = Fields { rest: self.prefixed(4, field)?, record: self.record };
        while !map.rest.is_empty() {
            map.prefixed(4, field)?;
            map.prefixed(4, field)?;
        }
        Ok(())
    }
}

/// Checks the lengths inside one record's body against the body.
pub fn check_record(opcode: u8, body: &[u8]) -> Result<(), String> {
    let record = match opcode {
        op::HEADER => "header",
        op::SCHEMA => "schema",
        op::CHANNEL => "channel",
        op::CHUNK => "chunk",
        op::MESSAGE_INDEX => "message index",
        op::CHUNK_INDEX => "chunk index",
        op::ATTACHMENT => "attachment",
        op::ATTACHMENT_INDEX => "attachment index",
        op::STATISTICS => "statistics",
        op::METADATA => "metadata",
        op::METADATA_INDEX => "metadata index",
        // Footer, message, summary offset, data end and unknown records hold
        // no length-prefixed field (or are skipped).
        _ => return Ok(()),
    };
    let mut f = Fields { rest: body, record };
    match opcode {
        op::HEADER => {
            f.prefixed(4, "profile")?;
            f.prefixed(4, "library")?;
        }
        op::SCHEMA => {
            f.skip(2, "id")?;
            f.prefixed(4, "name")?;
            f.prefixed(4, "encoding")?;
            f.prefixed(4, "data")?;
        }
        op::CHANNEL => {
            f.skip(4, "ids")?;
            f.prefixed(4, "topic")?;
            f.prefixed(4, "message encoding")?;
            f.string_map("metadata")?;
        }
        op::CHUNK => {
            f.skip(16, "times")?;
            let uncompressed = f.uint(8, "uncompressed size")?;
            if uncompressed > MAX_CHUNK_BYTES {
                return Err(format!(
                    "the chunk record declares {uncompressed} uncompressed bytes, more than the {MAX_CHUNK_BYTES} read"
                ));
            }
            f.skip(4, "crc")?;
            f.prefixed(4, "compression")?;
            f.prefixed(8, "records")?;
        }
        op::MESSAGE_INDEX => {
            f.skip(2, "channel id")?;
            f.prefixed(4, "records")?;
        }
        op::CHUNK_INDEX => {
            f.skip(32, "times and offsets")?;
            f.prefixed(4, "message index offsets")?;
            f.skip(8, "message index length")?;
            f.prefixed(4, "compression")?;
            f.skip(16, "sizes")?;
        }
        op::ATTACHMENT => {
            f.skip(16, "times")?;
            f.prefixed(4, "name")?;
            f.prefixed(4, "media type")?;
            f.prefixed(8, "data")?;
        }
        op::ATTACHMENT_INDEX => {
            f.skip(40, "offsets, times and size")?;
            f.prefixed(4, "name")?;
            f.prefixed(4, "media type")?;
        }
        op::STATISTICS => {
            f.skip(42, "counts and times")?;
            f.prefixed(4, "channel message counts")?;
        }
        op::METADATA => {
            f.prefixed(4, "name")?;
            f.string_map("metadata")?;
        }
        op::METADATA_INDEX => {
            f.skip(16, "offset and length")?;
            f.prefixed(4, "name")?;
        }
        _ => {}
    }
    Ok(())
}

/// The next record of `bytes` at `pos`: its opcode, body and end, or why
/// there is none (cut off, or a length past the end).
pub fn record_at(bytes: &[u8], pos: usize) -> Result<(u8, &[u8], usize), String> {
    if pos > bytes.len() || bytes.len() - pos < 9 {
        return Err(format!("a record header is cut off at byte {pos}"));
    }
    let mut len = [0u8; 8];
    len.copy_from_slice(&bytes[pos + 1..pos + 9]);
    let len = u64::from_le_bytes(len);
    let remain = (bytes.len() - pos - 9) as u64;
    if len > remain {
        return Err(format!("the record at byte {pos} is incomplete (it declares {len} bytes, {remain} remain)"));
    }
    let end = pos + 9 + len as usize;
    Ok((bytes[pos], &bytes[pos + 9..end], end))
}

/// Why [`check_file`] did not reach a sound footer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FileProblem {
    /// The file stops before its footer (its writer did not finish).
    Unfinished(String),
    /// A record's lengths do not fit it.
    Unsound(String),
}

/// Walks a whole file's records, from the magic to the footer, checking each.
pub fn check_file(bytes: &[u8]) -> Result<(), FileProblem> {
    let mut pos = mcap::MAGIC.len();
    while pos < bytes.len() {
        let (opcode, body, end) = record_at(bytes, pos).map_err(FileProblem::Unfinished)?;
        check_record(opcode, body).map_err(|e| FileProblem::Unsound(format!("at byte {pos}: {e}")))?;
        if opcode == op::FOOTER {
            return Ok(());
        }
        pos = end;
    }
    Err(FileProblem::Unfinished("the file ends before its footer".into()))
}

/// A chunk's records, decompressed (within the declared size, which
/// [`check_record`] bounds) and checked against their CRC where one is given.
pub fn chunk_payload<'a>(header: &ChunkHeader, data: &'a [u8]) -> Result<Cow<'a, [u8]>, String> {
    let size = header.uncompressed_size;
    if size > MAX_CHUNK_BYTES {
        return Err(format!("the chunk declares {size} uncompressed bytes, more than the {MAX_CHUNK_BYTES} read"));
    }
    let payload = match header.compression.as_str() {
        "" => Cow::Borrowed(data),
        "zstd" => Cow::Owned(
            zstd::bulk::decompress(data, size as usize).map_err(|e| format!("the chunk does not decompress: {e}"))?,
        ),
        other => return Err(format!("the chunk's compression {other:?} is not read (zstd or none)")),
    };
    if payload.len() as u64 != size {
        return Err(format!("the chunk holds {} bytes, its header says {size}", payload.len()));
    }
    if header.uncompressed_crc != 0 && crc32fast::hash(&payload) != header.uncompressed_crc {
        return Err("the chunk's records do not match their CRC".into());
    }
    Ok(payload)
}

/// The records of a decompressed chunk, each checked before it is parsed.
pub fn chunk_records(payload: &[u8]) -> impl Iterator<Item = Result<Record<'_>, String>> {
    let mut pos = 0;
    std::iter::from_fn(move || {
        if pos >= payload.len() {
            return None;
        }
        let next = record_at(payload, pos).and_then(|(opcode, body, end)| {
            check_record(opcode, body)?;
            let record =
                mcap::parse_record(opcode, body).map_err(|e| format!("the record at byte {pos} is corrupt ({e})"));
            pos = end;
            record
        });
        if next.is_err() {
            pos = payload.len(); // one error ends the chunk
        }
        Some(next)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(s: &[u8]) -> Vec<u8> {
        let mut out = (s.len() as u32).to_le_bytes().to_vec();
        out.extend_from_slice(s);
        out
    }

    #[test]
    fn a_length_past_its_record_is_refused_before_parsing() {
        let mut metadata = string(b"episode");
        metadata.extend(10u32.to_le_bytes());
        metadata.extend(string(b"k"));
        metadata.extend(string(b"v"));
        assert_eq!(check_record(op::METADATA, &metadata), Ok(()));
        assert!(matches!(mcap::parse_record(op::METADATA, &metadata), Ok(Record::Metadata(_))));
        // The name claims 1.7 GB; the map's value claims past the map.
        let mut huge = metadata.clone();
        huge[..4].copy_from_slice(&1_701_080_687u32.to_le_bytes());
        let err = check_record(op::METADATA, &huge).unwrap_err();
        assert!(err.contains("metadata record's name declares 1701080687 bytes"), "{err}");
        let mut past = metadata.clone();
        let value_len = past.len() - 5;
        past[value_len..value_len + 4].copy_from_slice(&9u32.to_le_bytes());
        assert!(check_record(op::METADATA, &past).unwrap_err().contains("metadata"));
    }

    #[test]
    fn a_chunk_larger_than_the_limit_is_refused() {
        let mut chunk = vec![0u8; 16];
        chunk.extend((MAX_CHUNK_BYTES + 1).to_le_bytes());
        chunk.extend(0u32.to_le_bytes());
        chunk.extend(string(b""));
        chunk.extend(0u64.to_le_bytes());
        assert!(check_record(op::CHUNK, &chunk).unwrap_err().contains("uncompressed bytes"));
    }
}
