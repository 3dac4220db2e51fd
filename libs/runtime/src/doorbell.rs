//! The lockstep doorbell: the wake-ups and acks of a lockstep run as futex words in one
//! shared-memory file of the domain (`/dev/shm/hdm.<domain>.lockstep`).
//!
//! Why not iceoryx2 events: an iceoryx2 0.10 IPC event is a unix datagram socket, and each
//! timed wait costs five system calls (blocking mode, timeout, receive, and the drain), each
//! notify one more, and the master was woken once per ack. With ten participants and a 1 ms
//! tick that was most of a lockstep run's CPU time. Here a participant waits with one
//! `FUTEX_WAIT` on its own slot's word, the master rings each due participant with one
//! `FUTEX_WAKE`, and only the last ack of a tick wakes the master (a countdown word).
//! Registration and goodbyes still travel as `sim/ack` samples; the board only carries the
//! per-tick traffic.
//!
//! Layout (all words atomic, the file is created and sized by the master):
//!
//! | field | meaning |
//! |---|---|
//! | `magic` | [`MAGIC`]: layout version, written last at creation |
//! | `dt_ns` | the tick period, ns: a participant's tick k is at t_k = k dt (so it needs no clock sample) |
//! | `master_pid` | the master's process id (stale boards of dead masters are removed) |
//! | `pending` | acks still missing for the current tick; the master waits on it |
//! | `master_asleep` | 1 while the master sleeps on `pending` (else the last ack need not wake it) |
//! | `cpu` | the CPU the master runs on and its participants join (`u32::MAX`: none) |
//! | `slots[i].owner` | participant id holding slot i (0: free), written by the master |
//! | `slots[i].due` | tick the participant is due at, written before its wake |
//! | `slots[i].acked` | last tick the participant acked |
//! | `slots[i].wake` | futex word: the master increments it and wakes the participant |
//! | `slots[i].asleep` | 1 while the participant sleeps on `wake` (else the ring need not wake it) |
//!
//! A wake-up is a system call and, on a virtual machine, an inter-processor interrupt that
//! costs microseconds; the `asleep` words let a ring or ack skip it when its peer is awake
//! (still running, or spinning: [`Board::wait_acks`] may spin briefly before it sleeps).
//! Each side writes its `asleep` word before it re-reads the futex word, and the other side
//! changes the futex word before it reads `asleep` (all sequentially consistent), so at
//! least one of them sees the other: no wake-up is lost. A spin yields the CPU between polls
//! (`sched_yield`), since the peer it waits for may be queued on the same CPU.
//!
//! `cpu` is how a run keeps its hand-offs on one CPU (the `lockstep` module's *One CPU per
//! run*); [`cpus_of_other_runs`] reads it from every other live board, so that a new master
//! can take a CPU no other run uses.

use std::fs::OpenOptions;
use std::os::fd::AsRawFd;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::time::Duration;

use crate::RuntimeError;

/// Layout version of the board (`"hdmbell"` + version 3).
pub(crate) const MAGIC: u64 = 0x6864_6d62_656c_6c03;
/// Participants a lockstep run can have.
pub(crate) const SLOTS: usize = 32;
/// "Not yet" value of `due` and `acked`.
const NEVER: u64 = u64::MAX;
/// "None" value of `cpu`.
const NO_CPU: u32 = u32::MAX;

#[repr(C)]
struct Slot {
    owner: AtomicU64,
    due: AtomicU64,
    acked: AtomicU64,
    wake: AtomicU32,
    asleep: AtomicU32,
}

#[repr(C)]
struct Layout {
    magic: AtomicU64,
    dt_ns: AtomicU64,
    master_pid: AtomicU32,
    pending: AtomicU32,
    master_asleep: AtomicU32,
    cpu: AtomicU32,
    slots: [Slot; SLOTS],
}

/// The board file of `domain`.
pub(crate) fn board_path(domain: &str) -> PathBuf {
    PathBuf::from("/dev/shm").join(format!("{}lockstep", crate::shm_prefix(domain)))
}

/// A mapping of the board. The master's mapping removes the file when dropped.
pub(crate) struct Board {
    ptr: *mut Layout,
    path: PathBuf,
    owner: bool,
}

// SAFETY: the mapping belongs to the process, not to a thread, and every access through
// `ptr` is atomic.
unsafe impl Send for Board {}

impl std::fmt::Debug for Board {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Board")
            .field("path", &self.path)
            .field("owner", &self.owner)
            .finish()
    }
}

