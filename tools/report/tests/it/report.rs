//! The report tool on fixture recordings: every plot exists and is a valid PNG and SVG,
//! report.md links them all, phases and distances come out right, and truncated or foreign
//! files fail with exit code 2 and a message naming the file.

use std::path::Path;
use std::process::Command;

use crate::common::{self, Options, PHASES, scratch, write_fixture};
use handarm_report::{analysis, data, figures};

fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &b in bytes {
        c ^= u32::from(b);
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// A PNG with its signature, a sane IHDR, every chunk's CRC right, and IEND last.
fn assert_valid_png(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert!(
        b.starts_with(b"\x89PNG\r\n\x1a\n"),
        "{}: no PNG signature",
        path.display()
    );
    let mut at = 8;
    let mut dims = None;
    let mut last = [0u8; 4];
    let mut idat = 0usize;
    while at + 12 <= b.len() {
        let len = u32::from_be_bytes(b[at..at + 4].try_into().unwrap()) as usize;
        let kind: [u8; 4] = b[at + 4..at + 8].try_into().unwrap();
        let body = &b[at + 8..at + 8 + len];
        let crc = u32::from_be_bytes(b[at + 8 + len..at + 12 + len].try_into().unwrap());
        assert_eq!(
            crc,
            crc32(&b[at + 4..at + 8 + len]),
            "{}: bad CRC",
            path.display()
        );
        if &kind == b"IHDR" {
            dims = Some((
                u32::from_be_bytes(body[0..4].try_into().unwrap()),
                u32::from_be_bytes(body[4..8].try_into().unwrap()),
            ));
        }
        if &kind == b"IDAT" {
            idat += len;
        }
        last = kind;
        at += 12 + len;
    }
    assert_eq!(at, b.len(), "{}: trailing bytes", path.display());
    assert_eq!(&last, b"IEND", "{}: no IEND", path.display());
    assert!(idat > 1000, "{}: almost no image data", path.display());
    let (w, h) = dims.expect("IHDR");
    assert!(w >= 500 && h >= 300, "{}: {w}x{h}", path.display());
    (w, h)
}

/// The code points of the shipped font subset (fonts/LICENSE.txt).
fn in_font(c: char) -> bool {
    let u = c as u32;
    matches!(u,
        0x20..=0x7E | 0xA0..=0xFF | 0x391..=0x3C9 | 0x2010..=0x2027 | 0x2030..=0x2033
        | 0x2070..=0x209F | 0x2190..=0x2193 | 0x2202 | 0x2206 | 0x2208 | 0x2211 | 0x2212
        | 0x221A | 0x221E | 0x2248 | 0x2260 | 0x2264 | 0x2265)
}

fn unescape(s: &str) -> String {
    s.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&apos;", "'")
        .replace("&amp;", "&")
}

fn assert_valid_svg(path: &Path, must_contain: &[&str]) {
    let s = std::fs::read_to_string(path).unwrap();
    // every drawn text has glyphs in the font the PNGs are drawn with
    for part in s.split("<text").skip(1) {
        let body = &part[part.find('>').unwrap() + 1..part.find("</text>").unwrap()];
        let text = unescape(body);
        if let Some(c) = text.trim().chars().find(|c| !in_font(*c)) {
            panic!(
                "{}: {c:?} (U+{:04X}) in {text:?} is not in the font",
                path.display(),
                c as u32
            );
        }
    }
    assert!(
        s.trim_start().starts_with("<svg"),
        "{}: not an SVG",
        path.display()
    );
    assert!(
        s.trim_end().ends_with("</svg>"),
        "{}: unterminated",
        path.display()
    );
    for m in must_contain {
        assert!(s.contains(m), "{}: no {m:?}", path.display());
    }
}

#[test]
fn every_plot_is_written_and_linked() {
    let dir = scratch("all");
    let rec = dir.join("run.mcap");
    write_fixture(&rec, Options::default());
    let out = dir.join("out");
    let w = handarm_report::run(&handarm_report::Args {
        recording: rec.clone(),
        out: Some(out.clone()),
    })
    .unwrap();
    let md = std::fs::read_to_string(&w.report).unwrap();
    for name in figures::NAMES {
        assert_valid_png(&out.join(format!("{name}.png")));
        let svg_text: &[&str] = if name.starts_with("loop_") {
            &["mlc-master", "windows"]
        } else {
            &["t (s)", "lift", "carry", "release"]
        };
        assert_valid_svg(&out.join(format!("{name}.svg")), svg_text);
        assert!(
            md.contains(&format!("]({name}.png)")),
            "report.md misses {name}.png"
        );
        assert!(
            md.contains(&format!("]({name}.svg)")),
            "report.md misses {name}.svg"
        );
    }
    // every image link of report.md points at a file that exists
    for part in md.split("](").skip(1) {
        let target = &part[..part.find(')').unwrap()];
        assert!(
            out.join(target).is_file(),
            "report.md links missing {target}"
        );
    }
    assert_eq!(w.files.len(), 2 * figures::NAMES.len() + 1);
    // run facts and the summary from the metadata
    assert!(
        md.contains("launch/fixture.toml") && md.contains("| clock | lockstep |"),
        "{md}"
    );
    assert!(md.contains("ok (completed)"), "{md}");
    assert!(md.contains("from the run's summary.json"), "{md}");
    assert!(md.contains("| lift | 2.480 |"), "segment row: {md}");
    // axis labels carry units
    let svg = std::fs::read_to_string(out.join("fingertip_distance_errors.svg")).unwrap();
    assert!(svg.contains("error (µm)"));
    let svg = std::fs::read_to_string(out.join("tendon_tensions.svg")).unwrap();
    assert!(svg.contains("tension (N)") && svg.contains("T6"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn phases_come_from_task_state_with_their_names() {
    let dir = scratch("phases");
    for (k, opts) in [
        Options::default(),
        Options {
            summary: false,
            ..Options::default()
        },
    ]
    .into_iter()
    .enumerate()
    {
        let rec = dir.join(format!("run{k}.mcap"));
        write_fixture(&rec, opts);
        let run = data::read_run(&rec).unwrap();
        let phases = analysis::phases(&run);
        assert_eq!(phases.len(), PHASES.len(), "{phases:?}");
        for (p, (index, kind, name, start)) in phases.iter().zip(PHASES) {
            assert_eq!((p.index, p.kind, p.name.as_str()), (index, kind, name));
            assert!((p.start_s - start).abs() < 1e-9, "{p:?} vs {start}");
        }
        for w in phases.windows(2) {
            assert_eq!(w[0].end_s, w[1].start_s);
        }
        let grasp = analysis::grasp_intervals(&run, &phases);
        assert_eq!(grasp.len(), 1);
        assert!((grasp[0].start_s - 2.0).abs() < 1e-9 && (grasp[0].end_s - 4.5).abs() < 1e-9);
        assert_eq!(grasp[0].fingers, vec![0, 1, 2]);
    }
    // without summary nor task file: the kind names
    let rec = dir.join("bare.mcap");
    write_fixture(
        &rec,
        Options {
            summary: false,
            task_attachment: false,
            ..Options::default()
        },
    );
    let run = data::read_run(&rec).unwrap();
    let names: Vec<String> = analysis::phases(&run).into_iter().map(|p| p.name).collect();
    assert_eq!(
        names,
        [
            "approach",
            "close",
            "manipulate",
            "place",
            "release",
            "home",
            "done"
        ]
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn decoded_series_and_derived_quantities_match_the_fixture() {
    let dir = scratch("series");
    let rec = dir.join("run.mcap");
    write_fixture(
        &rec,
        Options {
            summary: false,
            ..Options::default()
        },
    );
    let run = data::read_run(&rec).unwrap();
    assert_eq!(run.truth.len(), 6001);
    assert_eq!(run.task.len(), 600);
    assert_eq!(run.tips[3].len(), 3001);
    assert_eq!(run.status.len(), common::PROCESSES.len());
    assert!((run.duration_s() - common::DURATION_S).abs() < 1e-9);
    let tf = run.channels.iter().find(|c| c.topic == "/tf").unwrap();
    assert_eq!(
        (tf.schema.as_str(), tf.messages),
        ("foxglove.FrameTransform", 600)
    );

    let phases = analysis::phases(&run);
    let grasp = analysis::grasp_intervals(&run, &phases);
    assert_eq!(
        analysis::distance_pairs(&run, &grasp),
        vec![(0, 1), (0, 2), (1, 2)]
    );
    // d_01 grows by at most the bump of finger 1 along x (it lies on the +x side of 0)
    let d01 = analysis::mutual_distance(&run, 0, 1);
    let err = analysis::distance_error(&d01, &grasp);
    let max = err[0].v.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let dx = common::tip(1, 0.0)[0] - common::tip(0, 0.0)[0];
    let d = {
        let (a, b) = (common::tip(0, 0.0), common::tip(1, 0.0));
        ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt()
    };
    let expected = common::TIP_BUMP_M * dx / d; // first-order growth of |x_1 - x_0|
    assert!(
        (max - expected).abs() < 0.05 * expected,
        "{max} vs {expected}"
    );

    // the true rotation error during the grasp is the fixture's yaw offset
    let tr = &run.truth.v[run.truth.index_at(3.0).unwrap()];
    let ts = &run.task.v[run.task.index_at(3.0).unwrap()];
    let rho = analysis::rotation_error(&tr.object_pose, &ts.object_ref);
    assert!((rho[2] - common::TRUE_YAW_ERR).abs() < 1e-9, "{rho:?}");

    // friction: mu from the scene attachment, the angle from the margin
    assert_eq!(analysis::friction_mu(&run), Some(common::MU));
    let c = analysis::compute(&run, &grasp);
    assert_eq!(c.min_friction_margin, Some(common::MARGIN));
    let (rms, dmax) = c.distance_rms_max.unwrap();
    assert!(dmax >= max && rms > 0.0 && rms < dmax);

    // without summary metadata, report.md says the table is computed
    let out = dir.join("out");
    let w = handarm_report::write_report(&run, &out).unwrap();
    let md = std::fs::read_to_string(w.report).unwrap();
    assert!(md.contains("computed from the recording"), "{md}");
    assert!(
        md.contains(&format!(
            "| smallest friction margin (deg) | {:.2} |",
            common::MARGIN.to_degrees()
        )),
        "{md}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

pub(crate) fn report_bin(args: &[&std::ffi::OsStr]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_handarm-report"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_binary_writes_the_default_folder_and_prints_the_paths() {
    let dir = scratch("bin");
    let rec = dir.join("run.mcap");
    write_fixture(&rec, Options::default());
    let (code, stdout, stderr) = report_bin(&[rec.as_os_str()]);
    assert_eq!(code, 0, "{stderr}");
    let report = dir.join("report").join("report.md");
    assert!(report.is_file());
    assert!(stdout.lines().any(|l| Path::new(l) == report), "{stdout}");
    assert_eq!(stdout.lines().count(), 2 * figures::NAMES.len() + 1);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn truncated_and_foreign_files_exit_2_with_a_message() {
    let dir = scratch("bad");
    let rec = dir.join("run.mcap");
    write_fixture(&rec, Options::default());
    let bytes = std::fs::read(&rec).unwrap();

    let half = dir.join("half.mcap");
    std::fs::write(&half, &bytes[..bytes.len() / 2]).unwrap();
    let png = dir.join("picture.mcap");
    std::fs::write(
        &png,
        b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR\0\0\0\x01\0\0\0\x01\x08\x02\0\0\0",
    )
    .unwrap();
    let text = dir.join("notes.mcap");
    std::fs::write(&text, "this is a text file\nnot a recording\n").unwrap();
    let other = dir.join("other.mcap");
    common::write_other_mcap(&other);
    let no_task = dir.join("no-task.mcap");
    write_fixture(
        &no_task,
        Options {
            task_state: false,
            ..Options::default()
        },
    );
    let missing = dir.join("missing.mcap");
    // a file whose end magic is intact but whose middle is cut out
    let mut gutted = bytes[..bytes.len() / 3].to_vec();
    gutted.extend_from_slice(&bytes[bytes.len() - 8..]);
    let gut = dir.join("gutted.mcap");
    std::fs::write(&gut, &gutted).unwrap();

    for (file, words) in [
        (&half, &["truncated", "no MCAP magic at the end"][..]),
        (&png, &["not an MCAP file", "PNG"][..]),
        (&text, &["not an MCAP file", "text file"][..]),
        (&other, &["not a handarm recording", "/points"][..]),
        (
            &no_task,
            &["not a handarm recording", "no /task/state channel"][..],
        ),
        (&missing, &["cannot read"][..]),
        (&gut, &["truncated or damaged"][..]),
    ] {
        let (code, stdout, stderr) = report_bin(&[file.as_os_str()]);
        assert_eq!(code, 2, "{}: {stderr}", file.display());
        assert!(stdout.is_empty(), "{stdout}");
        assert!(stderr.contains(&file.display().to_string()), "{stderr}");
        for w in words {
            assert!(
                stderr.contains(w),
                "{}: {stderr} lacks {w:?}",
                file.display()
            );
        }
        assert!(!dir.join("report").exists(), "no report for a bad file");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
