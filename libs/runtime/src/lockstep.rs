//! The lockstep executor (docs/DESIGN.md, "Two clock modes"): simulated time, deterministic.
//!
//! **Master** (plant-sim), per tick k: publish sensors stamped t_k (caller), then
//! [`LockstepMaster::step`] publishes `sim/clock` k, rings exactly the participants whose
//! period divides k (each has its own futex word on the domain's doorbell board, so a
//! process not due is not woken), and waits for their acks with a wall-clock timeout that is
//! a fault ([`RuntimeError::AckTimeout`] names who did not ack), never a hang. Then the
//! caller reads the commands stamped t_k ([`InputKind::Sensor`](crate::InputKind) rule: at
//! or before t_k) and integrates to t_(k+1).
//!
//! **Participant** (controllers): registers its name and period in ticks on `sim/ack`, gets
//! a slot on the board, waits for its ring (the board says k, and t_k = k dt from the tick
//! period in its header: participants do not read `sim/clock`, which is for observers such
//! as the recorder), runs one cycle with the [`Tick`] of k (inputs
//! picked by [`InputKind`](crate::InputKind)), publishes outputs stamped t_k, acks k on the
//! board (the last ack of a tick wakes the master); says bye on `sim/ack` on an orderly
//! exit. Why a futex board and not iceoryx2 events: see the `doorbell` module.
//!
//! **One CPU per run.** The master confines its thread to one CPU and writes it on the board;
//! each participant's thread joins it when it finds its slot, before its first tick. A tick's
//! work is a chain of hand-offs (ring, cycle, ack), each only microseconds of compute: between
//! threads of one CPU a hand-off is a context switch, while a wake-up of a thread on another,
//! idle CPU waits for that CPU to leave its idle state (on a virtual machine, for the host to
//! run it again), which costs more than the whole cycle. The master takes, of the CPUs it may
//! use, the one the fewest other live lockstep runs of the machine use (the CPUs on their
//! boards), preferring the one it is on, so that runs side by side spread. A participant whose
//! thread is already confined to a single CPU (`taskset`, `--cpu`), or may not run on the
//! master's, stays where it is. Threads a process started before it joined (the recorder's
//! writer) are not moved. Placement changes no result: the input rules alone decide them.
//!
//! A master's loop (plant-sim), with its status through [`Process::supervise`]:
//!
//! ```no_run
//! # fn main() -> Result<(), handarm_runtime::RuntimeError> {
//! use handarm_msgs::{ArmJointState, ArmJointVelRef};
//! use handarm_runtime::*;
//! let args = Args::with_domain("handarm");
//! let mut p = Process::new("plant-sim", &args)?;
//! let rt = p.runtime().clone();
//! let mut sensors = rt.publisher::<ArmJointState>(&rt.names().arm_joint_state())?;
//! let mut cmds = rt.subscriber::<ArmJointVelRef>(&rt.names().arm_joint_vel_ref(), InputKind::Sensor)?;
//! let mut master = LockstepMaster::new(&rt, args.tick_ns(), args.lockstep_timeout())?;
//! master.wait_for(&["llc-arm"], args.lockstep_timeout(), p.stop_flag())?;
//! let mut stats = CycleStats::new(16);
//! while !p.stop_flag().is_set() {
//!     let tick = master.tick();
//!     sensors.publish_at(&tick, ArmJointState::default())?; // sensors stamped t_k
//!     master.step()?;                                       // clock k, acks of tick k
//!     let _cmd = cmds.read(&tick)?;                         // commands stamped <= t_k
//!     // ... integrate to t_(k+1) ...
//!     stats.cycles += 1;
//!     p.supervise(&tick, &mut stats, tick.dt_ns)?;
//! }
//! # Ok(()) }
//! ```
//!
//! [`Process::supervise`]: crate::Process::supervise
//!
//! Why it is deterministic: at tick k every sample a participant may use is already in its
//! port (sensors went out before the clock; peer samples stamped before t_k were acked before
//! tick k began), and samples that may or may not have arrived yet (peers' t_k outputs) are
//! excluded by the "strictly before t_k" rule.

