//! A bridge frame: what one sample looks like on the wire.
//!
//! ```text
//! magic "hdmb"  wire version u8 (= WIRE_VERSION)
//! frame number u64 LE   per key, from 0, counted by the sending bridge: gaps = frames lost
//! age ns u64 LE         now - stamp on the sender's clock when it sent the frame
//! type name length u8, the payload's versioned type name (`handarm.ArmJointState.v1`)
//! the payload's CDR bytes (`handarm_msgs::ros2::encode`, as the recording stores them)
//! ```
//!
//! CDR rather than the `#[repr(C)]` bytes: it needs no `unsafe` to turn bytes from another
//! machine back into a payload, does not depend on both hosts laying the struct out alike
//! (endianness, alignment), and is the encoding the recording already uses and tests. The
//! versioned type name is checked on arrival, so a peer built with another message version is
//! refused by name, as iceoryx2 refuses it between local processes.

/// The first bytes of every frame.
pub const MAGIC: &[u8; 4] = b"hdmb";
/// The frame layout's version; a frame of another version is refused.
pub const WIRE_VERSION: u8 = 1;

/// One decoded frame, borrowing the received bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    /// the sending bridge's frame number of this key, from 0
    pub number: u64,
    /// the sample's age on the sender's clock when it was sent, ns
    pub age_ns: u64,
    /// the payload's versioned type name
    pub type_name: &'a str,
    /// the payload's CDR bytes
    pub cdr: &'a [u8],
}

const FIXED: usize = MAGIC.len() + 1 + 8 + 8 + 1;

/// Writes the frame of one sample into `out` (cleared first).
pub fn encode(number: u64, age_ns: u64, type_name: &str, cdr: &[u8], out: &mut Vec<u8>) {
    debug_assert!(type_name.len() <= u8::MAX as usize);
    out.clear();
    out.reserve(FIXED + type_name.len() + cdr.len());
    out.extend_from_slice(MAGIC);
    out.push(WIRE_VERSION);
    out.extend_from_slice(&number.to_le_bytes());
    out.extend_from_slice(&age_ns.to_le_bytes());
    out.push(type_name.len() as u8);
    out.extend_from_slice(type_name.as_bytes());
    out.extend_from_slice(cdr);
}

/// Reads a frame; the error says what is wrong with the bytes.
pub fn decode(bytes: &[u8]) -> Result<Frame<'_>, String> {
    if bytes.len() < FIXED {
        return Err(format!(
            "{} bytes, shorter than a frame's {FIXED}-byte head",
            bytes.len()
        ));
    }
    if &bytes[..4] != MAGIC {
        return Err(format!("starts with {:?}, not {MAGIC:?}", &bytes[..4]));
    }
    if bytes[4] != WIRE_VERSION {
        return Err(format!(
            "wire version {}, this build reads {WIRE_VERSION}",
            bytes[4]
        ));
    }
    let u64_at = |i: usize| {
        let mut b = [0u8; 8];
        b.copy_from_slice(&bytes[i..i + 8]);
        u64::from_le_bytes(b)
    };
    let number = u64_at(5);
    let age_ns = u64_at(13);
    let len = bytes[21] as usize;
    let rest = &bytes[FIXED..];
    if rest.len() < len {
        return Err(format!(
            "type name of {len} bytes announced, {} bytes left",
            rest.len()
        ));
    }
    let type_name =
        std::str::from_utf8(&rest[..len]).map_err(|e| format!("type name not UTF-8: {e}"))?;
    Ok(Frame {
        number,
        age_ns,
        type_name,
        cdr: &rest[len..],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_reads_back_as_written() {
        let mut buf = Vec::new();
        encode(
            7,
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
                age_ns: 1_234_567,
                type_name: "handarm.ArmJointState.v1",
                cdr: &[1, 2, 3],
            }
        );
        // a buffer is reused: the next frame replaces the last
        encode(8, 0, "handarm.EStop.v1", &[], &mut buf);
        assert_eq!(decode(&buf).unwrap().type_name, "handarm.EStop.v1");
        assert_eq!(decode(&buf).unwrap().cdr, &[] as &[u8]);
    }

    #[test]
    fn bytes_that_are_no_frame_are_refused_saying_why() {
        let mut buf = Vec::new();
        encode(0, 0, "handarm.EStop.v1", &[9], &mut buf);
        assert!(decode(&buf[..10]).unwrap_err().contains("shorter"));
        let mut other = buf.clone();
        other[0] = b'x';
        assert!(decode(&other).unwrap_err().contains("not"));
        let mut version = buf.clone();
        version[4] = WIRE_VERSION + 1;
        assert!(decode(&version).unwrap_err().contains("wire version"));
        let cut = &buf[..FIXED + 3];
        assert!(decode(cut).unwrap_err().contains("type name of 16 bytes"));
    }
}
