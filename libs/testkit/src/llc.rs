//! The test harness of a low-level controller ([`handarm_runtime::llc`]), generic over its
//! [`LlcTask`], so that `llc-arm` and `llc-finger` test their shell the same way and keep
//! only what is their own (messages, robot, law):
//!
//! - [`Rig`]: the shell on in-process ports of a fresh domain; the test publishes the inputs
//!   with chosen stamps, calls [`LlcShell::cycle`] with hand-made [`tick`]s and reads the
//!   outputs.
//! - [`KinematicPlant`]: how a test plays the plant of an LLC (joints that follow the
//!   command exactly): the joint-state message of a posture, the velocity of a command.
//! - The binary as a process ([`LlcBinary`], the test's ends of its ports [`LlcPorts`]):
//!   [`realtime_track_then_stop`] (real time, the loop closed through the process, then
//!   SAFE when the joint state stops), [`lockstep_twice`] (lockstep, deterministic) and
//!   [`check_mode`] (`--check`).
//! - [`assert_cycles_do_not_allocate`]: the house rule for the per-cycle path (the test
//!   binary's global allocator must be [`crate::CountingAlloc`]).
//! - [`bench_cycle`]: the criterion benches of the law step and of the whole cycle.

use std::hint::black_box;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use criterion::Criterion;
use handarm_msgs::codes::{ProcessState, SafeReason};
use handarm_msgs::{ProcessStatus, Stamped};
use handarm_runtime::llc::{Freshness, JOINT_STATE, LlcShell, LlcTask};
use handarm_runtime::{
    ClockMode, Flow, Health, InputKind, LockstepMaster, Publisher, Runtime, StopFlag, Subscriber,
    Tick, monotonic_ns,
};
use nalgebra::SVector;

use crate::allocations;
use crate::process::{ChildGuard, ShmWatch, domain_files, unique_domain};

/// One millisecond, ns.
pub const MS: u64 = 1_000_000;
/// The period of the LLCs under test (500 Hz), ns.
pub const PERIOD_NS: u64 = 2 * MS;
/// How long a process test waits for what it expects before it fails.
pub const TIMEOUT: Duration = Duration::from_secs(10);

/// The period of the LLCs under test, s.
const PERIOD_S: f64 = PERIOD_NS as f64 * 1e-9;

/// A hand-made real-time tick: cycle `k` at `t_ns`, one period long.
pub fn tick(k: u64, t_ns: u64) -> Tick {
    Tick {
        k,
        t_ns,
        dt_ns: PERIOD_NS,
        mode: ClockMode::Realtime,
    }
}

/// The shell of a task on in-process ports of a fresh domain, with the test's ends of them.
pub struct Rig<T: LlcTask> {
    /// The shell under test.
    pub llc: LlcShell<T>,
    /// Its health record (SAFE latches here).
    pub health: Health,
    joints: Publisher<T::JointState>,
    goal: Publisher<T::Goal>,
    command: Subscriber<T::Command>,
    state: Subscriber<T::State>,
    check: fn(&T::Command),
    // last: the runtime goes after the ports
    _rt: Runtime,
}

impl<T: LlcTask> Rig<T> {
    /// The shell of `core` with the bounds of `freshness`, on a domain of its own named after
    /// `test`.
    pub fn new(test: &str, core: T, freshness: Freshness) -> Self {
        let rt = Runtime::new(&unique_domain(test), "test").unwrap();
        let topics = core.topics(rt.names());
        let llc = LlcShell::new(&rt, core, freshness).unwrap();
        Self {
            llc,
            health: Health::new(),
            joints: rt.publisher(&topics.joint_state).unwrap(),
            goal: rt.publisher(&topics.goal).unwrap(),
            command: rt.subscriber(&topics.command, InputKind::Sensor).unwrap(),
            state: rt.subscriber(&topics.state, InputKind::Sensor).unwrap(),
            check: |_| {},
            _rt: rt,
        }
    }

    /// Also checks every command with `check` (what else it must carry, e.g. its finger).
    pub fn with_command_check(mut self, check: fn(&T::Command)) -> Self {
        self.check = check;
        self
    }

