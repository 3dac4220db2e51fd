//! The safety contract of docs/DESIGN.md: input freshness watchdogs and sample validation that
//! latch SAFE, and the health record reported on `status/<process>`.

use crate::ports::Subscriber;
use crate::{RuntimeError, Tick};
use handarm_msgs::codes::SafeReason;
use handarm_msgs::*;
use iceoryx2::prelude::ZeroCopySend;
use std::fmt::Debug;

/// Payloads whose floating-point fields can be checked for NaN and infinity.
pub trait Finite {
    /// Whether every floating-point field is finite.
    fn is_finite(&self) -> bool;
}

fn all_finite<const N: usize>(a: &[f64; N]) -> bool {
    a.iter().all(|x| x.is_finite())
}

impl Finite for Pose {
    fn is_finite(&self) -> bool {
        all_finite(&self.position) && all_finite(&self.orientation)
    }
}

impl Finite for Twist {
    fn is_finite(&self) -> bool {
        all_finite(&self.linear) && all_finite(&self.angular)
    }
}

macro_rules! finite {
    ($t:ty => arrays [$($a:ident),*] nested [$($n:ident),*]) => {
        impl Finite for $t {
            fn is_finite(&self) -> bool {
                true $(&& all_finite(&self.$a))* $(&& self.$n.is_finite())*
            }
        }
    };
}

finite!(ArmJointState => arrays [q, q_dot] nested []);
finite!(ArmJointVelRef => arrays [q_dot_ref] nested []);
finite!(PalmGoal => arrays [] nested [pose, twist]);
finite!(PalmState => arrays [] nested [pose, twist]);
finite!(FingertipRef => arrays [position, velocity, normal] nested [normal_force]);
finite!(FingertipState => arrays [position, force] nested [squeeze]);
finite!(FingerJointVelRef => arrays [q_dot_ref] nested []);
finite!(FingerJointState => arrays [q, q_dot, tendon_torque] nested []);
finite!(TendonState => arrays [elongation, tension] nested []);
finite!(FingerSensors => arrays [joint_angles, motor_angles, motor_velocities] nested []);
finite!(MotorCmd => arrays [voltage, velocity_ref] nested []);
finite!(SimClock => arrays [] nested []);
finite!(SimAck => arrays [] nested []);
finite!(ProcessStatus => arrays [] nested []);
finite!(EStop => arrays [] nested []);

impl Finite for SimTruth {
    fn is_finite(&self) -> bool {
        self.object_pose.is_finite()
            && self.object_twist.is_finite()
            && self.contact_force.iter().all(all_finite)
            && all_finite(&self.friction_margin)
    }
}

/// Index of an input in the status `stale_mask` / `safe_input` when no input is concerned.
pub const NO_INPUT: u32 = u32::MAX;

/// The latched safety state and the counters a process reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Health {
    latch: Option<(SafeReason, u32)>,
    stale_mask: u64,
    clamp_count: u64,
}

impl Health {
    /// A healthy record.
    pub fn new() -> Self {
        Self::default()
    }

    /// Latches SAFE for `reason`, naming input `input` ([`NO_INPUT`] if none). The first
    /// reason is kept; SAFE is never left.
    pub fn trip(&mut self, reason: SafeReason, input: u32) {
        if self.latch.is_none() {
            tracing::warn!(?reason, input, "latched SAFE");
            self.latch = Some((reason, input));
        }
    }

    /// Whether SAFE is latched.
    pub fn is_safe(&self) -> bool {
        self.latch.is_some()
    }

    /// The reason and input of the latch, if latched.
    pub fn safe_reason(&self) -> Option<(SafeReason, u32)> {
        self.latch
    }

    /// Bit i set: input i is stale, missing or invalid right now.
    pub fn stale_mask(&self) -> u64 {
        self.stale_mask
    }

    /// Counts `n` commands clamped to limits.
    pub fn count_clamps(&mut self, n: u64) {
        self.clamp_count += n;
    }

    /// Commands clamped since start.
    pub fn clamp_count(&self) -> u64 {
        self.clamp_count
    }

    fn mark(&mut self, input: u32, bad: bool) {
        if input < 64 {
            let bit = 1u64 << input;
            if bad {
                self.stale_mask |= bit;
            } else {
                self.stale_mask &= !bit;
            }
        }
    }
}

/// A range check on a sample: `false` trips [`SafeReason::OutOfRange`].
pub type RangeCheck<T> = fn(&T) -> bool;

/// A subscriber guarded by a freshness bound and sample validation.
///
/// Each [`read`](Self::read) returns the sample only if it is fresh (age at the tick at most
/// `max_age_ns`), finite and in range; otherwise it trips [`Health`] (latched SAFE) and
/// returns `None`. An input that never arrived is tolerated for a start-up grace after the
/// first read (one freshness bound unless [`with_startup_grace`](Self::with_startup_grace)
/// sets a longer one: the processes of a run start one after the other), then trips
/// [`SafeReason::MissingInput`].
pub struct Input<T: Debug + ZeroCopySend + 'static> {
    sub: Subscriber<T>,
    index: u32,
    max_age_ns: u64,
    grace_ns: u64,
    range: Option<RangeCheck<T>>,
    first_read_ns: Option<u64>,
}