use crate::doorbell::Board;
use crate::node::{Ipc, Runtime};
use crate::ports::Publisher;
use crate::{ClockMode, RuntimeError, StopFlag, Tick};
use handarm_msgs::codes::AckKind;
use handarm_msgs::{FixedName, SimAck, SimClock};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// Puts the calling thread under `SCHED_BATCH` if it runs under the default policy (an
/// `--rt` SCHED_FIFO thread keeps it). A lockstep run is about throughput, not latency: a
/// batch thread that is woken does not preempt the one running, so the master ringing its
/// participants is not switched out after each ring, and a wake onto a busy CPU needs no
/// reschedule interrupt (the whole system's real-time factor went up: see
/// docs/BENCHMARKS.md).
fn batch_scheduling() {
    // SAFETY: plain syscalls on the calling thread with valid arguments.
    unsafe {
        if libc::sched_getscheduler(0) == libc::SCHED_OTHER {
            let param = libc::sched_param { sched_priority: 0 };
            if libc::sched_setscheduler(0, libc::SCHED_BATCH, &param) != 0 {
                tracing::debug!(error = %std::io::Error::last_os_error(), "SCHED_BATCH refused");
            }
        }
    }
}

/// The CPUs the calling thread may run on (empty if the kernel does not say).
fn allowed_cpus() -> Vec<u32> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; the kernel fills at most its size.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .map(|c| c as u32)
            .collect()
    }
}

/// Confines the calling thread to `cpu`; false when the kernel refused.
fn pin_thread(cpu: u32) -> bool {
    // SAFETY: as in `allowed_cpus`; `cpu` is below CPU_SETSIZE (it came from a set).
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu as usize, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
    }
}

/// The master's choice of the CPU its run shares: among the CPUs the master may use, the
/// one the fewest other live lockstep runs use, preferring the one it runs on.
fn choose_cpu(domain: &str) -> Option<u32> {
    // SAFETY: no arguments; -1 on failure.
    let here = u32::try_from(unsafe { libc::sched_getcpu() }).ok();
    pick_cpu(
        &allowed_cpus(),
        &crate::doorbell::cpus_of_other_runs(domain),
        here,
    )
}

/// Of `allowed`, the CPU that appears least often in `taken` (one entry per other run),
/// then `here`, then the lowest.
fn pick_cpu(allowed: &[u32], taken: &[u32], here: Option<u32>) -> Option<u32> {
    allowed.iter().copied().min_by_key(|&c| {
        (
            taken.iter().filter(|&&t| t == c).count(),
            Some(c) != here,
            c,
        )
    })
}

/// A participant joins the CPU its master chose, unless its thread is already confined to
/// one CPU (`taskset`, `--cpu`) or may not run there.
fn join_cpu(cpu: u32) {
    let allowed = allowed_cpus();
    if allowed.len() > 1 && allowed.contains(&cpu) && !pin_thread(cpu) {
        tracing::debug!(cpu, error = %std::io::Error::last_os_error(), "lockstep CPU refused");
    }
}

/// Longest single wait slice, so that stop requests and timeouts are seen promptly.
const SLICE: Duration = Duration::from_millis(20);
/// Polling period while registering (no tick traffic yet).
const POLL: Duration = Duration::from_millis(1);
/// A participant repeats its registration this often until its first tick.
const REGISTER_EVERY: Duration = Duration::from_millis(50);

struct Member {
    id: u64,
    period: u32,
    /// First tick this member serves (registrations during a run join at the next multiple).
    first_tick: u64,
    /// Its slot on the doorbell board.
    slot: usize,
}

/// The clock master side (plant-sim).
pub struct LockstepMaster {
    rt: Runtime,
    clock: Publisher<SimClock>,
    acks: iceoryx2::port::subscriber::Subscriber<Ipc, SimAck, ()>,
    board: Board,
    members: BTreeMap<String, Member>,
    /// tick of the last participant's bye (the last tick it served)
    last_bye: Option<u64>,
    k: u64,
    dt_ns: u64,
    timeout: Duration,
    /// how long [`Self::step`] spins for the acks before it sleeps
    spin: Duration,
}

impl std::fmt::Debug for LockstepMaster {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LockstepMaster")
            .field("k", &self.k)
            .field("dt_ns", &self.dt_ns)
            .field("members", &self.members.keys().collect::<Vec<_>>())
            .finish()
    }
}

