//! Time: the [`Clock`] abstraction passed into controller code, the [`Tick`] of one cycle, and
//! CLOCK_MONOTONIC helpers.
//!
//! A controller's cycle function receives a [`Tick`] (which is a [`Clock`]) and never reads a
//! global clock, so the same function runs under the real-time executor, the lockstep executor
//! and in unit tests (where a test builds the `Tick` by hand or uses [`ManualClock`]).

use std::cell::Cell;

/// The clock mode of a run (`--clock`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ClockMode {
    /// Absolute CLOCK_MONOTONIC deadlines at the process's own rate.
    Realtime,
    /// Simulated time driven by plant-sim's `sim/clock`.
    Lockstep,
}

impl From<ClockMode> for handarm_msgs::codes::ClockModeCode {
    fn from(m: ClockMode) -> Self {
        match m {
            ClockMode::Realtime => Self::Realtime,
            ClockMode::Lockstep => Self::Lockstep,
        }
    }
}

/// A source of time, ns, in the time base of the run (CLOCK_MONOTONIC or simulated time).
pub trait Clock {
    /// Now, ns.
    fn now_ns(&self) -> u64;
}

/// The system's CLOCK_MONOTONIC: one time base for every process of the machine.
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }
}

/// A clock that moves only when told (unit tests).
#[derive(Debug, Default)]
pub struct ManualClock {
    now: Cell<u64>,
}

impl ManualClock {
    /// A clock standing at `t_ns`.
    pub fn new(t_ns: u64) -> Self {
        Self {
            now: Cell::new(t_ns),
        }
    }
    /// Moves the clock to `t_ns`.
    pub fn set(&self, t_ns: u64) {
        self.now.set(t_ns);
    }
    /// Moves the clock forward by `dt_ns`.
    pub fn advance(&self, dt_ns: u64) {
        self.now.set(self.now.get() + dt_ns);
    }
}

impl Clock for ManualClock {
    fn now_ns(&self) -> u64 {
        self.now.get()
    }
}

/// One cycle of a process, as handed to its cycle function.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Cycle index of this process (real-time), or the global tick k (lockstep).
    pub k: u64,
    /// Time of this cycle, ns: the wake-up time (real-time) or t_k (lockstep). Outputs are
    /// stamped with it.
    pub t_ns: u64,
    /// The process's nominal period, ns (the dt a controller integrates with).
    pub dt_ns: u64,
    /// Which executor runs the cycle; it decides how inputs are picked
    /// ([`InputKind`](crate::InputKind)).
    pub mode: ClockMode,
}

impl Tick {
    /// The nominal period in seconds.
    pub fn dt_s(&self) -> f64 {
        self.dt_ns as f64 * 1e-9
    }
}

impl Clock for Tick {
    fn now_ns(&self) -> u64 {
        self.t_ns
    }
}

/// CLOCK_MONOTONIC now, ns.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid out-pointer; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (absolute, TIMER_ABSTIME: no drift).
/// Returns early with `false` when a signal interrupts the sleep.
pub fn sleep_until_ns(deadline_ns: u64) -> bool {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: `ts` is a valid timespec; the remainder pointer may be null with TIMER_ABSTIME.
    let rc = unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    };
    rc == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_advances_and_sleep_until_is_absolute() {
        let t0 = monotonic_ns();
        let deadline = t0 + 2_000_000;
        assert!(sleep_until_ns(deadline));
        let t1 = monotonic_ns();
        assert!(
            t1 >= deadline,
            "woke {} ns before the deadline",
            deadline - t1
        );
        // a deadline in the past returns at once
        let t2 = monotonic_ns();
        assert!(sleep_until_ns(t0));
        assert!(monotonic_ns() - t2 < 1_000_000);
    }

    #[test]
    fn manual_clock_and_tick_are_clocks() {
        let c = ManualClock::new(5);
        c.advance(10);
        assert_eq!(c.now_ns(), 15);
        c.set(3);
        assert_eq!(c.now_ns(), 3);
        let t = Tick {
            k: 2,
            t_ns: 40,
            dt_ns: 20,
            mode: ClockMode::Lockstep,
        };
        assert_eq!(t.now_ns(), 40);
        assert!((t.dt_s() - 20e-9).abs() < 1e-20);
    }
}
