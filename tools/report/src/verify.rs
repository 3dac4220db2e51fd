//! The CRC-32 checks of an MCAP file, each record named by its byte offset.
//!
//! The MCAP format defines four CRC-32s, each optional (zero means "not computed"):
//!
//! | record | field | covers |
//! |---|---|---|
//! | Chunk | `uncompressed_crc` | the chunk's records after decompression |
//! | Attachment | `crc` | the record's fields before it (times, name, media type, data) |
//! | DataEnd | `data_section_crc` | every byte from the start of the file up to the DataEnd record |
//! | Footer | `summary_crc` | the summary and summary offset sections and the Footer up to the CRC |
//!
//! The recorder writes all four. The mcap crate checks attachment CRCs as it parses and the
//! others on request, but its errors do not say where in the file the bad record is; this
//! walk over the file's top-level records does, and it runs before anything is decoded, so a
//! damaged file yields no report at all. Records are checked in file order, so a damaged
//! chunk is named as the chunk, not only as a bad data section.

use std::io::Read;
use std::path::Path;

use crate::ReportError;

/// Length of the MCAP magic that opens and closes every file.
const MAGIC_LEN: usize = 8;
/// Opcode (1 byte) and record length (8 bytes).
const RECORD_PREFIX: usize = 9;
/// Opcodes of the records that carry a CRC, and the Footer that ends the walk.
const OP_FOOTER: u8 = 0x02;
const OP_CHUNK: u8 = 0x06;
const OP_ATTACHMENT: u8 = 0x09;
const OP_DATA_END: u8 = 0x0F;
/// Decompressed chunk bytes reserved up front at most; a damaged `uncompressed_size` must
/// not allocate more than the data actually decompresses to.
const MAX_PREALLOC: usize = 64 << 20;

/// The CRCs a file carried and that matched.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Verified {
    /// Chunks with a non-zero `uncompressed_crc`.
    pub chunks: usize,
    /// Chunks that carried no CRC (zero).
    pub chunks_without_crc: usize,
    /// Attachments with a non-zero `crc`.
    pub attachments: usize,
    /// The DataEnd record carried a non-zero data section CRC.
    pub data_section: bool,
    /// The Footer carried a non-zero summary CRC.
    pub summary_section: bool,
}

/// Little-endian field reader over one record body; `None` when the body is too short.
struct Fields<'a> {
    body: &'a [u8],
    at: usize,
}

impl<'a> Fields<'a> {
    fn new(body: &'a [u8]) -> Self {
        Self { body, at: 0 }
    }
    fn bytes(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.at.checked_add(n)?;
        let b = self.body.get(self.at..end)?;
        self.at = end;
        Some(b)
    }
    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.bytes(4)?.try_into().ok()?))
    }
    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.bytes(8)?.try_into().ok()?))
    }
    /// A `uint32` length-prefixed string, as raw bytes.
    fn string(&mut self) -> Option<&'a [u8]> {
        let n = self.u32()? as usize;
        self.bytes(n)
    }
}