fn board_err(path: &std::path::Path, op: &'static str, e: impl std::fmt::Debug) -> RuntimeError {
    RuntimeError::io(&path.display().to_string(), op, e)
}

fn map(file: &std::fs::File, path: &std::path::Path) -> Result<*mut Layout, RuntimeError> {
    let len = std::mem::size_of::<Layout>();
    // SAFETY: a fresh shared read-write mapping of a file at least `len` long; the pointer is
    // only used through atomics (the layout is all atomics and padding).
    let p = unsafe {
        libc::mmap(
            std::ptr::null_mut(),
            len,
            libc::PROT_READ | libc::PROT_WRITE,
            libc::MAP_SHARED,
            file.as_raw_fd(),
            0,
        )
    };
    if p == libc::MAP_FAILED {
        return Err(board_err(path, "mmap", std::io::Error::last_os_error()));
    }
    Ok(p.cast())
}

impl Board {
    /// Creates (or takes over and resets) the board of `domain`, ticking every `dt_ns`: the
    /// lockstep master's side.
    pub(crate) fn create(domain: &str, dt_ns: u64) -> Result<Self, RuntimeError> {
        let path = board_path(domain);
        // A new file each run: a board left by a killed master may still be mapped by its
        // killed participants' zombies, so never reuse it in place.
        let _ = std::fs::remove_file(&path);
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(|e| board_err(&path, "create", e))?;
        file.set_len(std::mem::size_of::<Layout>() as u64)
            .map_err(|e| board_err(&path, "resize", e))?;
        let ptr = map(&file, &path)?;
        let board = Self {
            ptr,
            path,
            owner: true,
        };
        let l = board.layout();
        l.master_pid.store(std::process::id(), Ordering::Relaxed);
        l.dt_ns.store(dt_ns, Ordering::Relaxed);
        l.pending.store(0, Ordering::Relaxed);
        l.master_asleep.store(0, Ordering::Relaxed);
        l.cpu.store(NO_CPU, Ordering::Relaxed);
        for s in &l.slots {
            s.owner.store(0, Ordering::Relaxed);
            s.due.store(NEVER, Ordering::Relaxed);
            s.acked.store(NEVER, Ordering::Relaxed);
            s.wake.store(0, Ordering::Relaxed);
            s.asleep.store(0, Ordering::Relaxed);
        }
        l.magic.store(MAGIC, Ordering::Release);
        Ok(board)
    }

    /// Maps the board of `domain` if the master has created it (`None` before that).
    pub(crate) fn open(domain: &str) -> Result<Option<Self>, RuntimeError> {
        Self::open_path(board_path(domain))
    }

    fn open_path(path: PathBuf) -> Result<Option<Self>, RuntimeError> {
        let file = match OpenOptions::new().read(true).write(true).open(&path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(board_err(&path, "open", e)),
        };
        let len = file.metadata().map(|m| m.len()).unwrap_or(0);
        if len < std::mem::size_of::<Layout>() as u64 {
            return Ok(None); // still being created
        }
        let ptr = map(&file, &path)?;
        let board = Self {
            ptr,
            path,
            owner: false,
        };
        match board.layout().magic.load(Ordering::Acquire) {
            MAGIC => Ok(Some(board)),
            0 => Ok(None), // still being initialized
            other => Err(board_err(
                &board.path,
                "open",
                format!("unknown board layout {other:#x} (a binary of another version?)"),
            )),
        }
    }

    /// Whether the process that created the board is alive.
    fn master_alive(&self) -> bool {
        let pid = self.layout().master_pid.load(Ordering::Relaxed);
        // SAFETY: signal 0 only checks that the process exists.
        pid != 0 && unsafe { libc::kill(pid as libc::pid_t, 0) } == 0
    }

    fn layout(&self) -> &Layout {
        // SAFETY: `ptr` maps a whole `Layout` for the lifetime of `self`.
        unsafe { &*self.ptr }
    }

    /// The tick period, ns.
    pub(crate) fn dt_ns(&self) -> u64 {
        self.layout().dt_ns.load(Ordering::Relaxed)
    }

    /// Master: the CPU the run's lockstep threads share (`None`: they are not confined).
    /// Set before the first slot is assigned, so that a participant finding its slot sees it.
    pub(crate) fn set_cpu(&self, cpu: Option<u32>) {
        self.layout()
            .cpu
            .store(cpu.unwrap_or(NO_CPU), Ordering::Release);
    }

    /// The CPU the run's lockstep threads share, if the master chose one.
    pub(crate) fn cpu(&self) -> Option<u32> {
        let c = self.layout().cpu.load(Ordering::Acquire);
        (c != NO_CPU).then_some(c)
    }

