//! What crosses the wire: a data frame per sample, and the bridges' control frames.
//!
//! A data frame (on the topic's key `handarm/<domain>/<path>`):
//!
//! ```text
//! magic "hdmb"  wire version u8 (= WIRE_VERSION)
//! frame number u64 LE   per key, from 0, counted by the sending bridge: gaps = frames lost
//! send time ns u64 LE   the sending bridge's CLOCK_MONOTONIC when it sent the frame
//! age ns u64 LE         send time - stamp, on the sender's clock
//! type name length u8, the payload's versioned type name (`handarm.ArmJointState.v1`)
//! the payload's CDR bytes (`handarm_msgs::ros2::encode`, as the recording stores them)
//! ```
//!
//! A control frame (on the sending bridge's control key `handarm/<domain>/@bridge/<name>`,
//! [`crate::topics::control_key`]):
//!
//! ```text
//! magic "hdmc"  wire version u8 (= WIRE_VERSION)  kind u8
//! kind 1 ping: t0 u64 LE                          the pinger's send time
//! kind 2 pong: t0, t1, t2 u64 LE, has-estimate u8, offset i64 LE, bound u64 LE, then
//!              the pinger's name (length u8, bytes): t0 as the ping carried it, t1 the
//!              ping's arrival and t2 the reply's send time on the answering bridge's
//!              clock; the answering bridge's own offset estimate (the pinger's clock minus
//!              its own) and its bound, if it has one (else has-estimate 0 and zeros)
//! kind 3 bye:  nothing more                        the bridge is leaving (SIGTERM/SIGINT)
//! ```
//!
//! CDR rather than the `#[repr(C)]` bytes: it needs no `unsafe` to turn bytes from another
//! machine back into a payload, does not depend on both hosts laying the struct out alike
//! (endianness, alignment), and is the encoding the recording already uses and tests. The
//! versioned type name is checked on arrival, so a peer built with another message version is
//! refused by name, as iceoryx2 refuses it between local processes; a peer of another wire
//! version is refused by its first frame of either kind.

/// The first bytes of every data frame.
pub const MAGIC: &[u8; 4] = b"hdmb";
/// The first bytes of every control frame.
pub const CONTROL_MAGIC: &[u8; 4] = b"hdmc";
/// The frame layouts' version; a frame of another version is refused. 2: the send time in
/// data frames, and the control frames.
pub const WIRE_VERSION: u8 = 2;

/// One decoded data frame, borrowing the received bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    /// the sending bridge's frame number of this key, from 0
    pub number: u64,
    /// the sending bridge's CLOCK_MONOTONIC when it sent the frame, ns
    pub send_ns: u64,
    /// the sample's age on the sender's clock when it was sent, ns
    pub age_ns: u64,
    /// the payload's versioned type name
    pub type_name: &'a str,
    /// the payload's CDR bytes
    pub cdr: &'a [u8],
}

const FIXED: usize = MAGIC.len() + 1 + 8 + 8 + 8 + 1;

/// Writes the frame of one sample into `out` (cleared first).
pub fn encode(
    number: u64,
    send_ns: u64,
    age_ns: u64,
    type_name: &str,
    cdr: &[u8],
    out: &mut Vec<u8>,
) {
    debug_assert!(type_name.len() <= u8::MAX as usize);
    out.clear();
    out.reserve(FIXED + type_name.len() + cdr.len());
    out.extend_from_slice(MAGIC);
    out.push(WIRE_VERSION);
    out.extend_from_slice(&number.to_le_bytes());
    out.extend_from_slice(&send_ns.to_le_bytes());
    out.extend_from_slice(&age_ns.to_le_bytes());
    out.push(type_name.len() as u8);
    out.extend_from_slice(type_name.as_bytes());
    out.extend_from_slice(cdr);
}

fn u64_at(bytes: &[u8], i: usize) -> u64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(&bytes[i..i + 8]);
    u64::from_le_bytes(b)
}