    /// Publishes the joint state `js` stamped `stamp_ns`.
    pub fn joints(&mut self, stamp_ns: u64, js: T::JointState) {
        self.joints.publish(stamp_ns, js).unwrap();
    }

    /// Publishes the goal `goal` stamped `stamp_ns`.
    pub fn goal(&mut self, stamp_ns: u64, goal: T::Goal) {
        self.goal.publish(stamp_ns, goal).unwrap();
    }

    /// One cycle at `t`: the command (there is one every cycle, stamped with the tick) and
    /// the state, if one went out this cycle.
    pub fn cycle(&mut self, t: &Tick) -> (T::Command, Option<T::State>) {
        let before = self.state.received();
        assert_eq!(self.llc.cycle(t, &mut self.health).unwrap(), Flow::Continue);
        let cmd = *self
            .command
            .latest()
            .unwrap()
            .expect("a command every cycle");
        assert_eq!(
            cmd.header().stamp_ns,
            t.t_ns,
            "outputs carry the tick's stamp"
        );
        (self.check)(&cmd);
        let state = self.state.latest().unwrap().copied();
        let fresh = self.state.received() > before;
        (cmd, state.filter(|_| fresh))
    }
}

/// How a test plays the plant of an LLC with `N` joints: the joints follow the command
/// exactly. Implemented on a marker type of the test.
pub trait KinematicPlant<const N: usize> {
    /// The LLC.
    type Task: LlcTask;

    /// The joint-state message of posture `q` moving at `qd`.
    fn joint_state(
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> <Self::Task as LlcTask>::JointState;

    /// The joint velocities `cmd` asks for; panics if `cmd` is not for this plant (another
    /// finger's, say).
    fn velocity(cmd: &<Self::Task as LlcTask>::Command) -> SVector<f64, N>;
}

/// An LLC binary under test.
#[derive(Debug, Clone)]
pub struct LlcBinary<'a, T: LlcTask> {
    /// The executable (`env!("CARGO_BIN_EXE_…")`).
    pub exe: &'a str,
    /// Its own arguments, added to those of the harness (e.g. `--finger 2`).
    pub args: Vec<String>,
    /// Its process name (`status/<name>`, lockstep participant).
    pub name: String,
    /// Its task as the binary sets it up, for the topics.
    pub task: &'a T,
}

/// The test's ends of an LLC process's ports: it plays the joint-state source and the
/// goal's sender, and reads the outputs and `status/<name>`.
pub struct LlcPorts<T: LlcTask> {
    /// The joint state (input 0).
    pub joints: Publisher<T::JointState>,
    /// The goal (input 1).
    pub goal: Publisher<T::Goal>,
    /// The joint velocity command.
    pub command: Subscriber<T::Command>,
    /// The end-effector state.
    pub state: Subscriber<T::State>,
    /// `status/<name>`.
    pub status: Subscriber<ProcessStatus>,
}

impl<T: LlcTask> LlcPorts<T> {
    /// Opens the ports of `bin` on `rt`.
    pub fn open(rt: &Runtime, bin: &LlcBinary<'_, T>) -> Self {
        let topics = bin.task.topics(rt.names());
        Self {
            joints: rt.publisher(&topics.joint_state).unwrap(),
            goal: rt.publisher(&topics.goal).unwrap(),
            command: rt.subscriber(&topics.command, InputKind::Sensor).unwrap(),
            state: rt.subscriber(&topics.state, InputKind::Sensor).unwrap(),
            status: rt
                .subscriber(&rt.names().status(&bin.name), InputKind::Sensor)
                .unwrap(),
        }
    }
}

/// What [`realtime_track_then_stop`] saw.
pub struct RealtimeRun<T: LlcTask, const N: usize> {
    /// The first state the process published (the still plant at `q0`).
    pub first_state: T::State,
    /// The goal it tracked.
    pub goal: T::Goal,
    /// The joint angles when the plant stopped.
    pub q: SVector<f64, N>,
}

/// The first state of a real-time run and the goal sent since.
struct Tracking<T: LlcTask> {
    first_state: T::State,
    goal: T::Goal,
    since: Instant,
}