    /// The slot the master gave participant `id`, if any.
    pub(crate) fn find(&self, id: u64) -> Option<usize> {
        self.layout()
            .slots
            .iter()
            .position(|s| s.owner.load(Ordering::Acquire) == id)
    }

    /// Master: gives a free slot to participant `id`.
    pub(crate) fn assign(&self, id: u64) -> Option<usize> {
        let l = self.layout();
        let i = l
            .slots
            .iter()
            .position(|s| s.owner.load(Ordering::Relaxed) == 0)?;
        let s = &l.slots[i];
        s.due.store(NEVER, Ordering::Relaxed);
        s.acked.store(NEVER, Ordering::Relaxed);
        s.owner.store(id, Ordering::Release);
        Some(i)
    }

    /// Master: frees slot `i`.
    pub(crate) fn release(&self, i: usize) {
        self.layout().slots[i].owner.store(0, Ordering::Release);
    }

    /// Master: `n` acks are expected for the tick about to be rung.
    pub(crate) fn expect(&self, n: u32) {
        self.layout().pending.store(n, Ordering::Release);
    }

    /// Master: marks slot `i` due at tick `k` and wakes its participant.
    pub(crate) fn ring(&self, i: usize, k: u64) {
        let s = &self.layout().slots[i];
        s.due.store(k, Ordering::Release);
        s.wake.fetch_add(1, Ordering::SeqCst);
        if s.asleep.load(Ordering::SeqCst) != 0 {
            futex_wake(&s.wake);
        }
    }

    /// Master: waits until every expected ack arrived or `wait` passed; true when all did.
    /// It first spins for up to `spin` (zero: not at all), which saves the sleep and the
    /// wake-up when the acks come within microseconds.
    pub(crate) fn wait_acks(&self, wait: Duration, spin: Duration) -> bool {
        let l = self.layout();
        let pending = &l.pending;
        if !spin.is_zero() {
            let t0 = std::time::Instant::now();
            loop {
                for _ in 0..64 {
                    if pending.load(Ordering::Acquire) == 0 {
                        return true;
                    }
                    std::hint::spin_loop();
                }
                if t0.elapsed() >= spin {
                    break;
                }
                yield_cpu();
            }
        }
        l.master_asleep.store(1, Ordering::SeqCst);
        let v = pending.load(Ordering::SeqCst);
        if v != 0 {
            futex_wait(pending, v, wait);
        }
        l.master_asleep.store(0, Ordering::Relaxed);
        pending.load(Ordering::Acquire) == 0
    }

    /// The last tick slot `i` acked (`None`: none yet).
    pub(crate) fn acked(&self, i: usize) -> Option<u64> {
        let a = self.layout().slots[i].acked.load(Ordering::Acquire);
        (a != NEVER).then_some(a)
    }

    /// Participant: the tick slot `i` is due at (`None`: not rung yet).
    pub(crate) fn due(&self, i: usize) -> Option<u64> {
        let d = self.layout().slots[i].due.load(Ordering::Acquire);
        (d != NEVER).then_some(d)
    }

    /// Participant: the current value of slot `i`'s wake word (read before checking for
    /// work, then passed to [`Board::sleep`], so that a ring in between is not missed).
    pub(crate) fn wake_word(&self, i: usize) -> u32 {
        self.layout().slots[i].wake.load(Ordering::Acquire)
    }

    /// Participant: sleeps until slot `i` is rung (its wake word differs from `seen`) or
    /// `wait` passed. It first spins for up to `spin` (zero: not at all), which saves the
    /// master a `FUTEX_WAKE` and the participant its wake-up latency when the ring comes
    /// within microseconds.
    pub(crate) fn sleep(&self, i: usize, seen: u32, wait: Duration, spin: Duration) {
        let s = &self.layout().slots[i];
        if !spin.is_zero() {
            let t0 = std::time::Instant::now();
            loop {
                for _ in 0..64 {
                    if s.wake.load(Ordering::Acquire) != seen {
                        return;
                    }
                    std::hint::spin_loop();
                }
                if t0.elapsed() >= spin.min(wait) {
                    break;
                }
                yield_cpu();
            }
        }
        s.asleep.store(1, Ordering::SeqCst);
        if s.wake.load(Ordering::SeqCst) == seen {
            futex_wait(&s.wake, seen, wait);
        }
        s.asleep.store(0, Ordering::Relaxed);
    }