impl LockstepMaster {
    /// A master ticking every `dt_ns`, failing when an ack takes longer than `timeout`.
    pub fn new(rt: &Runtime, dt_ns: u64, timeout: Duration) -> Result<Self, RuntimeError> {
        let names = rt.names();
        let acks = rt.raw_subscriber::<SimAck>(&names.sim_ack())?;
        let clock = rt.publisher::<SimClock>(&names.sim_clock())?;
        let board = Board::create(names.domain(), dt_ns)?;
        batch_scheduling();
        // before any slot is assigned: a participant reads the CPU when it finds its slot
        let cpu = choose_cpu(names.domain()).filter(|&c| pin_thread(c));
        board.set_cpu(cpu);
        tracing::debug!(?cpu, "lockstep CPU");
        Ok(Self {
            rt: rt.clone(),
            clock,
            acks,
            board,
            members: BTreeMap::new(),
            last_bye: None,
            k: 0,
            dt_ns,
            timeout,
            spin: Duration::ZERO,
        })
    }

    /// Lets [`Self::step`] spin up to `spin` for the acks before it sleeps (default zero).
    /// A spinning master answers an ack at once instead of after a wake-up (microseconds
    /// on a virtual machine), but holds a CPU the participants may need: worth it when the
    /// participants have the other CPUs to themselves. The spin yields its CPU between
    /// polls, so that participants sharing it (see *One CPU per run*) still run.
    pub fn set_spin(&mut self, spin: Duration) {
        self.spin = spin;
    }

    /// The tick about to run: publish sensors stamped with its `t_ns`, then call
    /// [`step`](Self::step).
    pub fn tick(&self) -> Tick {
        Tick {
            k: self.k,
            t_ns: self.k * self.dt_ns,
            dt_ns: self.dt_ns,
            mode: ClockMode::Lockstep,
        }
    }

    /// Names of the registered participants.
    pub fn participants(&self) -> Vec<String> {
        self.members.keys().cloned().collect()
    }

    /// How many participants are registered (no allocation, unlike [`Self::participants`]).
    pub fn participant_count(&self) -> usize {
        self.members.len()
    }

    /// The last tick served by the participant that left last (its bye's tick), if any left.
    pub fn last_bye_tick(&self) -> Option<u64> {
        self.last_bye
    }

    /// Takes in the registrations and byes that arrived since the last call (a master
    /// holding its clock, or checking for leavers after a tick).
    pub fn poll(&mut self) -> Result<(), RuntimeError> {
        self.drain_acks()
    }

    /// Waits until every participant in `names` has registered (before tick 0, so that a run
    /// is reproducible). Fails naming the missing ones after `timeout`.
    pub fn wait_for(
        &mut self,
        names: &[&str],
        timeout: Duration,
        stop: &StopFlag,
    ) -> Result<(), RuntimeError> {
        let start = Instant::now();
        loop {
            self.drain_acks()?;
            let missing: Vec<String> = names
                .iter()
                .filter(|n| !self.members.contains_key(**n))
                .map(|n| n.to_string())
                .collect();
            if missing.is_empty() || stop.is_set() {
                return Ok(());
            }
            if start.elapsed() > timeout {
                return Err(RuntimeError::RegisterTimeout { missing, timeout });
            }
            std::thread::sleep(POLL);
        }
    }

    /// Runs tick k: publishes `sim/clock` k, wakes the participants due at k and waits for
    /// their acks. Returns the tick that ran; the next call runs k + 1.
    pub fn step(&mut self) -> Result<Tick, RuntimeError> {
        self.step_with(|| ()).map(|(tick, ())| tick)
    }

