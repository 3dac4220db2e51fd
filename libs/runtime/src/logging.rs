//! tracing-subscriber set-up: filter from `RUST_LOG` (default `info`), text or JSON lines on
//! stderr. iceoryx2 logs through `tracing` too (workspace feature), so its messages land here.
//!
//! A log line never ends a process: when stderr is gone (the launcher was killed, or the
//! output was piped into a reader that quit) the write fails with `EPIPE` (Rust ignores
//! `SIGPIPE`), and [`QuietStderr`] drops the line instead of reporting it, so the control
//! loop goes on and the process still exits in order.

use std::io::{IsTerminal, Write};

use crate::{LogFormat, RuntimeError};
use tracing_subscriber::EnvFilter;

/// stderr for log lines, ignoring every write error (a closed pipe included).
#[derive(Debug, Clone, Copy, Default)]
pub struct QuietStderr;

impl Write for QuietStderr {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        // a failed write counts as done: the line is dropped, never retried or reported
        let _ = std::io::stderr().write_all(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        let _ = std::io::stderr().flush();
        Ok(())
    }
}

impl<'a> tracing_subscriber::fmt::MakeWriter<'a> for QuietStderr {
    type Writer = QuietStderr;

    fn make_writer(&'a self) -> Self::Writer {
        QuietStderr
    }
}

/// Writes `args` to stderr, ignoring errors: `eprintln!` for a process whose stderr may be
/// closed (`eprintln!` panics then).
pub fn eprint_quiet(args: std::fmt::Arguments<'_>) {
    let _ = std::io::stderr().write_fmt(args);
}

/// Writes `args` to stdout, ignoring errors: `print!` for a process whose stdout may be
/// closed (`print!` panics then).
pub fn print_quiet(args: std::fmt::Arguments<'_>) {
    let mut out = std::io::stdout().lock();
    let _ = out.write_fmt(args);
    let _ = out.flush();
}

/// `eprintln!` that never panics: a line to stderr through [`eprint_quiet`], dropped when
/// stderr is closed.
#[macro_export]
macro_rules! eprintln_quiet {
    ($($arg:tt)*) => {
        $crate::eprint_quiet(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// `println!` that never panics: a line to stdout through [`print_quiet`], dropped when
/// stdout is closed.
#[macro_export]
macro_rules! println_quiet {
    ($($arg:tt)*) => {
        $crate::print_quiet(format_args!("{}\n", format_args!($($arg)*)))
    };
}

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
        // a failed write must not be reported on stderr either (that report panics)
        .log_internal_errors(false)
        .with_writer(QuietStderr);
    let result = match format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().try_init(),
    };
    result.map_err(|e| RuntimeError::Logging {
        what: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writing_to_a_closed_stderr_neither_fails_nor_panics() {
        // stderr of this test process becomes a pipe whose reader is gone
        let mut fds = [0; 2];
        // SAFETY: pipe/dup/dup2/close on descriptors this test owns; stderr is restored.
        unsafe {
            assert_eq!(libc::pipe(fds.as_mut_ptr()), 0);
            libc::close(fds[0]);
            let saved = libc::dup(2);
            libc::dup2(fds[1], 2);
            libc::close(fds[1]);
            let wrote = QuietStderr.write(b"a line nobody reads\n");
            eprint_quiet(format_args!("nor this one\n"));
            libc::dup2(saved, 2);
            libc::close(saved);
            assert_eq!(wrote.unwrap(), 20);
        }
    }

    #[test]
    fn a_log_line_on_a_closed_stderr_is_dropped_and_the_process_goes_on() {
        // the launcher is gone: stderr is a pipe without a reader (each test is a process)
        init_tracing(LogFormat::Text).unwrap();
        let mut fds = [0; 2];
        // SAFETY: pipe/dup/dup2/close on descriptors this test owns; stderr is restored.
        let saved = unsafe {
            assert_eq!(libc::pipe(fds.as_mut_ptr()), 0);
            libc::close(fds[0]);
            let saved = libc::dup(2);
            libc::dup2(fds[1], 2);
            libc::close(fds[1]);
            saved
        };
        for i in 0..3 {
            tracing::info!(i, "a line nobody reads");
            tracing::error!(i, "nor this one");
        }
        // SAFETY: as above.
        unsafe {
            libc::dup2(saved, 2);
            libc::close(saved);
        }
    }
}