    /// Participant: acks tick `k` on slot `i`; the last ack of the tick wakes the master.
    /// An ack for a tick the slot is not due at is ignored (returns false).
    pub(crate) fn ack(&self, i: usize, k: u64) -> bool {
        let l = self.layout();
        let s = &l.slots[i];
        if s.due.load(Ordering::Acquire) != k || s.acked.load(Ordering::Relaxed) == k {
            return false;
        }
        s.acked.store(k, Ordering::Release);
        if l.pending.fetch_sub(1, Ordering::SeqCst) == 1
            && l.master_asleep.load(Ordering::SeqCst) != 0
        {
            futex_wake(&l.pending);
        }
        true
    }
}

impl Drop for Board {
    fn drop(&mut self) {
        // SAFETY: the mapping made in `map`, not used after this.
        unsafe { libc::munmap(self.ptr.cast(), std::mem::size_of::<Layout>()) };
        if self.owner {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// The CPUs that the other live lockstep runs of the machine (every board in `/dev/shm`
/// but `domain`'s, whose master is alive) confine themselves to, one entry per run: a new
/// master picks a CPU no other run uses, so that runs side by side do not share one.
pub(crate) fn cpus_of_other_runs(domain: &str) -> Vec<u32> {
    let own = board_path(domain);
    // a board's file name around its domain
    let pattern = format!("{}lockstep", crate::shm_prefix("\0"));
    let (head, tail) = pattern.split_once('\0').unwrap_or((&pattern, ""));
    let Ok(dir) = std::fs::read_dir("/dev/shm") else {
        return Vec::new();
    };
    dir.flatten()
        .map(|e| e.path())
        .filter(|p| {
            p != &own
                && p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                    n.len() > head.len() + tail.len() && n.starts_with(head) && n.ends_with(tail)
                })
        })
        .filter_map(|p| Board::open_path(p).ok().flatten())
        .filter(|b| b.master_alive())
        .filter_map(|b| b.cpu())
        .collect()
}

/// Removes the board of `domain` if its master is dead (after a `kill -9` of plant-sim);
/// true when a file was removed.
pub(crate) fn remove_stale(domain: &str) -> bool {
    let path = board_path(domain);
    let Ok(Some(board)) = Board::open(domain) else {
        // an unreadable or half-created board of a dead master: remove it only if old
        return match std::fs::metadata(&path).and_then(|m| m.modified()) {
            Ok(t) if t.elapsed().is_ok_and(|e| e > Duration::from_secs(5)) => {
                std::fs::remove_file(&path).is_ok()
            }
            _ => false,
        };
    };
    let alive = board.master_alive();
    drop(board);
    !alive && std::fs::remove_file(&path).is_ok()
}

/// Lets a thread runnable on this CPU run (a spinner sharing its CPU with the peer it waits
/// for would otherwise hold the CPU that peer needs); returns at once when there is none.
fn yield_cpu() {
    // SAFETY: no arguments.
    unsafe { libc::sched_yield() };
}

fn futex_wait(word: &AtomicU32, expected: u32, wait: Duration) {
    let ts = libc::timespec {
        tv_sec: wait.as_secs() as libc::time_t,
        tv_nsec: wait.subsec_nanos() as libc::c_long,
    };
    // SAFETY: `word` is a live, aligned u32 in a shared mapping; the kernel only reads it.
    // EINTR, EAGAIN (the word changed) and ETIMEDOUT all mean "look again", so the result
    // is not needed.
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAIT,
            expected,
            &ts as *const libc::timespec,
            std::ptr::null::<u32>(),
            0u32,
        );
    }
}