/// Checks every non-zero CRC of the file in `bytes` (which starts and ends with the MCAP
/// magic; `path` only names it in errors).
///
/// Fails with [`ReportError::CrcMismatch`] naming the first record whose CRC does not match,
/// [`ReportError::DamagedRecord`] for a chunk that does not decompress or a record too short
/// for its fields, and [`ReportError::Truncated`] when a record runs past the end of the file.
pub fn check_crcs(path: &Path, bytes: &[u8]) -> Result<Verified, ReportError> {
    let mut done = Verified::default();
    let mut scratch = Vec::new();
    let mut at = MAGIC_LEN;
    // Where the summary section begins when the Footer does not say: after the DataEnd.
    let mut after_data_end = None;
    let damaged = |record: &str, offset: usize, what: String| ReportError::DamagedRecord {
        path: path.to_owned(),
        record: record.to_owned(),
        offset: offset as u64,
        what,
    };
    let mismatch = |record: String, offset: usize, covers: String, expected, computed| {
        ReportError::CrcMismatch {
            path: path.to_owned(),
            record,
            offset: offset as u64,
            covers,
            expected,
            computed,
        }
    };
    // Records end before the closing magic.
    let end = bytes.len().saturating_sub(MAGIC_LEN);
    loop {
        let truncated = |what: String| ReportError::Truncated {
            path: path.to_owned(),
            what,
        };
        if at >= end {
            return Err(truncated(format!(
                "no Footer record before the closing magic at byte {end}"
            )));
        }
        let Some(prefix) = bytes
            .get(at..at + RECORD_PREFIX)
            .filter(|_| at + RECORD_PREFIX <= end)
        else {
            return Err(truncated(format!(
                "the record header at byte {at} runs into the closing magic at byte {end}"
            )));
        };
        let op = prefix[0];
        let len = u64::from_le_bytes(prefix[1..].try_into().expect("8 bytes"));
        let start = at + RECORD_PREFIX;
        let left = end - start;
        let body = match usize::try_from(len) {
            Ok(n) if n <= left => &bytes[start..start + n],
            _ => {
                return Err(truncated(format!(
                    "the record at byte {at} (opcode {op:#04x}) is {len} bytes long, only {left} \
                     are left before the closing magic"
                )));
            }
        };
        match op {
            OP_CHUNK => {
                let Some((size, crc, compression, data)) = chunk_fields(body) else {
                    return Err(damaged(
                        "chunk",
                        at,
                        format!("its {len}-byte body is too short for the chunk header and data"),
                    ));
                };
                let records: Option<&[u8]> = match compression {
                    _ if crc == 0 => None,
                    b"" => Some(data),
                    b"zstd" => {
                        decompress_zstd(data, size, &mut scratch)
                            .map_err(|what| damaged("chunk", at, what))?;
                        Some(&scratch)
                    }
                    // Nothing to check it with: the decoder reports it as unsupported.
                    _ => None,
                };
                if let Some(records) = records {
                    if records.len() as u64 != size {
                        return Err(damaged(
                            "chunk",
                            at,
                            format!(
                                "its records decompress to {} bytes, its header says {size}",
                                records.len()
                            ),
                        ));
                    }
                    let computed = crc32fast::hash(records);
                    if computed != crc {
                        return Err(mismatch(
                            "chunk".into(),
                            at,
                            format!("CRC-32 of its {size} decompressed bytes"),
                            crc,
                            computed,
                        ));
                    }
                    done.chunks += 1;
                } else {
                    done.chunks_without_crc += 1;
                }
            }
            OP_ATTACHMENT => {
                let Some((name, covered, crc)) = attachment_fields(body) else {
                    return Err(damaged(
                        "attachment",
                        at,
                        format!("its {len}-byte body is too short for its fields and CRC"),
                    ));
                };
                if crc != 0 {
                    let computed = crc32fast::hash(&body[..covered]);
                    if computed != crc {
                        return Err(mismatch(
                            format!("attachment {}", String::from_utf8_lossy(name)),
                            at,
                            format!("CRC-32 of its fields before the CRC, {covered} bytes"),
                            crc,
                            computed,
                        ));
                    }
                    done.attachments += 1;
                }
            }
            OP_DATA_END => {
                let Some(crc) = Fields::new(body).u32() else {
                    return Err(damaged(
                        "DataEnd record",
                        at,
                        format!("its body is {len} bytes, less than its 4-byte CRC"),
                    ));
                };
                if crc != 0 {
                    let computed = crc32fast::hash(&bytes[..at]);
                    if computed != crc {
                        return Err(mismatch(
                            "data section (CRC in the DataEnd record)".into(),
                            at,
                            format!("CRC-32 of bytes 0..{at}, everything before the DataEnd"),
                            crc,
                            computed,
                        ));
                    }
                    done.data_section = true;
                }
                after_data_end = Some(start + body.len());
            }
            OP_FOOTER => {
                let Some((summary_start, crc)) = footer_fields(body) else {
                    return Err(damaged(
                        "Footer",
                        at,
                        format!("its body is {len} bytes, less than its 20 bytes of fields"),
                    ));
                };
                if crc != 0 {
                    // up to and including summary_offset_start
                    let end = start + 16;
                    let from = match summary_start {
                        0 => after_data_end.unwrap_or(at),
                        s => usize::try_from(s).unwrap_or(usize::MAX),
                    };
                    if from > at {
                        return Err(damaged(
                            "Footer",
                            at,
                            format!("its summary_start {summary_start} is past the Footer"),
                        ));
                    }
                    let computed = crc32fast::hash(&bytes[from..end]);
                    if computed != crc {
                        return Err(mismatch(
                            "summary section (CRC in the Footer)".into(),
                            at,
                            format!("CRC-32 of bytes {from}..{end}, the summary up to the CRC"),
                            crc,
                            computed,
                        ));
                    }
                    done.summary_section = true;
                }
                return Ok(done);
            }
            _ => {}
        }
        at = start + body.len();
    }
}

