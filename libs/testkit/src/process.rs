//! Helpers of the process tests: unique domains, a child that is killed when dropped, the
//! files a domain may leave in `/dev/shm` and `/tmp/iceoryx2`, and a watch on the files a
//! domain creates in `/dev/shm` (for what must create none).

use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// A domain no other test (in this or a parallel test process) uses.
pub fn unique_domain(test: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "t{}-{}-{test}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

pub use handarm_runtime::domain_files;

/// A child process, SIGKILLed and reaped when dropped so a failing test leaves nothing
/// running.
pub struct ChildGuard {
    child: Option<Child>,
    name: String,
}

impl ChildGuard {
    /// Spawns `exe` with `args` (stdout discarded, stderr inherited, RUST_LOG=warn).
    pub fn spawn(exe: &str, args: &[&str]) -> Self {
        let child = Command::new(exe)
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .env("RUST_LOG", "warn")
            .spawn()
            .unwrap_or_else(|e| panic!("spawn {exe}: {e}"));
        Self {
            child: Some(child),
            name: exe.rsplit('/').next().unwrap_or(exe).to_owned(),
        }
    }

    /// SIGTERM (orderly stop).
    pub fn term(&self) {
        if let Some(c) = &self.child {
            // SAFETY: a signal to our own child, by pid.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        }
    }

    /// Waits for the exit; panics after `timeout` (the guard then kills the child).
    pub fn wait(&mut self, timeout: Duration) -> ExitStatus {
        let deadline = Instant::now() + timeout;
        let child = self.child.as_mut().expect("child");
        loop {
            if let Some(st) = child.try_wait().expect("try_wait") {
                self.child = None;
                return st;
            }
            assert!(
                Instant::now() < deadline,
                "{} did not exit within {timeout:?}",
                self.name
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The files of one domain created in `/dev/shm` while it watches (inotify), so that a file
/// that came and went counts too: for a run that must create none.
pub struct ShmWatch {
    fd: i32,
    prefix: String,
}

impl ShmWatch {
    /// Starts watching `/dev/shm` for files of `domain`.
    pub fn new(domain: &str) -> Self {
        // SAFETY: plain syscalls on a descriptor this watch owns; the path is NUL-terminated.
        let fd = unsafe { libc::inotify_init1(libc::IN_NONBLOCK | libc::IN_CLOEXEC) };
        assert!(
            fd >= 0,
            "inotify_init1: {}",
            std::io::Error::last_os_error()
        );
        // SAFETY: as above.
        let wd = unsafe {
            libc::inotify_add_watch(
                fd,
                c"/dev/shm".as_ptr(),
                libc::IN_CREATE | libc::IN_MOVED_TO,
            )
        };
        assert!(
            wd >= 0,
            "inotify_add_watch /dev/shm: {}",
            std::io::Error::last_os_error()
        );
        Self {
            fd,
            prefix: handarm_runtime::shm_prefix(domain),
        }
    }

    /// The names of the domain's files created since the watch began or the last call, in
    /// order. Panics if the kernel dropped events (the queue overflowed).
    pub fn created(&mut self) -> Vec<String> {
        const HEADER: usize = std::mem::size_of::<libc::inotify_event>();
        let mut out = Vec::new();
        let mut buf = vec![0u8; 64 * 1024];
        loop {
            // SAFETY: reads into a buffer of `buf.len()` bytes this function owns.
            let n = unsafe { libc::read(self.fd, buf.as_mut_ptr().cast(), buf.len()) };
            if n < 0 {
                let e = std::io::Error::last_os_error();
                assert_eq!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock,
                    "reading the /dev/shm watch: {e}"
                );
                return out;
            }
            let events = &buf[..n as usize];
            let mut at = 0;
            while at + HEADER <= events.len() {
                // SAFETY: the kernel wrote a whole event header here; read without alignment.
                let ev: libc::inotify_event =
                    unsafe { std::ptr::read_unaligned(events[at..].as_ptr().cast()) };
                assert!(
                    ev.mask & libc::IN_Q_OVERFLOW == 0,
                    "the /dev/shm watch lost events"
                );
                let name = &events[at + HEADER..at + HEADER + ev.len as usize];
                let name = name.split(|&b| b == 0).next().unwrap_or_default();
                let name = String::from_utf8_lossy(name);
                if name.starts_with(&self.prefix) {
                    out.push(name.into_owned());
                }
                at += HEADER + ev.len as usize;
            }
        }
    }
}

impl Drop for ShmWatch {
    fn drop(&mut self) {
        // SAFETY: the descriptor is this watch's own, closed once.
        unsafe { libc::close(self.fd) };
    }
}