fn futex_wake(word: &AtomicU32) {
    // SAFETY: as in `futex_wait`; wakes every waiter on the word (at most one per slot).
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAKE,
            i32::MAX,
            std::ptr::null::<libc::timespec>(),
            std::ptr::null::<u32>(),
            0u32,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn domain(tag: &str) -> String {
        format!("bell-{tag}-{}", std::process::id())
    }

    #[test]
    fn layout_is_what_the_docs_say() {
        assert_eq!(std::mem::size_of::<Slot>(), 32);
        assert_eq!(std::mem::size_of::<Layout>(), 32 + 32 * SLOTS);
    }

    #[test]
    fn a_ring_wakes_the_participant_and_the_last_ack_wakes_the_master() {
        let d = domain("ring");
        let master = Board::create(&d, 1_000_000).unwrap();
        let a = master.assign(11).unwrap();
        let b = master.assign(22).unwrap();
        let part = Board::open(&d).unwrap().expect("board exists");
        assert_eq!(part.find(22), Some(b));
        assert_eq!(part.dt_ns(), 1_000_000);
        let seen = part.wake_word(a);
        let t = std::thread::spawn(move || {
            part.sleep(a, seen, Duration::from_secs(5), Duration::ZERO);
            let due = part.due(a).unwrap();
            assert!(part.ack(a, due));
            assert!(
                !part.ack(a, due),
                "a second ack of the same tick is ignored"
            );
            assert!(
                !part.ack(b, due + 1),
                "an ack for a tick not due is ignored"
            );
            assert!(part.ack(b, due));
        });
        master.expect(2);
        master.ring(a, 7);
        master.ring(b, 7);
        let mut all = false;
        for _ in 0..500 {
            if master.wait_acks(Duration::from_millis(10), Duration::ZERO) {
                all = true;
                break;
            }
        }
        t.join().unwrap();
        assert!(all);
        assert_eq!(master.acked(a), Some(7));
        assert_eq!(master.acked(b), Some(7));
        let path = board_path(&d);
        drop(master);
        assert!(!path.exists(), "the master removes the board");
    }

    #[test]
    fn a_spinning_participant_sees_the_ring_and_sleeps_when_none_comes() {
        let d = domain("spin");
        let master = Board::create(&d, 1_000_000).unwrap();
        let a = master.assign(3).unwrap();
        let part = Board::open(&d).unwrap().expect("board exists");
        // no ring: the spin ends, then the sleep times out
        let seen = part.wake_word(a);
        let t0 = std::time::Instant::now();
        part.sleep(a, seen, Duration::from_millis(20), Duration::from_millis(2));
        assert!(t0.elapsed() >= Duration::from_millis(2));
        assert_eq!(part.due(a), None);
        // a ring inside the spin ends it (well before the 10 s spin would)
        let seen = part.wake_word(a);
        let t = std::thread::spawn(move || {
            let t0 = std::time::Instant::now();
            part.sleep(a, seen, Duration::from_secs(20), Duration::from_secs(10));
            (t0.elapsed(), part.due(a))
        });
        std::thread::sleep(Duration::from_millis(20));
        master.expect(1);
        master.ring(a, 4);
        let (took, due) = t.join().unwrap();
        assert_eq!(due, Some(4));
        assert!(
            took < Duration::from_secs(5),
            "the spin missed the ring: {took:?}"
        );
    }

    #[test]
    fn a_new_master_sees_the_cpus_of_other_live_runs_only() {
        let (a, b, dead) = (domain("cpu-a"), domain("cpu-b"), domain("cpu-dead"));
        // CPU numbers no real run uses, so that runs of other tests do not interfere
        let board_a = Board::create(&a, 1_000_000).unwrap();
        board_a.set_cpu(Some(9001));
        assert_eq!(board_a.cpu(), Some(9001));
        let board_dead = Board::create(&dead, 1_000_000).unwrap();
        board_dead.set_cpu(Some(9002));
        board_dead
            .layout()
            .master_pid
            .store(u32::MAX - 1, Ordering::Relaxed);
        let board_b = Board::create(&b, 1_000_000).unwrap();
        assert_eq!(board_b.cpu(), None, "a new board names no CPU");
        let seen_by_b = cpus_of_other_runs(&b);
        assert!(seen_by_b.contains(&9001), "{seen_by_b:?}");
        assert!(
            !seen_by_b.contains(&9002),
            "a dead master's run: {seen_by_b:?}"
        );
        board_b.set_cpu(Some(9003));
        let seen_by_a = cpus_of_other_runs(&a);
        assert!(
            seen_by_a.contains(&9003) && !seen_by_a.contains(&9001),
            "its own board is not another run: {seen_by_a:?}"
        );
    }

    #[test]
    fn a_missing_ack_times_out_and_a_stale_board_is_removed() {
        let d = domain("stale");
        let master = Board::create(&d, 1_000_000).unwrap();
        let a = master.assign(5).unwrap();
        master.expect(1);
        master.ring(a, 0);
        assert!(!master.wait_acks(Duration::from_millis(5), Duration::ZERO));
        assert!(!master.wait_acks(Duration::from_millis(1), Duration::from_micros(200)));
        assert_eq!(master.acked(a), None);
        // a board whose master is alive stays
        assert!(!remove_stale(&d));
        // fake a dead master
        master
            .layout()
            .master_pid
            .store(u32::MAX - 1, Ordering::Relaxed);
        assert!(remove_stale(&d));
        assert!(!board_path(&d).exists());
        assert!(Board::open(&d).unwrap().is_none());
    }
}