    /// [`Self::step`], running `work` between the rings and the wait for the acks: the
    /// master's own computation that does not need the participants' outputs of tick k
    /// (the plant's state-only half of its next step) overlaps theirs. `work`'s result is
    /// returned with the tick, also when it is an error (the acks are awaited first, so the
    /// participants are not left in the middle of a tick).
    pub fn step_with<R>(&mut self, work: impl FnOnce() -> R) -> Result<(Tick, R), RuntimeError> {
        let tick = self.tick();
        let clock = SimClock {
            tick: tick.k,
            t_ns: tick.t_ns,
            dt_ns: self.dt_ns,
            ..Default::default()
        };
        self.clock.publish(tick.t_ns, clock)?;
        self.drain_acks()?;
        let k = tick.k;
        let due = self.members.values().filter(|m| m.due(k)).count();
        // the count goes up before the first ring: a fast participant may ack at once
        self.board.expect(due as u32);
        for m in self.members.values().filter(|m| m.due(k)) {
            self.board.ring(m.slot, k);
        }
        let start = Instant::now();
        let out = work();
        loop {
            if self.board.wait_acks(SLICE, self.spin) || self.missing(k) == 0 {
                break;
            }
            // a participant that said bye instead of acking is not waited for
            self.drain_acks()?;
            if self.missing(k) == 0 {
                break;
            }
            if start.elapsed() > self.timeout {
                let missing = self
                    .members
                    .iter()
                    .filter(|(_, m)| m.due(k) && self.board.acked(m.slot) != Some(k))
                    .map(|(n, _)| n.clone())
                    .collect();
                return Err(RuntimeError::AckTimeout {
                    tick: k,
                    missing,
                    timeout: self.timeout,
                });
            }
        }
        self.k += 1;
        Ok((tick, out))
    }

    /// How many participants due at `k` have not acked it.
    fn missing(&self, k: u64) -> usize {
        self.members
            .values()
            .filter(|m| m.due(k) && self.board.acked(m.slot) != Some(k))
            .count()
    }

    fn drain_acks(&mut self) -> Result<(), RuntimeError> {
        loop {
            // (the service name only on an error: this runs twice a tick)
            let sample = self
                .acks
                .receive()
                .map_err(|e| RuntimeError::io(&self.rt.names().sim_ack(), "receive", e))?;
            let Some(sample) = sample else { return Ok(()) };
            let ack = *sample.payload();
            drop(sample);
            let name = ack.name.as_str().to_owned();
            match AckKind::try_from(ack.kind) {
                Ok(AckKind::Register) => self.register(name, &ack)?,
                // acks travel on the board; an `Ack` sample is from an older binary
                Ok(AckKind::Ack) => {}
                Ok(AckKind::Bye) => {
                    if self
                        .members
                        .get(&name)
                        .is_some_and(|m| m.id == ack.participant_id)
                    {
                        tracing::info!(participant = %name, tick = ack.tick, "lockstep participant left");
                        if let Some(m) = self.members.remove(&name) {
                            self.board.release(m.slot);
                            self.last_bye = Some(ack.tick);
                        }
                    }
                }
                Err(e) => {
                    tracing::warn!(error = %e, participant = %name, "ignoring sim/ack sample")
                }
            }
        }
    }

    fn register(&mut self, name: String, ack: &SimAck) -> Result<(), RuntimeError> {
        if let Some(m) = self.members.get(&name) {
            if m.id == ack.participant_id {
                return Ok(()); // a repeated registration
            }
            return Err(RuntimeError::DuplicateParticipant {
                name,
                first: m.id,
                second: ack.participant_id,
            });
        }
        let period = ack.period_ticks.max(1);
        // Join at the next multiple of the period that has not started yet.
        let first_tick = self.k.div_ceil(period as u64) * period as u64;
        let slot = self.board.assign(ack.participant_id).ok_or_else(|| {
            RuntimeError::TooManyParticipants {
                name: name.clone(),
                max: crate::doorbell::SLOTS,
            }
        })?;
        tracing::info!(participant = %name, period, first_tick, slot, "lockstep participant registered");
        self.members.insert(
            name,
            Member {
                id: ack.participant_id,
                period,
                first_tick,
                slot,
            },
        );
        Ok(())
    }
}

impl Member {
    fn due(&self, k: u64) -> bool {
        k >= self.first_tick && k.is_multiple_of(self.period as u64)
    }
}

/// The participant side (every controller process).
pub struct LockstepParticipant {
    name: String,
    fixed: FixedName,
    id: u64,
    period: u32,
    ack: Publisher<SimAck>,
    domain: String,
    /// The board and this participant's slot, once the master has given one.
    board: Option<(Board, usize)>,
    timeout: Duration,
    last_tick: Option<u64>,
    last_register: Option<Instant>,
    /// how long [`Self::next_tick`] spins for the ring before it sleeps
    spin: Duration,
    /// the tick length this participant's period was computed for (`--tick-rate`), if known
    expect_dt_ns: Option<u64>,
}

