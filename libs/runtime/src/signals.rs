//! Orderly stop on SIGINT/SIGTERM (signal-hook): the handlers only set a flag that the
//! executors check every cycle.

use crate::RuntimeError;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Set when SIGINT or SIGTERM arrived (or [`StopFlag::request`] was called).
#[derive(Debug, Clone, Default)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    /// A flag that only [`request`](Self::request) sets (tests, embedding).
    pub fn new() -> Self {
        Self::default()
    }

    /// A flag set by SIGINT and SIGTERM.
    pub fn from_signals() -> Result<Self, RuntimeError> {
        let flag = Self::new();
        for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(signal, Arc::clone(&flag.0))
                .map_err(|source| RuntimeError::Signal { signal, source })?;
        }
        Ok(flag)
    }

    /// Whether a stop was requested.
    pub fn is_set(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    /// Requests a stop.
    pub fn request(&self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sigterm_sets_the_flag() {
        let f = StopFlag::from_signals().unwrap();
        assert!(!f.is_set());
        // SAFETY: raising a signal whose handler only stores to an atomic.
        unsafe { libc::raise(libc::SIGTERM) };
        assert!(f.is_set());
        let g = StopFlag::new();
        g.clone().request();
        assert!(g.is_set());
    }
}