/// Real time: starts the binary at 500 Hz with a `--config` whose joint-state bound is
/// 60 ms (looser than the default, so that a loaded test machine does not trip it while the
/// loop runs) and plays the plant from `q0`; once the first state arrived it sends
/// `goal_of(first state)` every 10 ms, for `track_for`. Meanwhile the process must report
/// Running at its 2 ms period. Then the plant stops and the goal keeps coming: the process
/// must report SAFE (stale input 0) within 1 s and command zero. SIGTERM must end it
/// cleanly, and the run leave no file. The task's own checks (convergence) are the caller's.
pub fn realtime_track_then_stop<P, const N: usize>(
    bin: &LlcBinary<'_, P::Task>,
    q0: SVector<f64, N>,
    track_for: Duration,
    goal_of: impl Fn(&<P::Task as LlcTask>::State) -> <P::Task as LlcTask>::Goal,
) -> RealtimeRun<P::Task, N>
where
    P: KinematicPlant<N>,
{
    let d = unique_domain(&format!("{}-rt", bin.name));
    let cfg = std::env::temp_dir().join(format!("{d}.toml"));
    std::fs::write(&cfg, "[safety]\njoint_state_max_age_ms = 60\n").unwrap();
    let run = {
        let rt = Runtime::new(&d, "test-plant").unwrap();
        let mut p = LlcPorts::open(&rt, bin);
        let cfg_arg = cfg.display().to_string();
        let mut args: Vec<&str> = vec!["--domain", &d, "--rate", "500", "--config", &cfg_arg];
        args.extend(bin.args.iter().map(String::as_str));
        let mut child = ChildGuard::spawn(bin.exe, &args);
        let mut q = q0;
        let mut qd = SVector::zeros();
        let mut tracking: Option<Tracking<P::Task>> = None;
        let started = Instant::now();
        let mut last = monotonic_ns();
        let mut last_goal = 0;
        while tracking
            .as_ref()
            .is_none_or(|t| t.since.elapsed() < track_for)
        {
            assert!(started.elapsed() < TIMEOUT, "no state from {}", bin.name);
            let now = monotonic_ns();
            if let Some(c) = p.command.latest().unwrap() {
                qd = P::velocity(c);
            }
            q += qd * ((now - last) as f64 * 1e-9);
            last = now;
            p.joints.publish(now, P::joint_state(&q, &qd)).unwrap();
            if tracking.is_none()
                && let Some(s) = p.state.latest().unwrap()
            {
                tracking = Some(Tracking {
                    first_state: *s,
                    goal: goal_of(s),
                    since: Instant::now(),
                });
            }
            if let Some(t) = &tracking
                && now - last_goal >= 10 * MS
            {
                p.goal.publish(now, t.goal).unwrap();
                last_goal = now;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        let Tracking {
            first_state, goal, ..
        } = tracking.unwrap();
        let s = *p
            .status
            .latest()
            .unwrap()
            .unwrap_or_else(|| panic!("no status/{}", bin.name));
        assert_eq!(
            s.state,
            ProcessState::Running.code(),
            "SAFE while tracking: {s:?}"
        );
        assert_eq!(s.nominal_period_ns, PERIOD_NS);
        let tracked = q;

        // the plant stops; the goal keeps coming
        let stopped = monotonic_ns();
        let deadline = Instant::now() + TIMEOUT;
        let safe = loop {
            let now = monotonic_ns();
            if now - last_goal >= 10 * MS {
                p.goal.publish(now, goal).unwrap();
                last_goal = now;
            }
            if let Some(s) = p.status.latest().unwrap()
                && s.state == ProcessState::Safe.code()
            {
                break *s;
            }
            assert!(
                Instant::now() < deadline,
                "{} never reported SAFE",
                bin.name
            );
            std::thread::sleep(Duration::from_millis(1));
        };
        assert_eq!(safe.safe_reason, SafeReason::StaleInput.code());
        assert_eq!(safe.safe_input, JOINT_STATE, "input 0 is the joint state");
        assert_eq!(safe.stale_mask & 1, 1);
        // status comes at 10 Hz: SAFE shows within the bound + one status period + slack
        let shown = monotonic_ns() - stopped;
        assert!(
            shown < 1_000_000_000,
            "SAFE shown {shown} ns after the stop"
        );
        std::thread::sleep(Duration::from_millis(20));
        let c = *p.command.latest().unwrap().unwrap();
        assert!(
            c.header().stamp_ns > stopped + 60 * MS,
            "a command after the latch"
        );
        assert_eq!(
            P::velocity(&c),
            SVector::<f64, N>::zeros(),
            "SAFE commands zero"
        );

        child.term();
        assert!(child.wait(TIMEOUT).success(), "SIGTERM is an orderly stop");
        RealtimeRun {
            first_state,
            goal,
            q: tracked,
        }
    };
    let _ = std::fs::remove_file(&cfg);
    assert_eq!(
        domain_files(&d),
        Vec::<String>::new(),
        "the run left files behind"
    );
    run
}

/// Every command of a lockstep run: (stamp, the bits of each joint velocity).
pub type Commands<const N: usize> = Vec<(u64, [u64; N])>;

/// What one lockstep run saw.
pub struct LockstepRun<T: LlcTask, const N: usize> {
    /// Every command, in order.
    pub commands: Commands<N>,
    /// The final joint angles.
    pub q: SVector<f64, N>,
    /// The goal it tracked (sent from the first state on).
    pub goal: T::Goal,
}

/// One lockstep run on domain `d`: the test is the clock master with 1 ms ticks (the binary
/// at 500 Hz, every 2nd tick) and the plant from `q0`, sending `goal_of(first state)` every
/// 10th tick from the first state on; `ticks` ticks, then SIGTERM, which must end the
/// process cleanly.
fn lockstep_run<P, const N: usize>(
    bin: &LlcBinary<'_, P::Task>,
    d: &str,
    q0: SVector<f64, N>,
    ticks: u64,
    goal_of: &impl Fn(&<P::Task as LlcTask>::State) -> <P::Task as LlcTask>::Goal,
) -> LockstepRun<P::Task, N>
where
    P: KinematicPlant<N>,
{
    let rt = Runtime::new(d, "test-plant").unwrap();
    let mut p = LlcPorts::open(&rt, bin);
    let mut args: Vec<&str> = vec![
        "--domain",
        d,
        "--clock",
        "lockstep",
        "--tick-rate",
        "1000",
        "--rate",
        "500",
    ];
    args.extend(bin.args.iter().map(String::as_str));
    let mut child = ChildGuard::spawn(bin.exe, &args);
    let stop = StopFlag::new();
    let mut master = LockstepMaster::new(&rt, MS, Duration::from_secs(3)).unwrap();
    master
        .wait_for(&[bin.name.as_str()], TIMEOUT, &stop)
        .unwrap();
    let mut q = q0;
    let mut qd = SVector::zeros();
    let mut goal = None;
    let mut commands = Vec::new();
    for k in 0..ticks {
        let tick = master.tick();
        // a sensor sample is seen at t_k, a peer's from the LLC's next cycle on
        p.joints.publish_at(&tick, P::joint_state(&q, &qd)).unwrap();
        if let Some(g) = goal
            && k % 10 == 0
        {
            p.goal.publish_at(&tick, g).unwrap();
        }
        master.step().unwrap();
        if goal.is_none() {
            goal = p.state.latest().unwrap().map(goal_of);
        }
        if let Some(c) = p.command.read(&tick).unwrap() {
            let stamp = c.header().stamp_ns;
            qd = P::velocity(c);
            if commands.last().is_none_or(|(s, _)| *s != stamp) {
                commands.push((stamp, std::array::from_fn(|i| qd[i].to_bits())));
            }
        }
        q += qd * tick.dt_s();
    }
    drop(master);
    child.term();
    assert!(
        child.wait(TIMEOUT).success(),
        "{} exits cleanly after SIGTERM",
        bin.name
    );
    LockstepRun {
        commands,
        q,
        goal: goal.expect("a state arrived"),
    }
}

/// Lockstep, twice, each on a fresh domain: the test is the clock master with `ticks` 1 ms
/// ticks (the binary at 500 Hz, every 2nd tick) and the plant from `q0`, sending
/// `goal_of(first state)` every 10th tick from the first state on; SIGTERM must end each run
/// cleanly. One command per 2 ticks stamped t_k, some of them moving the plant, and the two
/// runs bit-identical (commands and final angles). Returns the first run, for the task's own
/// checks (convergence).
pub fn lockstep_twice<P, const N: usize>(
    bin: &LlcBinary<'_, P::Task>,
    q0: SVector<f64, N>,
    ticks: u64,
    goal_of: impl Fn(&<P::Task as LlcTask>::State) -> <P::Task as LlcTask>::Goal,
) -> LockstepRun<P::Task, N>
where
    P: KinematicPlant<N>,
{
    let domain = |run: &str| unique_domain(&format!("{}-ls-{run}", bin.name));
    let a = lockstep_run::<P, N>(bin, &domain("a"), q0, ticks, &goal_of);
    assert_eq!(
        a.commands.len() as u64,
        ticks / 2,
        "one command per {} period",
        bin.name
    );
    for (i, (stamp, _)) in a.commands.iter().enumerate() {
        assert_eq!(*stamp, i as u64 * PERIOD_NS);
    }
    assert!(
        a.commands
            .iter()
            .any(|(_, v)| v.iter().any(|b| f64::from_bits(*b).abs() > 1e-3)),
        "no command moved the plant"
    );
    let b = lockstep_run::<P, N>(bin, &domain("b"), q0, ticks, &goal_of);
    assert_eq!(a.commands, b.commands, "two lockstep runs differ");
    assert_eq!(a.q, b.q);
    a
}

/// `--check`: the binary loads and validates its inputs and exits without joining the
/// domain. With a `--config` whose joint-state bound is 0 it fails naming the file and the
/// field; in lockstep with a rate that does not divide the tick rate it fails naming the
/// rate; with good inputs it says `<name>: inputs valid` and exits 0. None of the three
/// creates a file of its domain in `/dev/shm` (watched through inotify, so a file that came
/// and went counts too).
pub fn check_mode<T: LlcTask>(bin: &LlcBinary<'_, T>) {
    let d = unique_domain(&format!("{}-check", bin.name));
    let mut watch = ShmWatch::new(&d);
    let check = |extra: &[&str]| -> (Output, String) {
        let out = Command::new(bin.exe)
            .args(["--check", "--domain", &d])
            .args(&bin.args)
            .args(extra)
            .env("RUST_LOG", "warn")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        (out, err)
    };

    let bad = std::env::temp_dir().join(format!("{d}.toml"));
    std::fs::write(&bad, "[safety]\njoint_state_max_age_ms = 0\n").unwrap();
    let bad_arg = bad.display().to_string();
    let (out, err) = check(&["--config", &bad_arg]);
    let _ = std::fs::remove_file(&bad);
    assert!(!out.status.success(), "a bad config passed --check: {err}");
    assert!(
        err.contains(&bad_arg) && err.contains("safety.joint_state_max_age_ms"),
        "{err}"
    );

    let (out, err) = check(&["--clock", "lockstep", "--rate", "300"]);
    assert!(
        !out.status.success(),
        "300 Hz on 10 kHz ticks passed: {err}"
    );
    assert!(err.contains("rate 300 Hz"), "{err}");

    let (out, err) = check(&[]);
    assert!(out.status.success(), "good inputs failed --check: {err}");
    assert!(
        err.contains(&format!("{}: inputs valid", bin.name)),
        "{err}"
    );

    assert_eq!(
        watch.created(),
        Vec::<String>::new(),
        "--check created files of its domain"
    );
    assert_eq!(domain_files(&d), Vec::<String>::new());
    // the watch sees a file of the domain when there is one
    let probe = format!("{}probe", handarm_runtime::shm_prefix(&d));
    let path = std::path::Path::new("/dev/shm").join(&probe);
    std::fs::write(&path, b"").unwrap();
    let seen = watch.created();
    let _ = std::fs::remove_file(&path);
    assert_eq!(seen, vec![probe], "the /dev/shm watch is blind");
}

/// The house rule "no allocation in per-cycle calls" for the task `core`: 200 steps of the
/// law alone ([`LlcTask::step`] and [`LlcTask::command`]) in a kinematic loop from `q0`
/// toward `goal` allocate nothing; then 200 whole cycles through in-process ports (on a
/// domain named after `test`) allocate only what their two publishes do inside the runtime,
/// measured as one bare publish. Neither latches SAFE. `last` gets the outputs of the last
/// cycle, for the task's own checks.
pub fn assert_cycles_do_not_allocate<P, const N: usize>(
    test: &str,
    mut core: P::Task,
    freshness: Freshness,
    q0: SVector<f64, N>,
    goal: <P::Task as LlcTask>::Goal,
    last: impl FnOnce(&<P::Task as LlcTask>::Outputs),
) where
    P: KinematicPlant<N>,
{
    let zero = SVector::zeros();
    let mut health = Health::new();
    let mut q = q0;
    let before = allocations();
    for _ in 0..200 {
        let out = core.step(
            Some(P::joint_state(&q, &zero)),
            Some(goal),
            PERIOD_S,
            &mut health,
        );
        q += P::velocity(&core.command(&out)) * PERIOD_S;
    }
    assert_eq!(allocations() - before, 0, "the law part allocates");
    assert!(!health.is_safe());

    let rt = Runtime::new(&unique_domain(test), "test").unwrap();
    let topics = core.topics(rt.names());
    let mut llc = LlcShell::new(&rt, core, freshness).unwrap();
    let mut js_pub = rt.publisher(&topics.joint_state).unwrap();
    let mut goal_pub = rt.publisher(&topics.goal).unwrap();
    let js = P::joint_state(&q0, &zero);
    // The runtime's publish allocates inside iceoryx2's send (a runtime matter): measure one
    // bare publish, and require that the cycle, which publishes twice, adds nothing to it.
    let mut worst = 0;
    let mut per_publish = usize::MAX;
    for k in 0..200 {
        let t = tick(k, MS + k * PERIOD_NS);
        let a = allocations();
        js_pub.publish(t.t_ns - MS / 2, js).unwrap();
        per_publish = per_publish.min(allocations() - a);
        goal_pub.publish(t.t_ns - MS / 2, goal).unwrap();
        let b = allocations();
        llc.cycle(&t, &mut health).unwrap();
        // after warm-up cycles that may set up connections
        if k >= 3 {
            worst = worst.max(allocations() - b);
        }
    }
    assert!(
        per_publish <= 1,
        "a bare publish allocates {per_publish} times"
    );
    assert!(
        worst <= 2 * per_publish,
        "the cycle allocates {worst} times, its two publishes {}",
        2 * per_publish
    );
    assert!(!health.is_safe());
    last(llc.last().expect("outputs after 200 cycles"));
}

/// The per-cycle benches of the task `core`: `<name>/core_step`, the law's step alone on
/// `joints` and `goal`, and `<name>/cycle_through_ports`, the whole cycle (two input reads
/// and two publishes over in-process iceoryx2 ports of a fresh domain, the inputs published
/// before each cycle). The benched cycle must be the tracking one: panics if it latched SAFE.
pub fn bench_cycle<T: LlcTask>(
    c: &mut Criterion,
    name: &str,
    mut core: T,
    freshness: Freshness,
    joints: T::JointState,
    goal: T::Goal,
) {
    let mut health = Health::new();
    c.bench_function(&format!("{name}/core_step"), |b| {
        b.iter(|| {
            black_box(core.step(
                black_box(Some(joints)),
                black_box(Some(goal)),
                PERIOD_S,
                &mut health,
            ))
        })
    });

    let rt = Runtime::new(&unique_domain(&format!("{name}-bench")), "bench").unwrap();
    let topics = core.topics(rt.names());
    let mut llc = LlcShell::new(&rt, core, freshness).unwrap();
    let mut js_pub = rt.publisher(&topics.joint_state).unwrap();
    let mut goal_pub = rt.publisher(&topics.goal).unwrap();
    let mut k = 0u64;
    c.bench_function(&format!("{name}/cycle_through_ports"), |b| {
        b.iter(|| {
            k += 1;
            let t = tick(k, k * PERIOD_NS);
            js_pub.publish(t.t_ns, joints).unwrap();
            goal_pub.publish(t.t_ns, goal).unwrap();
            black_box(llc.cycle(&t, &mut health).unwrap())
        })
    });
    assert!(
        !health.is_safe(),
        "the benched cycle must be the tracking one"
    );
}
