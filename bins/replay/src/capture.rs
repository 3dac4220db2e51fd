//! `--capture FILE`: what the processes under replay publish, into an MCAP file of the
//! recording's layout (one CDR channel per catalog topic, ros2msg schema, metadata `service`
//! and `type`; log time = stamp + `run.log_time_offset_ns`), so that it reads like a
//! recording and compares with one topic by topic.
//!
//! Taps ([`Tap`]) never block a publisher. In lockstep the replay drains them after every
//! tick's acks, when every output of the tick is in and at most one tick of samples waits
//! per topic: nothing is lost. In real time it drains them between its samples, at least
//! every [`crate::DRAIN_EVERY_NS`].

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use handarm_msgs::catalog::MsgType;
use handarm_msgs::ros2;
use handarm_recorder::ChannelSpec;
use handarm_runtime::{AnyTap, Runtime};
use mcap::records::MessageHeader;

use crate::ReplayError;

struct Captured {
    topic: String,
    tap: Box<dyn AnyTap>,
    id: u16,
    written: u64,
}

/// The capture file and its taps.
pub struct Capture {
    path: PathBuf,
    w: mcap::Writer<BufWriter<File>>,
    channels: Vec<Captured>,
    log_offset_ns: u64,
    buf: Vec<u8>,
}

impl std::fmt::Debug for Capture {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Capture")
            .field("path", &self.path)
            .field("channels", &self.channels.len())
            .finish()
    }
}

/// What a capture wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CaptureStats {
    /// the file
    pub path: PathBuf,
    /// messages written
    pub written: u64,
    /// samples lost (sequence gaps)
    pub lost: u64,
}

impl Capture {
    /// Opens taps on `specs` and creates `path`, with metadata `run` = `run` plus
    /// `log_time_offset_ns`.
    pub fn open(
        rt: &Runtime,
        path: &Path,
        specs: &[ChannelSpec],
        log_offset_ns: u64,
        mut run: BTreeMap<String, String>,
    ) -> Result<Self, ReplayError> {
        let err = |what: String| ReplayError::Capture {
            path: path.to_owned(),
            what,
        };
        let file = File::create(path).map_err(|e| err(format!("creating it: {e}")))?;
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .profile("")
            .library("handarm-replay")
            .create(BufWriter::new(file))
            .map_err(|e| err(e.to_string()))?;
        let mut schemas: BTreeMap<MsgType, u16> = BTreeMap::new();
        let mut channels = Vec::with_capacity(specs.len());
        for s in specs {
            let sid = match schemas.get(&s.msg) {
                Some(id) => *id,
                None => {
                    let text = ros2::schema(s.msg).map_err(|e| err(e.to_string()))?;
                    let id = w
                        .add_schema(
                            &ros2::schema_name(s.msg),
                            ros2::SCHEMA_ENCODING,
                            text.as_bytes(),
                        )
                        .map_err(|e| err(e.to_string()))?;
                    schemas.insert(s.msg, id);
                    id
                }
            };
            let meta = BTreeMap::from([
                ("service".to_owned(), s.service.clone()),
                ("type".to_owned(), s.msg.type_name().to_owned()),
            ]);
            let id = w
                .add_channel(sid, &s.topic, ros2::MESSAGE_ENCODING, &meta)
                .map_err(|e| err(e.to_string()))?;
            let tap = rt.any_tap(s.msg, &s.service)?;
            channels.push(Captured {
                topic: s.topic.clone(),
                tap,
                id,
                written: 0,
            });
        }
        run.insert("log_time_offset_ns".into(), log_offset_ns.to_string());
        w.write_metadata(&mcap::records::Metadata {
            name: "run".into(),
            metadata: run,
        })
        .map_err(|e| err(e.to_string()))?;
        Ok(Self {
            path: path.to_owned(),
            w,
            channels,
            log_offset_ns,
            buf: Vec::with_capacity(4096),
        })
    }

    /// Writes every sample the taps hold, topic by topic in catalog order.
    pub fn drain(&mut self) -> Result<usize, ReplayError> {
        let mut n = 0;
        let mut failed = None;
        for c in &mut self.channels {
            let (w, buf, off, path) = (&mut self.w, &mut self.buf, self.log_offset_ns, &self.path);
            let written = &mut c.written;
            let (id, topic) = (c.id, &c.topic);
            n += c.tap.drain_any(&mut |m| {
                let m = &m;
                if failed.is_some() {
                    return;
                }
                buf.clear();
                let h = *m.header();
                let r = ros2::encode(m, buf)
                    .map_err(|e| e.to_string())
                    .and_then(|()| {
                        let header = MessageHeader {
                            channel_id: id,
                            sequence: h.seq as u32,
                            log_time: h.stamp_ns + off,
                            publish_time: h.stamp_ns + off,
                        };
                        w.write_to_known_channel(&header, buf)
                            .map_err(|e| e.to_string())
                    });
                match r {
                    Ok(()) => *written += 1,
                    Err(what) => {
                        failed = Some(ReplayError::Capture {
                            path: path.clone(),
                            what: format!("{topic}: {what}"),
                        })
                    }
                }
            })?;
        }
        match failed {
            Some(e) => Err(e),
            None => Ok(n),
        }
    }

    /// Drains the taps a last time, writes metadata `recording` (per channel
    /// `"<written> <lost>"`, as the recorder does) and completes the file.
    pub fn finish(mut self) -> Result<CaptureStats, ReplayError> {
        self.drain()?;
        let err = |what: String| ReplayError::Capture {
            path: self.path.clone(),
            what,
        };
        let counts: BTreeMap<String, String> = self
            .channels
            .iter()
            .map(|c| (c.topic.clone(), format!("{} {}", c.written, c.tap.lost())))
            .collect();
        self.w
            .write_metadata(&mcap::records::Metadata {
                name: "recording".into(),
                metadata: counts,
            })
            .map_err(|e| err(e.to_string()))?;
        self.w.finish().map_err(|e| err(e.to_string()))?;
        Ok(CaptureStats {
            path: self.path.clone(),
            written: self.channels.iter().map(|c| c.written).sum(),
            lost: self.channels.iter().map(|c| c.tap.lost()).sum(),
        })
    }
}