/// Checks the magic and the version of a frame at least `fixed` bytes long.
fn head(bytes: &[u8], magic: &[u8; 4], fixed: usize) -> Result<(), String> {
    if bytes.len() < 5 || &bytes[..4] != magic {
        let start = &bytes[..bytes.len().min(4)];
        return Err(format!("starts with {start:?}, not {magic:?}"));
    }
    if bytes[4] != WIRE_VERSION {
        return Err(format!(
            "wire version {}, this build reads {WIRE_VERSION}: both hosts must run bridges of \
             the same wire version",
            bytes[4]
        ));
    }
    if bytes.len() < fixed {
        return Err(format!(
            "{} bytes, shorter than the frame's {fixed}-byte head",
            bytes.len()
        ));
    }
    Ok(())
}

/// Reads a length-prefixed UTF-8 string at the start of `rest`; returns it and what follows.
fn string<'a>(rest: &'a [u8], what: &str) -> Result<(&'a str, usize), String> {
    let Some(&len) = rest.first() else {
        return Err(format!("no {what} length"));
    };
    let len = len as usize;
    if rest.len() - 1 < len {
        return Err(format!(
            "{what} of {len} bytes announced, {} bytes left",
            rest.len() - 1
        ));
    }
    let s = std::str::from_utf8(&rest[1..1 + len]).map_err(|e| format!("{what} not UTF-8: {e}"))?;
    Ok((s, 1 + len))
}

/// Reads a data frame; the error says what is wrong with the bytes.
pub fn decode(bytes: &[u8]) -> Result<Frame<'_>, String> {
    head(bytes, MAGIC, FIXED)?;
    let number = u64_at(bytes, 5);
    let send_ns = u64_at(bytes, 13);
    let age_ns = u64_at(bytes, 21);
    let rest = &bytes[FIXED - 1..];
    let (type_name, used) = string(rest, "type name")?;
    Ok(Frame {
        number,
        send_ns,
        age_ns,
        type_name,
        cdr: &rest[used..],
    })
}

/// A control frame between the two bridges.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Control {
    /// A heartbeat, carrying the sender's CLOCK_MONOTONIC at send, ns.
    Ping {
        /// the pinger's send time
        t0: u64,
    },
    /// The answer to a ping of the bridge `to`.
    Pong {
        /// the ping's send time, on the pinger's clock
        t0: u64,
        /// the ping's arrival, on the answering bridge's clock
        t1: u64,
        /// the reply's send time, on the answering bridge's clock
        t2: u64,
        /// the answering bridge's own estimate of the pinger's clock minus its own, and its
        /// bound, ns (from its own heartbeats only)
        estimate: Option<(i64, u64)>,
        /// the pinger's `--name`
        to: String,
    },
    /// The sender is leaving the run (it was stopped by SIGTERM/SIGINT).
    Bye,
}

const CONTROL_FIXED: usize = CONTROL_MAGIC.len() + 2;

impl Control {
    /// Writes the frame into `out` (cleared first).
    pub fn encode(&self, out: &mut Vec<u8>) {
        out.clear();
        out.extend_from_slice(CONTROL_MAGIC);
        out.push(WIRE_VERSION);
        match self {
            Control::Ping { t0 } => {
                out.push(1);
                out.extend_from_slice(&t0.to_le_bytes());
            }
            Control::Pong {
                t0,
                t1,
                t2,
                estimate,
                to,
            } => {
                debug_assert!(to.len() <= u8::MAX as usize);
                out.push(2);
                for t in [t0, t1, t2] {
                    out.extend_from_slice(&t.to_le_bytes());
                }
                let (has, (offset, bound)) = match estimate {
                    Some(e) => (1, *e),
                    None => (0, (0, 0)),
                };
                out.push(has);
                out.extend_from_slice(&offset.to_le_bytes());
                out.extend_from_slice(&bound.to_le_bytes());
                out.push(to.len() as u8);
                out.extend_from_slice(to.as_bytes());
            }
            Control::Bye => out.push(3),
        }
    }