/// A chunk body's uncompressed size, CRC, compression and compressed records.
fn chunk_fields(body: &[u8]) -> Option<(u64, u32, &[u8], &[u8])> {
    let mut f = Fields::new(body);
    let _start_time = f.u64()?;
    let _end_time = f.u64()?;
    let size = f.u64()?;
    let crc = f.u32()?;
    let compression = f.string()?;
    let compressed_size = usize::try_from(f.u64()?).ok()?;
    Some((size, crc, compression, f.bytes(compressed_size)?))
}

/// An attachment body's name, the length of the fields its CRC covers, and the CRC.
fn attachment_fields(body: &[u8]) -> Option<(&[u8], usize, u32)> {
    let mut f = Fields::new(body);
    let _log_time = f.u64()?;
    let _create_time = f.u64()?;
    let name = f.string()?;
    let _media_type = f.string()?;
    let data_len = usize::try_from(f.u64()?).ok()?;
    let _data = f.bytes(data_len)?;
    let covered = f.at;
    Some((name, covered, f.u32()?))
}

/// A Footer body's summary_start and summary CRC.
fn footer_fields(body: &[u8]) -> Option<(u64, u32)> {
    let mut f = Fields::new(body);
    let summary_start = f.u64()?;
    let _summary_offset_start = f.u64()?;
    Some((summary_start, f.u32()?))
}

/// Decompresses one zstd chunk into `out` (cleared first), at most `size` + 1 bytes, so a
/// wrong size shows as a length mismatch instead of an allocation of that size.
fn decompress_zstd(data: &[u8], size: u64, out: &mut Vec<u8>) -> Result<(), String> {
    out.clear();
    out.reserve(usize::try_from(size).map_or(MAX_PREALLOC, |s| s.min(MAX_PREALLOC)));
    let mut dec =
        zstd::stream::read::Decoder::with_buffer(data).map_err(|e| format!("zstd decoder: {e}"))?;
    dec.by_ref()
        .take(size.saturating_add(1))
        .read_to_end(out)
        .map_err(|e| format!("its zstd data does not decompress: {e}"))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(op: u8, body: &[u8]) -> Vec<u8> {
        let mut r = vec![op];
        r.extend_from_slice(&(body.len() as u64).to_le_bytes());
        r.extend_from_slice(body);
        r
    }

    fn file(records: &[Vec<u8>]) -> Vec<u8> {
        let mut b = b"\x89MCAP0\r\n".to_vec();
        for r in records {
            b.extend_from_slice(r);
        }
        b.extend_from_slice(b"\x89MCAP0\r\n");
        b
    }

    fn footer(summary_start: u64, crc: u32) -> Vec<u8> {
        let mut body = summary_start.to_le_bytes().to_vec();
        body.extend_from_slice(&0u64.to_le_bytes());
        body.extend_from_slice(&crc.to_le_bytes());
        record(OP_FOOTER, &body)
    }

    #[test]
    fn zero_crcs_are_not_checked() {
        let header = record(0x01, &[0; 8]);
        let b = file(&[header, record(OP_DATA_END, &[0; 4]), footer(0, 0)]);
        let v = check_crcs(Path::new("x.mcap"), &b).unwrap();
        assert_eq!(v, Verified::default());
    }

    #[test]
    fn a_record_longer_than_the_file_is_truncation_at_its_offset() {
        let mut long = record(0x01, &[0; 8]);
        long[1..9].copy_from_slice(&1000u64.to_le_bytes());
        let b = file(&[long]);
        let e = check_crcs(Path::new("x.mcap"), &b).unwrap_err();
        assert!(matches!(e, ReportError::Truncated { .. }), "{e}");
        assert!(e.to_string().contains("record at byte 8"), "{e}");
    }

    #[test]
    fn the_summary_crc_covers_from_the_data_end_when_summary_start_is_zero() {
        let header = record(0x01, &[0; 8]);
        let data_end = record(OP_DATA_END, &[0; 4]);
        let footer_at = 8 + header.len() + data_end.len();
        let mut b = file(&[header, data_end, footer(0, 0)]);
        let crc = crc32fast::hash(&b[footer_at..footer_at + RECORD_PREFIX + 16]);
        let crc_at = footer_at + RECORD_PREFIX + 16;
        b[crc_at..crc_at + 4].copy_from_slice(&crc.to_le_bytes());
        let v = check_crcs(Path::new("x.mcap"), &b).unwrap();
        assert!(v.summary_section);
        b[crc_at] ^= 1;
        let e = check_crcs(Path::new("x.mcap"), &b).unwrap_err();
        assert!(matches!(e, ReportError::CrcMismatch { .. }), "{e}");
    }
}
