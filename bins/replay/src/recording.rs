//! Reading a recording: its data channels (one per catalog topic, CDR with a `type`
//! metadata entry, docs/DESIGN.md "The run recording"), the selected topics' samples decoded
//! into payloads and put in time order, and what the replay needs of the file's metadata.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use handarm_msgs::catalog::{AnyMsg, MsgType, TOPICS};
use handarm_msgs::ros2;
use handarm_msgs::{SimClock, paths};

use crate::ReplayError;

/// The first bytes of every MCAP file.
const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// A recorded data channel the replay publishes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Channel {
    /// MCAP topic, `/arm/joint_state`
    pub topic: String,
    /// the path without the domain, `arm/joint_state`
    pub path: String,
    /// payload type
    pub msg: MsgType,
    /// samples of it in the recording
    pub count: u64,
}

/// One recorded sample, its header as recorded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// index into [`Recording::channels`]
    pub ch: usize,
    /// the header's stamp, ns of the recorded run's clock
    pub stamp_ns: u64,
    /// the payload
    pub msg: AnyMsg,
}

/// What a replay takes from a recording.
#[derive(Debug, Clone)]
pub struct Recording {
    /// the file
    pub path: PathBuf,
    /// whether it is a lockstep recording (metadata `run.clock`): its stamps are then t_k
    /// of a clock that started at 0
    pub lockstep: bool,
    /// metadata `run.log_time_offset_ns` (0 if absent)
    pub log_offset_ns: u64,
    /// the tick length of its `/sim/clock`, if it has one
    pub tick_ns: Option<u64>,
    /// every data topic of the file, sorted
    pub data_topics: Vec<String>,
    /// the selected channels
    pub channels: Vec<Channel>,
    /// their samples by stamp, in recorded order within one stamp
    pub samples: Vec<Sample>,
}

/// A data channel of the file: CDR, with the payload's versioned type name in its `type`
/// metadata (the JSON view channels `/tf`, `/scene`, `/robot_description` are none).
struct DataChannel {
    topic: String,
    type_name: String,
}

/// Whether `topic` is replayed when `--topics` is not given: every data topic but the
/// processes' own status and the clock master's `/sim/clock`.
pub fn replayed_by_default(topic: &str) -> bool {
    let status = paths::STATUS.trim_end_matches("{name}");
    !(topic.trim_start_matches('/').starts_with(status)
        || topic.trim_start_matches('/') == paths::SIM_CLOCK)
}

/// `/path` for a `--topics` value given with or without its leading slash.
fn normalize(topic: &str) -> String {
    format!("/{}", topic.trim_start_matches('/'))
}

/// The type the catalog has for `topic` (`/finger/2/tip_ref`), if it is a catalog topic.
fn catalog_type(topic: &str) -> Option<MsgType> {
    let path = topic.trim_start_matches('/');
    let name = path.rsplit('/').next().unwrap_or(path);
    TOPICS
        .iter()
        .find(|t| t.paths(&[name]).iter().any(|p| p == path))
        .map(|t| t.msg)
}

fn damaged(path: &Path) -> impl Fn(mcap::McapError) -> ReplayError + '_ {
    move |e| ReplayError::Damaged {
        path: path.to_owned(),
        what: e.to_string(),
    }
}

/// What the file is, for an error saying it is no MCAP.
fn describe_foreign(bytes: &[u8]) -> String {
    if bytes.is_empty() {
        "the file is empty".into()
    } else if std::str::from_utf8(&bytes[..bytes.len().min(512)]).is_ok() {
        "it looks like a text file (no MCAP magic at its start)".into()
    } else {
        "no MCAP magic at its start".into()
    }
}

impl Recording {
    /// Reads `path` and decodes the samples of `topics` (all of [`replayed_by_default`] when
    /// empty). Fails naming the file and what is wrong: unreadable, no MCAP, damaged, a
    /// topic it has no data channel of, a payload type this build does not know, a message
    /// that is not CDR of its type.
    pub fn load(path: &Path, topics: &[String]) -> Result<Self, ReplayError> {
        let bytes = std::fs::read(path).map_err(|source| ReplayError::Read {
            path: path.to_owned(),
            source,
        })?;
        if !bytes.starts_with(MAGIC) {
            return Err(ReplayError::NotMcap {
                path: path.to_owned(),
                what: describe_foreign(&bytes),
            });
        }
        let summary = mcap::Summary::read(&bytes)
            .map_err(damaged(path))?
            .ok_or_else(|| ReplayError::Damaged {
                path: path.to_owned(),
                what: "no summary section (the recorder did not finish the file)".into(),
            })?;
        let mut metadata: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
        for idx in &summary.metadata_indexes {
            let m = mcap::read::metadata(&bytes, idx).map_err(damaged(path))?;
            metadata.insert(m.name, m.metadata);
        }
        let run = metadata.get("run");
        let lockstep = run
            .and_then(|r| r.get("clock"))
            .is_some_and(|c| c == "lockstep");
        let log_offset_ns = run
            .and_then(|r| r.get("log_time_offset_ns"))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0);

