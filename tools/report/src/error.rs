//! The one error type of the crate, with the exit code each kind maps to.

use std::path::PathBuf;

/// What went wrong reading a recording or writing its report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The recording could not be read at all (missing, permissions, a folder).
    #[error("cannot read {}", path.display())]
    Unreadable {
        /// The recording given.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic: a PNG, a text file, ...
    #[error("{} is not an MCAP file ({what})", path.display())]
    NotMcap {
        /// The recording given.
        path: PathBuf,
        /// What the file looks like instead.
        what: String,
    },
    /// The file starts like an MCAP file but is cut short or damaged.
    #[error("{} is truncated or damaged: {what}", path.display())]
    Truncated {
        /// The recording given.
        path: PathBuf,
        /// Where and how it ends.
        what: String,
    },
    /// A CRC-32 the file carries does not match the bytes it covers: the file was damaged
    /// after it was written.
    #[error(
        "{}: CRC mismatch in the {record} at byte {offset} ({covers}): the file says \
         {expected:#010x}, the bytes give {computed:#010x}",
        path.display()
    )]
    CrcMismatch {
        /// The recording given.
        path: PathBuf,
        /// The record whose CRC failed: `chunk`, `attachment <name>`, the data or summary
        /// section.
        record: String,
        /// Byte offset in the file of the record that holds the CRC (chunk, attachment,
        /// DataEnd, Footer).
        offset: u64,
        /// What the CRC is computed over.
        covers: String,
        /// The CRC stored in the file.
        expected: u32,
        /// The CRC of the bytes as they are.
        computed: u32,
    },
    /// A record whose CRC cannot even be computed: a chunk that does not decompress, or a
    /// record too short for its own fields.
    #[error("{}: the {record} at byte {offset} is damaged: {what}", path.display())]
    DamagedRecord {
        /// The recording given.
        path: PathBuf,
        /// The record: `chunk`, `attachment`, `DataEnd record`, `Footer`.
        record: String,
        /// Byte offset of the record in the file.
        offset: u64,
        /// What is wrong with it.
        what: String,
    },
    /// A valid MCAP file that is not a handarm run (none of our channels).
    #[error("{} is not a handarm recording: {what}", path.display())]
    Foreign {
        /// The recording given.
        path: PathBuf,
        /// Which channels are missing, which were found.
        what: String,
    },
    /// A message of one of our channels does not decode as its type.
    #[error("{}: message {sequence} on {topic} does not decode: {what}", path.display())]
    BadMessage {
        /// The recording given.
        path: PathBuf,
        /// The channel topic.
        topic: String,
        /// The message's MCAP sequence number.
        sequence: u32,
        /// The decoder's complaint.
        what: String,
    },
    /// Writing an output file or folder failed.
    #[error("cannot write {}", path.display())]
    Write {
        /// The file or folder.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The plotting library failed drawing one plot.
    #[error("drawing {}: {what}", path.display())]
    Plot {
        /// The plot file.
        path: PathBuf,
        /// The backend's error.
        what: String,
    },
}

impl ReportError {
    /// The process exit code: 2 for a recording that cannot be used (unreadable, not MCAP,
    /// truncated, damaged, foreign, undecodable), 1 for a failure writing the report.
    pub fn exit_code(&self) -> u8 {
        match self {
            ReportError::Unreadable { .. }
            | ReportError::NotMcap { .. }
            | ReportError::Truncated { .. }
            | ReportError::CrcMismatch { .. }
            | ReportError::DamagedRecord { .. }
            | ReportError::Foreign { .. }
            | ReportError::BadMessage { .. } => 2,
            ReportError::Write { .. } | ReportError::Plot { .. } => 1,
        }
    }
}
