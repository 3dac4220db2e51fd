//! tracing-subscriber set-up: filter from `RUST_LOG` (default `info`), text or JSON lines on
//! stderr. iceoryx2 logs through `tracing` too (workspace feature), so its messages land here.

use std::io::IsTerminal;

use crate::{LogFormat, RuntimeError};
use tracing_subscriber::EnvFilter;

/// Installs the global tracing subscriber. Call once, first thing in `main`.
pub fn init_tracing(format: LogFormat) -> Result<(), RuntimeError> {
    let filter = EnvFilter::try_from_default_env()
        .or_else(|_| EnvFilter::try_new("info"))
        .map_err(|e| RuntimeError::Logging {
            what: e.to_string(),
        })?;
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        // Colour codes only for a person at a terminal; the launcher's log files stay plain.
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr);
    let result = match format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().try_init(),
    };
    result.map_err(|e| RuntimeError::Logging {
        what: e.to_string(),
    })
}