    /// Reads a control frame; the error says what is wrong with the bytes.
    pub fn decode(bytes: &[u8]) -> Result<Control, String> {
        head(bytes, CONTROL_MAGIC, CONTROL_FIXED)?;
        let body = &bytes[CONTROL_FIXED..];
        let need = |n: usize, kind: &str| {
            if body.len() < n {
                Err(format!(
                    "a {kind} of {} bytes, shorter than {n}",
                    body.len()
                ))
            } else {
                Ok(())
            }
        };
        match bytes[5] {
            1 => {
                need(8, "ping")?;
                Ok(Control::Ping {
                    t0: u64_at(body, 0),
                })
            }
            2 => {
                need(41, "pong")?;
                let estimate = match body[24] {
                    0 => None,
                    1 => Some((u64_at(body, 25) as i64, u64_at(body, 33))),
                    f => return Err(format!("a pong's has-estimate {f}, not 0 or 1")),
                };
                let (to, _) = string(&body[41..], "pong's name")?;
                Ok(Control::Pong {
                    t0: u64_at(body, 0),
                    t1: u64_at(body, 8),
                    t2: u64_at(body, 16),
                    estimate,
                    to: to.to_owned(),
                })
            }
            3 => Ok(Control::Bye),
            k => Err(format!("control kind {k}, not 1 ping, 2 pong or 3 bye")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_reads_back_as_written() {
        let mut buf = Vec::new();
        encode(
            7,
            99,
            1_234_567,
            "handarm.ArmJointState.v1",
            &[1, 2, 3],
            &mut buf,
        );
        let f = decode(&buf).unwrap();
        assert_eq!(
            f,
            Frame {
                number: 7,
                send_ns: 99,
                age_ns: 1_234_567,
                type_name: "handarm.ArmJointState.v1",
                cdr: &[1, 2, 3],
            }
        );
        // a buffer is reused: the next frame replaces the last
        encode(8, 0, 0, "handarm.EStop.v1", &[], &mut buf);
        assert_eq!(decode(&buf).unwrap().type_name, "handarm.EStop.v1");
        assert_eq!(decode(&buf).unwrap().cdr, &[] as &[u8]);
    }

    #[test]
    fn bytes_that_are_no_frame_are_refused_saying_why() {
        let mut buf = Vec::new();
        encode(0, 0, 0, "handarm.EStop.v1", &[9], &mut buf);
        assert!(decode(&buf[..10]).unwrap_err().contains("shorter"));
        let mut other = buf.clone();
        other[0] = b'x';
        assert!(decode(&other).unwrap_err().contains("not"));
        let mut version = buf.clone();
        version[4] = WIRE_VERSION - 1;
        let e = decode(&version).unwrap_err();
        assert!(
            e.contains(&format!("wire version 1, this build reads {WIRE_VERSION}")),
            "{e}"
        );
        let cut = &buf[..FIXED + 3];
        assert!(decode(cut).unwrap_err().contains("type name of 16 bytes"));
        // a control frame is no data frame, and the other way round
        let mut c = Vec::new();
        Control::Bye.encode(&mut c);
        assert!(decode(&c).unwrap_err().contains("not"));
        assert!(Control::decode(&buf).unwrap_err().contains("not"));
    }

    #[test]
    fn control_frames_read_back_as_written_and_bad_ones_are_refused() {
        let mut buf = Vec::new();
        for c in [
            Control::Ping { t0: 5 },
            Control::Pong {
                t0: 1,
                t1: u64::MAX,
                t2: 3,
                estimate: None,
                to: "bridge-a".into(),
            },
            Control::Pong {
                t0: 1,
                t1: 2,
                t2: 3,
                estimate: Some((-1_000_000_000_000, 40_000)),
                to: "b".into(),
            },
            Control::Bye,
        ] {
            c.encode(&mut buf);
            assert_eq!(Control::decode(&buf).unwrap(), c);
        }
        Control::Ping { t0: 5 }.encode(&mut buf);
        assert!(
            Control::decode(&buf[..buf.len() - 1])
                .unwrap_err()
                .contains("a ping of 7 bytes")
        );
        buf[5] = 9;
        assert!(
            Control::decode(&buf)
                .unwrap_err()
                .contains("control kind 9")
        );
        buf[4] = 1;
        assert!(
            Control::decode(&buf)
                .unwrap_err()
                .contains("wire version 1")
        );
    }
}
