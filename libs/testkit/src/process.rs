//! Helpers of the process tests: unique domains, a child that is killed when dropped, the
//! files a domain may leave in `/dev/shm` and `/tmp/iceoryx2`.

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