impl std::fmt::Debug for LockstepParticipant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LockstepParticipant")
            .field("name", &self.name)
            .field("period", &self.period)
            .field("last_tick", &self.last_tick)
            .finish()
    }
}

impl LockstepParticipant {
    /// Joins the lockstep run of `rt`'s domain as `rt.process()`, running every
    /// `period_ticks` ticks. Create every other port first: the master may start ticking as
    /// soon as it hears the registration.
    pub fn new(rt: &Runtime, period_ticks: u32, timeout: Duration) -> Result<Self, RuntimeError> {
        let names = rt.names();
        let name = rt.process().to_owned();
        let ack = rt.publisher::<SimAck>(&names.sim_ack())?;
        batch_scheduling();
        static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let id = ((std::process::id() as u64) << 32)
            | COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let mut p = Self {
            fixed: FixedName::new(&name),
            name,
            id,
            period: period_ticks.max(1),
            ack,
            domain: names.domain().to_owned(),
            board: None,
            timeout,
            last_tick: None,
            last_register: None,
            spin: Duration::ZERO,
            expect_dt_ns: None,
        };
        p.send(AckKind::Register, 0, 0)?;
        Ok(p)
    }

    /// Lets [`Self::next_tick`] spin up to `spin` for the master's ring before it sleeps
    /// (default zero). The mirror of [`LockstepMaster::set_spin`]: worth it only when this
    /// participant has a CPU to itself (one controller beside the plant on two CPUs);
    /// with more participants than CPUs a spinning one takes the time the others need.
    pub fn set_spin(&mut self, spin: Duration) {
        self.spin = spin;
    }

    /// Checks the master's tick length against `dt_ns` (the participant's `--tick-rate`) when
    /// the master gives this participant its slot, before any tick: a participant whose
    /// period in ticks was computed for another tick rate would run at another rate than
    /// asked, so [`Self::next_tick`] fails with [`RuntimeError::TickRateMismatch`] instead.
    pub fn expect_tick_ns(&mut self, dt_ns: u64) {
        self.expect_dt_ns = Some(dt_ns);
    }

    /// The period in ticks.
    pub fn period_ticks(&self) -> u32 {
        self.period
    }

    /// Waits for the next tick this participant is due at. `None` when `stop` was set.
    /// Fails with [`RuntimeError::ClockTimeout`] when no tick comes within the timeout.
    pub fn next_tick(&mut self, stop: &StopFlag) -> Result<Option<SimClock>, RuntimeError> {
        let start = Instant::now();
        loop {
            if stop.is_set() {
                return Ok(None);
            }
            if self.board.is_none() {
                self.find_slot()?;
            }
            if self.last_tick.is_none()
                && self
                    .last_register
                    .is_none_or(|t| t.elapsed() > REGISTER_EVERY)
            {
                self.send(AckKind::Register, 0, 0)?;
            }
            if start.elapsed() > self.timeout {
                return Err(RuntimeError::ClockTimeout {
                    name: self.name.clone(),
                    last_tick: self.last_tick,
                    timeout: self.timeout,
                });
            }
            let Some((board, slot)) = &self.board else {
                std::thread::sleep(POLL);
                continue;
            };
            let slot = *slot;
            // read the wake word before looking for work: a ring in between ends the sleep
            let seen = board.wake_word(slot);
            if let Some(due) = board.due(slot)
                && self.last_tick.is_none_or(|last| due > last)
            {
                // the tick from the board, not from a `sim/clock` sample: one receive less
                // per cycle (the clock topic is for observers: recorder, tests)
                let dt_ns = board.dt_ns();
                return Ok(Some(SimClock {
                    tick: due,
                    t_ns: due * dt_ns,
                    dt_ns,
                    ..Default::default()
                }));
            }
            let wait = self
                .timeout
                .saturating_sub(start.elapsed())
                .min(SLICE)
                .max(Duration::from_micros(100));
            board.sleep(slot, seen, wait, self.spin);
        }
    }

