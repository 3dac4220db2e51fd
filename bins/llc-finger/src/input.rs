//! An [`Input`] with a start-up grace longer than its freshness bound.
//!
//! The runtime's [`Input`] tolerates a missing input for one freshness bound after its first
//! read. At start the producers may come up later than that (plant-sim a few hundred ms
//! after the controllers in real time), so until the first sample arrives this wrapper only
//! looks at the subscriber, and trips [`SafeReason::MissingInput`] once `grace_ns` have
//! passed since its first read. From the first sample on, the runtime's checks apply
//! unchanged (freshness, NaN/Inf, range).

use handarm_msgs::Stamped;
use handarm_msgs::codes::SafeReason;
use handarm_runtime::{Finite, Health, Input, RuntimeError, Tick};
use iceoryx2::prelude::ZeroCopySend;
use std::fmt::Debug;

/// A guarded input with a start-up grace.
pub struct StartupInput<T: Debug + ZeroCopySend + 'static> {
    input: Input<T>,
    index: u32,
    grace_ns: u64,
    started_ns: Option<u64>,
    arrived: bool,
}

impl<T: Debug + ZeroCopySend + 'static> Debug for StartupInput<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StartupInput")
            .field("input", &self.input)
            .field("grace_ns", &self.grace_ns)
            .field("arrived", &self.arrived)
            .finish()
    }
}

impl<T: Debug + ZeroCopySend + Stamped + Finite + Copy + 'static> StartupInput<T> {
    /// Wraps `input` (input number `index` of the process, as given to [`Input::new`]) with
    /// a start-up grace of `grace_ns` of the run's clock.
    pub fn new(input: Input<T>, index: u32, grace_ns: u64) -> Self {
        Self {
            input,
            index,
            grace_ns,
            started_ns: None,
            arrived: false,
        }
    }

    /// The sample for `tick`, copied: `None` while none has arrived (SAFE latched once the
    /// grace is over) or when the runtime's checks fail (SAFE latched).
    pub fn read(&mut self, tick: &Tick, health: &mut Health) -> Result<Option<T>, RuntimeError> {
        if !self.arrived {
            let start = *self.started_ns.get_or_insert(tick.t_ns);
            if self.input.subscriber().read(tick)?.is_none() {
                if tick.t_ns.saturating_sub(start) > self.grace_ns {
                    health.trip(SafeReason::MissingInput, self.index);
                }
                return Ok(None);
            }
            self.arrived = true;
        }
        Ok(self.input.read(tick, health)?.copied())
    }

    /// Whether a first sample has arrived.
    pub fn arrived(&self) -> bool {
        self.arrived
    }
}
