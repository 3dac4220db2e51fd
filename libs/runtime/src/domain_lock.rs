//! The domain lock: which handarm processes are in a domain, so that the domain's shared
//! files are removed only by the provably last one.
//!
//! iceoryx2 keeps a node counter per domain (its global management segment, a file in
//! `/dev/shm`) that outlives every node. Its removal is sound only when no other process uses
//! the domain; listing the domain's nodes cannot prove that (a process may be creating its
//! node between the listing and the removal). So every [`Runtime`](crate::Runtime) holds a
//! shared `flock` on `/dev/shm/hdm.<domain>.domain-lock` for its whole life, taken before its
//! node exists, and whoever wants to remove the domain's files takes the lock exclusively
//! without waiting: it succeeds only when no other process holds it, i.e. when the remover is
//! alone, and while it holds it no process can join. The kernel releases a killed process's
//! lock, so a dead process never blocks the cleanup.
//!
//! The lock file itself goes last, under the exclusive lock. A joiner that opened the file
//! just before it was unlinked finds, once it holds its shared lock, that the path no longer
//! names its file, and opens the new one (the usual lock-file protocol). Processes that use
//! the domain without this crate (e.g. a foreign iceoryx2 client) are outside the contract.

use std::fs::{File, OpenOptions};
use std::os::fd::AsRawFd;
use std::os::unix::fs::MetadataExt;
use std::path::PathBuf;

use crate::RuntimeError;

/// The lock file of `domain`.
pub(crate) fn lock_path(domain: &str) -> PathBuf {
    PathBuf::from("/dev/shm").join(format!("{}domain-lock", crate::shm_prefix(domain)))
}

/// A handle on the domain lock file (shared or exclusive, per how it was taken).
#[derive(Debug)]
pub(crate) struct DomainLock {
    file: File,
    path: PathBuf,
}

fn flock(file: &File, op: libc::c_int) -> std::io::Result<()> {
    loop {
        // SAFETY: `file` is an open descriptor for the whole call; flock has no other
        // memory effects.
        let r = unsafe { libc::flock(file.as_raw_fd(), op) };
        if r == 0 {
            return Ok(());
        }
        let e = std::io::Error::last_os_error();
        if e.kind() != std::io::ErrorKind::Interrupted {
            return Err(e);
        }
    }
}

impl DomainLock {
    /// Opens (creating it if needed) and locks the domain's lock file with `op`
    /// (`LOCK_SH`, or `LOCK_EX | LOCK_NB`), retrying while a remover unlinks it under us.
    /// `Ok(None)`: `LOCK_NB` and another process holds the lock.
    fn take(domain: &str, op: libc::c_int) -> Result<Option<Self>, RuntimeError> {
        let path = lock_path(domain);
        Ok(match lock_file(&path, op)? {
            Taken::Locked(file) => Some(Self { file, path }),
            Taken::Busy(_) => None,
        })
    }

    /// Joins the domain: a shared lock, held until the handle is dropped or
    /// [`DomainLock::leave`] is called. Waits while a remover holds the lock (microseconds).
    pub(crate) fn join(domain: &str) -> Result<Self, RuntimeError> {
        Self::take(domain, libc::LOCK_SH)?.ok_or_else(|| RuntimeError::DomainLock {
            path: lock_path(domain).display().to_string(),
            what: "flock: a blocking shared lock reported WouldBlock".into(),
        })
    }

    /// The exclusive lock, if no other process holds the domain lock now.
    pub(crate) fn alone(domain: &str) -> Result<Option<Self>, RuntimeError> {
        Self::take(domain, libc::LOCK_EX | libc::LOCK_NB)
    }

    /// Leaves the domain: if this process is the last in it, runs `clean` (remove the
    /// domain's shared files) and removes the lock file, all under the exclusive lock.
    /// Returns whether it was the last.
    pub(crate) fn leave(self, clean: impl FnOnce()) -> bool {
        // converting our shared lock: it succeeds only if nobody else holds one
        if flock(&self.file, libc::LOCK_EX | libc::LOCK_NB).is_err() {
            return false;
        }
        self.clean_and_remove(clean);
        true
    }

    /// Under the exclusive lock: runs `clean`, then removes the lock file.
    pub(crate) fn clean_and_remove(self, clean: impl FnOnce()) {
        clean();
        let _ = std::fs::remove_file(&self.path);
        // dropping `file` releases the lock; a joiner blocked on the unlinked file retries
    }
}