    /// Looks for the board and the slot the master gave this participant.
    fn find_slot(&mut self) -> Result<(), RuntimeError> {
        if let Some(board) = Board::open(&self.domain)?
            && let Some(slot) = board.find(self.id)
        {
            // the slot is this run's master's answer to our registration: its board is current
            let master_dt = board.dt_ns();
            if let Some(want) = self.expect_dt_ns
                && want != master_dt
            {
                return Err(RuntimeError::TickRateMismatch {
                    name: self.name.clone(),
                    tick_rate_hz: 1e9 / want as f64,
                    master_tick_rate_hz: 1e9 / master_dt.max(1) as f64,
                });
            }
            if let Some(cpu) = board.cpu() {
                join_cpu(cpu);
            }
            self.board = Some((board, slot));
        }
        Ok(())
    }

    /// The [`Tick`] a cycle at `clock` runs with (dt = the participant's period).
    pub fn tick_of(&self, clock: &SimClock) -> Tick {
        Tick {
            k: clock.tick,
            t_ns: clock.t_ns,
            dt_ns: clock.dt_ns * self.period as u64,
            mode: ClockMode::Lockstep,
        }
    }

    /// Acknowledges `clock`'s tick: call after publishing the outputs stamped t_k.
    pub fn ack(&mut self, clock: &SimClock) -> Result<(), RuntimeError> {
        self.last_tick = Some(clock.tick);
        if let Some((board, slot)) = &self.board {
            board.ack(*slot, clock.tick);
        }
        Ok(())
    }

    /// Leaves the run in order.
    pub fn bye(&mut self) -> Result<(), RuntimeError> {
        let tick = self.last_tick.unwrap_or(0);
        self.send(AckKind::Bye, tick, 0)
    }

    fn send(&mut self, kind: AckKind, tick: u64, stamp_ns: u64) -> Result<(), RuntimeError> {
        if kind == AckKind::Register {
            self.last_register = Some(Instant::now());
        }
        let ack = SimAck {
            participant_id: self.id,
            name: self.fixed,
            tick,
            kind: kind.code(),
            period_ticks: self.period,
            ..Default::default()
        };
        self.ack.publish(stamp_ns, ack)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_master_picks_the_cpu_the_fewest_other_runs_use_preferring_its_own() {
        // no other run: the CPU it runs on
        assert_eq!(pick_cpu(&[0, 1], &[], Some(1)), Some(1));
        // another run on CPU 1: CPU 0, even though it runs on 1
        assert_eq!(pick_cpu(&[0, 1], &[1], Some(1)), Some(0));
        // one run on each: its own again; two on 0, one on 1: CPU 1
        assert_eq!(pick_cpu(&[0, 1], &[0, 1], Some(0)), Some(0));
        assert_eq!(pick_cpu(&[0, 1], &[0, 1, 0], Some(0)), Some(1));
        // only CPUs it may use; its current CPU unknown: the lowest
        assert_eq!(pick_cpu(&[2, 3], &[0, 1], None), Some(2));
        assert_eq!(pick_cpu(&[], &[], Some(0)), None);
    }

    #[test]
    fn a_participant_with_another_tick_rate_is_refused_before_its_first_tick() {
        let domain = format!("lsrate-{}", std::process::id());
        let rt = Runtime::new(&domain, "plant-sim").unwrap();
        let timeout = Duration::from_secs(2);
        // the master ticks at 1000 Hz
        let mut master = LockstepMaster::new(&rt, 1_000_000, timeout).unwrap();
        let prt = Runtime::new(&domain, "mlc-master").unwrap();
        let mut part = LockstepParticipant::new(&prt, 20, timeout).unwrap();
        // the participant was told --tick-rate 2000
        part.expect_tick_ns(500_000);
        let stop = StopFlag::new();
        let t0 = Instant::now();
        // the master takes in the registration and gives the slot; the participant, finding
        // it, compares the tick lengths before it serves any tick
        master.poll().unwrap();
        let err = match part.next_tick(&stop) {
            Err(e) => e,
            Ok(tick) => panic!("a tick was served: {tick:?}"),
        };
        assert!(t0.elapsed() < timeout);
        let msg = err.to_string();
        assert!(
            matches!(err, RuntimeError::TickRateMismatch { .. })
                && msg.contains("2000 Hz")
                && msg.contains("1000 Hz"),
            "{msg}"
        );
    }
}