        let mut data: BTreeMap<u16, DataChannel> = BTreeMap::new();
        for (id, c) in &summary.channels {
            if c.message_encoding != ros2::MESSAGE_ENCODING {
                continue;
            }
            if let Some(t) = c.metadata.get("type") {
                data.insert(
                    *id,
                    DataChannel {
                        topic: c.topic.clone(),
                        type_name: t.clone(),
                    },
                );
            }
        }
        let mut data_topics: Vec<String> = data.values().map(|c| c.topic.clone()).collect();
        data_topics.sort();
        data_topics.dedup();

        // the selection, checked against the file before anything is decoded
        let explicit = !topics.is_empty();
        let wanted: Vec<String> = if explicit {
            let mut w: Vec<String> = topics.iter().map(|t| normalize(t)).collect();
            w.dedup();
            for t in &w {
                if !data_topics.contains(t) {
                    return Err(ReplayError::UnknownTopic {
                        path: path.to_owned(),
                        topic: t.clone(),
                        known: data_topics.join(", "),
                    });
                }
            }
            w
        } else {
            data_topics
                .iter()
                .filter(|t| replayed_by_default(t))
                .cloned()
                .collect()
        };
        let mut channels = Vec::new();
        let mut by_id: BTreeMap<u16, usize> = BTreeMap::new();
        let mut clock_id = None;
        for (id, c) in &data {
            if c.topic == format!("/{}", paths::SIM_CLOCK) {
                clock_id = Some(*id);
            }
            if !wanted.contains(&c.topic) {
                continue;
            }
            let Some(msg) = MsgType::ALL
                .iter()
                .copied()
                .find(|m| m.type_name() == c.type_name)
            else {
                let known = catalog_type(&c.topic)
                    .map_or_else(|| "no such topic".to_owned(), |m| m.type_name().to_owned());
                if explicit {
                    return Err(ReplayError::UnknownType {
                        path: path.to_owned(),
                        topic: c.topic.clone(),
                        type_name: c.type_name.clone(),
                        known,
                    });
                }
                tracing::warn!(topic = %c.topic, type_name = %c.type_name, %known,
                    "left out: a payload type this build does not know");
                continue;
            };
            by_id.insert(*id, channels.len());
            channels.push(Channel {
                topic: c.topic.clone(),
                path: c.topic.trim_start_matches('/').to_owned(),
                msg,
                count: 0,
            });
        }

        let mut samples = Vec::new();
        let mut tick_ns = None;
        for m in mcap::MessageStream::new(&bytes).map_err(damaged(path))? {
            let m = m.map_err(damaged(path))?;
            let id = m.channel.id;
            if tick_ns.is_none() && Some(id) == clock_id {
                let c: SimClock = ros2::decode(&m.data, MsgType::SimClock).map_err(|source| {
                    ReplayError::BadMessage {
                        path: path.to_owned(),
                        topic: m.channel.topic.clone(),
                        index: 0,
                        source,
                    }
                })?;
                tick_ns = (c.dt_ns > 0).then_some(c.dt_ns);
            }
            let Some(&ch) = by_id.get(&id) else { continue };
            let c = &mut channels[ch];
            let msg = c
                .msg
                .decode_cdr(&m.data)
                .map_err(|source| ReplayError::BadMessage {
                    path: path.to_owned(),
                    topic: c.topic.clone(),
                    index: c.count,
                    source,
                })?;
            c.count += 1;
            samples.push(Sample {
                ch,
                stamp_ns: msg.header().stamp_ns,
                msg,
            });
        }
        if samples.is_empty() {
            return Err(ReplayError::NothingToReplay {
                path: path.to_owned(),
                topics: wanted.join(", "),
            });
        }
        // by stamp; a stable sort keeps the recorded order (each topic's sequence) within one
        samples.sort_by_key(|s| s.stamp_ns);
        Ok(Self {
            path: path.to_owned(),
            lockstep,
            log_offset_ns,
            tick_ns,
            data_topics,
            channels,
            samples,
        })
    }

    /// The stamp the replay's timeline starts from: 0 for a lockstep recording (its stamps
    /// are t_k from tick 0, kept as they are), else the first selected sample's.
    pub fn base_ns(&self) -> u64 {
        if self.lockstep {
            0
        } else {
            self.samples.first().map_or(0, |s| s.stamp_ns)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_and_the_clock_are_left_out_by_default_and_topics_need_no_leading_slash() {
        assert!(replayed_by_default("/arm/joint_state"));
        assert!(replayed_by_default("/finger/2/tip_ref"));
        assert!(!replayed_by_default("/status/llc-arm"));
        assert!(!replayed_by_default("/sim/clock"));
        assert_eq!(normalize("arm/palm_goal"), "/arm/palm_goal");
        assert_eq!(normalize("/arm/palm_goal"), "/arm/palm_goal");
        assert_eq!(
            catalog_type("/finger/3/joint_state"),
            Some(MsgType::FingerJointState)
        );
        assert_eq!(
            catalog_type("/status/llc-arm"),
            Some(MsgType::ProcessStatus)
        );
        assert_eq!(catalog_type("/arm/nothing"), None);
    }
}
