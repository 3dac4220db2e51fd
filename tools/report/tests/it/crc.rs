//! The CRCs of the recording: a flipped byte in a chunk, an attachment, the data or the
//! summary section ends with exit code 2 naming the record and its offset, and no report;
//! an intact file passes with every CRC checked; zero CRCs ("not computed") are skipped.

use std::path::Path;

use crate::common::{Options, scratch, write_fixture};
use crate::report::report_bin;
use handarm_report::data::{self, Run};
use handarm_report::verify::{self, Verified};

/// One top-level record of an MCAP file: offset of its opcode, opcode, body range.
#[derive(Debug, Clone, Copy)]
struct Rec {
    at: usize,
    op: u8,
    body: (usize, usize),
}

/// The top-level records after the magic, up to and including the Footer.
fn records(b: &[u8]) -> Vec<Rec> {
    let mut out = Vec::new();
    let mut at = 8;
    loop {
        let op = b[at];
        let len = u64::from_le_bytes(b[at + 1..at + 9].try_into().unwrap()) as usize;
        out.push(Rec {
            at,
            op,
            body: (at + 9, at + 9 + len),
        });
        if op == 0x02 {
            return out;
        }
        at += 9 + len;
    }
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().unwrap())
}

/// A chunk's fields: offset of `uncompressed_crc`, the CRC, and the compressed data range.
fn chunk_parts(b: &[u8], c: Rec) -> (usize, u32, (usize, usize)) {
    let crc_at = c.body.0 + 24;
    let comp_len = u32_at(b, crc_at + 4) as usize;
    assert_eq!(&b[crc_at + 8..crc_at + 8 + comp_len], b"zstd");
    let size_at = crc_at + 8 + comp_len;
    let data = size_at + 8;
    (
        crc_at,
        u32_at(b, crc_at),
        (data, data + u64_at(b, size_at) as usize),
    )
}

fn zstd(data: &[u8]) -> Option<Vec<u8>> {
    zstd::stream::decode_all(data).ok()
}

/// Every decoded series of two runs is the same.
fn same_values(a: &Run, b: &Run) -> bool {
    a.task == b.task
        && a.truth == b.truth
        && a.tips == b.tips
        && a.arm_vel_ref == b.arm_vel_ref
        && a.finger_vel_ref == b.finger_vel_ref
        && a.tendons == b.tendons
        && a.status == b.status
}

/// Runs the binary on `file` and checks exit code 2, no output, no report folder, and the
/// words in its message; returns the message.
fn assert_rejected(file: &Path, words: &[String]) -> String {
    let (code, stdout, stderr) = report_bin(&[file.as_os_str()]);
    assert_eq!(code, 2, "{}: {stderr}", file.display());
    assert!(stdout.is_empty(), "{stdout}");
    assert!(stderr.contains(&file.display().to_string()), "{stderr}");
    for w in words {
        assert!(stderr.contains(w.as_str()), "{stderr} lacks {w:?}");
    }
    let out = file.parent().unwrap().join("report");
    assert!(
        !out.exists(),
        "a report folder for a damaged file: {stderr}"
    );
    stderr
}

fn hex(crc: u32) -> String {
    format!("{crc:#010x}")
}