/// The environment variable in which `handarm-launch` passes its pid to its children: a
/// process whose domain is held by a launcher joins it only if that launcher is its own.
pub const LAUNCHER_PID_ENV: &str = "HANDARM_LAUNCHER_PID";

/// The launcher lock file of `domain`.
pub(crate) fn launcher_lock_path(domain: &str) -> PathBuf {
    PathBuf::from("/dev/shm").join(format!("{}launcher-lock", crate::shm_prefix(domain)))
}

/// The pid written in a launcher lock file (waits briefly while a new holder writes it).
fn read_pid(file: &File) -> u32 {
    use std::io::{Read, Seek};
    for _ in 0..20 {
        let mut text = String::new();
        let mut f = file;
        if f.rewind().is_ok()
            && f.read_to_string(&mut text).is_ok()
            && let Ok(pid) = text.trim().parse::<u32>()
        {
            return pid;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    0
}

/// The domain guard: one launcher per domain. `handarm-launch` holds an exclusive `flock`
/// on `/dev/shm/hdm.<domain>.launcher-lock`, with its pid written in it, for its whole
/// life; a second launcher cannot take it and is refused naming the first one's pid, and
/// every [`Runtime`](crate::Runtime) refuses a domain whose launcher lock is held by a
/// launcher other than the one in its [`LAUNCHER_PID_ENV`] (see [`check_launcher`]).
/// The file goes when the launcher drops the lock; a killed launcher's file is removed by
/// the domain's last process, or taken over by the next launcher.
#[derive(Debug)]
pub struct LauncherLock {
    file: File,
    path: PathBuf,
}

impl LauncherLock {
    /// Takes the launcher lock of `domain` without waiting: fails with
    /// [`RuntimeError::DomainInUse`] naming the running launcher's pid if another holds it.
    pub fn acquire(domain: &str) -> Result<LauncherLock, RuntimeError> {
        handarm_msgs::ServiceNames::new(domain)?;
        let path = launcher_lock_path(domain);
        let file = match lock_file(&path, libc::LOCK_EX | libc::LOCK_NB)? {
            Taken::Locked(file) => file,
            Taken::Busy(file) => {
                return Err(RuntimeError::DomainInUse {
                    domain: domain.to_owned(),
                    launcher_pid: read_pid(&file),
                    path: path.display().to_string(),
                });
            }
        };
        use std::io::Write;
        let mut f = &file;
        f.set_len(0)
            .and_then(|()| writeln!(f, "{}", std::process::id()))
            .map_err(|e| RuntimeError::DomainLock {
                path: path.display().to_string(),
                what: format!("write pid: {e}"),
            })?;
        Ok(LauncherLock { file, path })
    }
}

/// What [`lock_file`] got.
enum Taken {
    /// the lock, on the file the path names now
    Locked(File),
    /// `LOCK_NB` and another process holds the lock (the file is open, unlocked)
    Busy(File),
}

/// Opens (creating it if needed) and locks `path` with `op` (`LOCK_SH`, `LOCK_EX`, with or
/// without `LOCK_NB`), retrying while a remover unlinks it under us: a lock held on a file
/// the path no longer names would guard nothing.
fn lock_file(path: &std::path::Path, op: libc::c_int) -> Result<Taken, RuntimeError> {
    let err = |what: String| RuntimeError::DomainLock {
        path: path.display().to_string(),
        what,
    };
    loop {
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(|e| err(format!("open: {e}")))?;
        match flock(&file, op) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(Taken::Busy(file)),
            Err(e) => return Err(err(format!("flock: {e}"))),
        }
        if same_file(&file, path) {
            return Ok(Taken::Locked(file));
        }
        // unlinked (or replaced) by a remover between our open and our lock: again
    }
}

impl Drop for LauncherLock {
    /// Removes the file while still holding the lock (a launcher that opened it meanwhile
    /// sees, once it holds it, that the path no longer names it, and makes a new one).
    fn drop(&mut self) {
        if same_file(&self.file, &self.path) {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

fn same_file(file: &File, path: &std::path::Path) -> bool {
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
        _ => false,
    }
}

/// The domain guard's check for a process joining `domain`: refused
/// ([`RuntimeError::DomainInUse`]) when a launcher holds the domain's launcher lock and it is
/// neither this process nor the launcher named by [`LAUNCHER_PID_ENV`]. A domain without a
/// live launcher is open to anyone.
pub fn check_launcher(domain: &str) -> Result<(), RuntimeError> {
    let path = launcher_lock_path(domain);
    let Ok(file) = File::open(&path) else {
        return Ok(());
    };
    match flock(&file, libc::LOCK_SH | libc::LOCK_NB) {
        // a file left by a killed launcher: nobody holds it
        Ok(()) => return Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
        Err(_) => return Ok(()),
    }
    let pid = read_pid(&file);
    let own = std::env::var(LAUNCHER_PID_ENV)
        .ok()
        .and_then(|v| v.trim().parse::<u32>().ok());
    if pid == std::process::id() || (pid != 0 && own == Some(pid)) {
        return Ok(());
    }
    Err(RuntimeError::DomainInUse {
        domain: domain.to_owned(),
        launcher_pid: pid,
        path: path.display().to_string(),
    })
}

/// Removes the launcher lock file of `domain` if no launcher holds it (a killed launcher's).
pub(crate) fn remove_stale_launcher_lock(domain: &str) {
    let path = launcher_lock_path(domain);
    let Ok(file) = OpenOptions::new().read(true).write(true).open(&path) else {
        return;
    };
    if flock(&file, libc::LOCK_EX | libc::LOCK_NB).is_ok() && same_file(&file, &path) {
        let _ = std::fs::remove_file(&path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn domain(tag: &str) -> String {
        format!("dlock-{tag}-{}", std::process::id())
    }

    #[test]
    fn a_domain_with_a_member_is_not_alone() {
        // two open descriptions conflict even within one process, as two processes do
        let d = domain("member");
        let member = DomainLock::join(&d).unwrap();
        assert!(DomainLock::alone(&d).unwrap().is_none());
        drop(member);
        let last = DomainLock::alone(&d)
            .unwrap()
            .expect("alone once the member left");
        let mut cleaned = false;
        last.clean_and_remove(|| cleaned = true);
        assert!(cleaned);
        assert!(!lock_path(&d).exists(), "the lock file goes last");
    }

    #[test]
    fn only_the_last_to_leave_cleans_the_domain() {
        let d = domain("last");
        let a = DomainLock::join(&d).unwrap();
        let b = DomainLock::join(&d).unwrap();
        let mut runs = 0;
        assert!(!a.leave(|| runs += 1), "b is still in the domain");
        assert_eq!(runs, 0);
        assert!(lock_path(&d).exists());
        assert!(b.leave(|| runs += 1));
        assert_eq!(runs, 1);
        assert!(!lock_path(&d).exists());
    }

    #[test]
    fn a_joiner_waiting_on_a_removed_lock_file_joins_the_new_one() {
        let d = domain("race");
        let remover = DomainLock::alone(&d).unwrap().expect("nobody else");
        let d2 = d.clone();
        let joiner = std::thread::spawn(move || DomainLock::join(&d2).unwrap());
        // the joiner (usually) opens the file and blocks on its shared lock behind the
        // remover; if it comes late it makes the new file itself: either way it must end up
        // holding the file that the path names
        std::thread::sleep(std::time::Duration::from_millis(50));
        remover.clean_and_remove(|| {});
        let joined = joiner.join().unwrap();
        let on_disk = std::fs::metadata(lock_path(&d)).expect("the joiner made a new file");
        assert_eq!(on_disk.ino(), joined.file.metadata().unwrap().ino());
        assert!(
            DomainLock::alone(&d).unwrap().is_none(),
            "the joiner holds the new file"
        );
        assert!(joined.leave(|| {}));
        assert!(!lock_path(&d).exists());
    }

    #[test]
    fn a_second_launcher_is_refused_naming_the_first_ones_pid() {
        let d = domain("launcher");
        let first = LauncherLock::acquire(&d).unwrap();
        let err = LauncherLock::acquire(&d).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains(&format!("pid {}", std::process::id())) && msg.contains(&d),
            "{msg}"
        );
        // the launcher itself may join its domain
        check_launcher(&d).unwrap();
        drop(first);
        assert!(
            !launcher_lock_path(&d).exists(),
            "the lock file goes with its lock"
        );
        check_launcher(&d).unwrap();
        let again = LauncherLock::acquire(&d).expect("free once the first one left");
        drop(again);
    }

    #[test]
    fn a_launcher_lock_left_by_a_dead_launcher_is_free_and_removable() {
        let d = domain("stale");
        std::fs::write(launcher_lock_path(&d), "4194303\n").unwrap();
        check_launcher(&d).expect("nobody holds the file");
        remove_stale_launcher_lock(&d);
        assert!(!launcher_lock_path(&d).exists());
    }
}