impl<T: Debug + ZeroCopySend + 'static> Debug for Input<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Input")
            .field("sub", &self.sub)
            .field("index", &self.index)
            .field("max_age_ns", &self.max_age_ns)
            .finish()
    }
}

impl<T: Debug + ZeroCopySend + Stamped + Finite + Copy + 'static> Input<T> {
    /// Guards `sub` as input number `index` (0-63, its bit in `stale_mask`) with freshness
    /// bound `max_age_ns` (a few producer periods).
    pub fn new(sub: Subscriber<T>, index: u32, max_age_ns: u64) -> Self {
        Self {
            sub,
            index,
            max_age_ns,
            grace_ns: max_age_ns,
            range: None,
            first_read_ns: None,
        }
    }

    /// Sets how long after the first read a never-seen input is tolerated, ns.
    pub fn with_startup_grace(mut self, grace_ns: u64) -> Self {
        self.grace_ns = grace_ns;
        self
    }

    /// Adds a range check (e.g. joint angles within the robot description's limits).
    pub fn with_range(mut self, check: RangeCheck<T>) -> Self {
        self.range = Some(check);
        self
    }

    /// The start-up grace, ns.
    pub fn startup_grace_ns(&self) -> u64 {
        self.grace_ns
    }

    /// The freshness bound, ns.
    pub fn max_age_ns(&self) -> u64 {
        self.max_age_ns
    }

    /// Reads the input for `tick`; `None` (and SAFE latched in `health`) unless fresh and
    /// valid. `None` without a trip only during the start-up grace of one freshness bound.
    pub fn read(&mut self, tick: &Tick, health: &mut Health) -> Result<Option<&T>, RuntimeError> {
        let now = tick.t_ns;
        let first = *self.first_read_ns.get_or_insert(now);
        let verdict = match self.sub.read(tick)? {
            None if now.saturating_sub(first) > self.grace_ns => Err(SafeReason::MissingInput),
            None => Ok(false),
            Some(v) if now.saturating_sub(v.header().stamp_ns) > self.max_age_ns => {
                Err(SafeReason::StaleInput)
            }
            Some(v) if !v.is_finite() => Err(SafeReason::NonFinite),
            Some(v) if self.range.is_some_and(|check| !check(v)) => Err(SafeReason::OutOfRange),
            Some(_) => Ok(true),
        };
        match verdict {
            Ok(present) => {
                health.mark(self.index, !present);
                Ok(if present { self.sub.current() } else { None })
            }
            Err(reason) => {
                health.mark(self.index, true);
                health.trip(reason, self.index);
                Ok(None)
            }
        }
    }

    /// The guarded subscriber.
    pub fn subscriber(&mut self) -> &mut Subscriber<T> {
        &mut self.sub
    }
}

/// Age check on its own (for code that holds samples itself): whether a sample stamped
/// `stamp_ns` is fresh at `now_ns` under bound `max_age_ns`.
pub fn is_fresh(stamp_ns: u64, now_ns: u64, max_age_ns: u64) -> bool {
    now_ns.saturating_sub(stamp_ns) <= max_age_ns
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finite_checks_every_float_field() {
        let mut s = FingerSensors::default();
        assert!(s.is_finite());
        s.motor_velocities[4] = f64::NAN;
        assert!(!s.is_finite());
        let mut t = SimTruth::default();
        assert!(t.is_finite());
        t.contact_force[3][2] = f64::INFINITY;
        assert!(!t.is_finite());
        let mut g = PalmGoal::default();
        g.twist.angular[1] = f64::NEG_INFINITY;
        assert!(!g.is_finite());
        let mut m = MotorCmd::default();
        m.voltage[0] = f64::NAN;
        assert!(!m.is_finite());
    }

    #[test]
    fn health_latches_the_first_reason() {
        let mut h = Health::new();
        assert!(!h.is_safe());
        h.trip(SafeReason::StaleInput, 2);
        h.trip(SafeReason::Estop, NO_INPUT);
        assert_eq!(h.safe_reason(), Some((SafeReason::StaleInput, 2)));
        h.mark(2, true);
        h.mark(5, true);
        h.mark(2, false);
        assert_eq!(h.stale_mask(), 1 << 5);
        h.count_clamps(3);
        assert_eq!(h.clamp_count(), 3);
    }

    #[test]
    fn freshness_bound_is_inclusive() {
        assert!(is_fresh(100, 150, 50));
        assert!(!is_fresh(100, 151, 50));
        assert!(is_fresh(200, 150, 50)); // stamped after now (other clock jitter): fresh
    }
}