#[test]
fn an_intact_recording_passes_with_every_crc_checked() {
    let dir = scratch("crc-intact");
    let rec = dir.join("run.mcap");
    write_fixture(&rec, Options::default());
    let b = std::fs::read(&rec).unwrap();
    let recs = records(&b);
    let chunks = recs.iter().filter(|r| r.op == 0x06).count();
    let attachments = recs.iter().filter(|r| r.op == 0x09).count();
    assert!(chunks > 1, "{chunks} chunks");
    let v = verify::check_crcs(&rec, &b).unwrap();
    assert_eq!(
        v,
        Verified {
            chunks,
            chunks_without_crc: 0,
            attachments,
            data_section: true,
            summary_section: true,
        }
    );
    let (code, _, stderr) = report_bin(&[rec.as_os_str()]);
    assert_eq!(code, 0, "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The finding: a byte flipped inside a chunk's compressed data that still decompresses,
/// into a changed number, decodes into a different run without a word; with the chunk's
/// CRC the report refuses the file and names the chunk.
#[test]
fn a_flipped_byte_in_a_chunk_exits_2_naming_the_chunk_offset() {
    let dir = scratch("crc-chunk");
    let good = dir.join("good.mcap");
    write_fixture(&good, Options::default());
    let b = std::fs::read(&good).unwrap();
    let intact = data::decode(&good, &b).unwrap();
    let recs = records(&b);
    let chunk = *recs.iter().find(|r| r.op == 0x06).unwrap();
    let data_end = *recs.iter().find(|r| r.op == 0x0F).unwrap();
    let (crc_at, crc, (d0, d1)) = chunk_parts(&b, chunk);
    let plain = zstd(&b[d0..d1]).unwrap();
    assert_eq!(crc32fast::hash(&plain), crc);

    // Search the compressed data for a flip that decompresses to the same length with only
    // digits changed (a number in a JSON message), and that changes a decoded value when
    // the CRCs are cleared; also keep the first flip that breaks decompression.
    let mut silent = None;
    let mut broken = None;
    let mut comp = b[d0..d1].to_vec();
    'search: for at in 64..comp.len() {
        for bit in 0..8 {
            if silent.is_some() && broken.is_some() {
                break 'search;
            }
            comp[at] ^= 1 << bit;
            let out = zstd(&comp);
            comp[at] ^= 1 << bit;
            let flipped = || {
                let mut f = b.clone();
                f[d0 + at] ^= 1 << bit;
                f
            };
            let Some(out) = out else {
                if broken.is_none() {
                    broken = Some(flipped());
                }
                continue;
            };
            let digits_only = out.len() == plain.len()
                && out != plain
                && out
                    .iter()
                    .zip(&plain)
                    .all(|(x, y)| x == y || (x.is_ascii_digit() && y.is_ascii_digit()));
            if silent.is_some() || !digits_only {
                continue;
            }
            // without the chunk and data section CRCs nothing tells the flip apart
            let f = flipped();
            let mut blind = f.clone();
            blind[crc_at..crc_at + 4].fill(0);
            blind[data_end.body.0..data_end.body.0 + 4].fill(0);
            if let Ok(run) = data::decode(&good, &blind)
                && !same_values(&run, &intact)
            {
                silent = Some((f, crc32fast::hash(&out)));
            }
        }
    }
    let (flipped, computed) = silent.expect("a flip that changes a value and decodes");
    let file = dir.join("flipped.mcap");
    std::fs::write(&file, &flipped).unwrap();
    let msg = assert_rejected(
        &file,
        &[
            "CRC mismatch".into(),
            format!("chunk at byte {}", chunk.at),
            hex(crc),
            hex(computed),
        ],
    );
    assert!(!msg.contains("data section"), "{msg}");

    let file = dir.join("broken.mcap");
    std::fs::write(&file, broken.expect("a flip that breaks decompression")).unwrap();
    assert_rejected(
        &file,
        &[
            format!("chunk at byte {} is damaged", chunk.at),
            "zstd".into(),
        ],
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_flipped_byte_in_an_attachment_exits_2_naming_the_attachment() {
    let dir = scratch("crc-attachment");
    let good = dir.join("good.mcap");
    write_fixture(&good, Options::default());
    let mut b = std::fs::read(&good).unwrap();
    let att = *records(&b)
        .iter()
        .find(|r| {
            r.op == 0x09
                && b[r.body.0..r.body.1]
                    .windows(10)
                    .any(|w| w == b"robot.urdf")
        })
        .unwrap();
    let (s, e) = att.body;
    let expected = u32_at(&b, e - 4);
    assert_ne!(expected, 0);
    // a byte of the URDF text itself
    let text = b[s..e].windows(6).position(|w| w == b"handar").unwrap();
    b[s + text] ^= 0x20;
    let computed = crc32fast::hash(&b[s..e - 4]);
    let file = dir.join("run.mcap");
    std::fs::write(&file, &b).unwrap();
    assert_rejected(
        &file,
        &[
            "CRC mismatch".into(),
            format!("attachment robot.urdf at byte {}", att.at),
            hex(expected),
            hex(computed),
        ],
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A Message Index record is read by no one here: only the data section CRC covers it.
#[test]
fn a_flipped_byte_outside_chunks_and_attachments_fails_the_data_section_crc() {
    let dir = scratch("crc-data");
    let good = dir.join("good.mcap");
    write_fixture(&good, Options::default());
    let mut b = std::fs::read(&good).unwrap();
    let recs = records(&b);
    let index = *recs.iter().find(|r| r.op == 0x07).unwrap();
    let data_end = *recs.iter().find(|r| r.op == 0x0F).unwrap();
    let expected = u32_at(&b, data_end.body.0);
    b[index.body.1 - 1] ^= 0x01;
    let computed = crc32fast::hash(&b[..data_end.at]);
    let file = dir.join("run.mcap");
    std::fs::write(&file, &b).unwrap();
    assert_rejected(
        &file,
        &[
            format!(
                "data section (CRC in the DataEnd record) at byte {}",
                data_end.at
            ),
            hex(expected),
            hex(computed),
        ],
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_flipped_byte_in_the_summary_fails_the_summary_crc() {
    let dir = scratch("crc-summary");
    let good = dir.join("good.mcap");
    write_fixture(&good, Options::default());
    let mut b = std::fs::read(&good).unwrap();
    let recs = records(&b);
    let stats = *recs.iter().find(|r| r.op == 0x0B).unwrap();
    let footer = *recs.last().unwrap();
    let summary_start = u64_at(&b, footer.body.0) as usize;
    assert!(summary_start > 0 && summary_start <= stats.at);
    let expected = u32_at(&b, footer.body.0 + 16);
    b[stats.body.0] ^= 0x01; // message_count
    let computed = crc32fast::hash(&b[summary_start..footer.body.0 + 16]);
    let file = dir.join("run.mcap");
    std::fs::write(&file, &b).unwrap();
    assert_rejected(
        &file,
        &[
            format!("summary section (CRC in the Footer) at byte {}", footer.at),
            hex(expected),
            hex(computed),
        ],
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_recording_without_crcs_is_read_unchecked() {
    let dir = scratch("crc-none");
    let rec = dir.join("run.mcap");
    write_fixture(
        &rec,
        Options {
            crcs: false,
            ..Options::default()
        },
    );
    let b = std::fs::read(&rec).unwrap();
    let chunks = records(&b).iter().filter(|r| r.op == 0x06).count();
    let v = verify::check_crcs(&rec, &b).unwrap();
    assert_eq!(
        v,
        Verified {
            chunks_without_crc: chunks,
            ..Verified::default()
        }
    );
    let (code, _, stderr) = report_bin(&[rec.as_os_str()]);
    assert_eq!(code, 0, "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}
