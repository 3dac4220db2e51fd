//! Helpers shared by the runtime's integration tests.
#![allow(dead_code, unreachable_pub)]

use std::io::{BufRead, BufReader};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A domain no other test (in this or a parallel test process) uses.
pub fn unique_domain(test: &str) -> String {
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let test: String = test
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .take(24)
        .collect();
    format!("t{}-{}-{}", std::process::id(), n, test)
}

pub use handarm_runtime::domain_files;

/// A child process that is killed (SIGKILL) and reaped when dropped, so a failing test
/// leaves nothing running. Its stdout lines arrive on a channel.
pub struct ChildGuard {
    pub child: Option<Child>,
    lines: mpsc::Receiver<String>,
    pub name: String,
}

impl ChildGuard {
    /// Spawns the runtime probe with `args`.
    pub fn probe(name: &str, args: &[&str]) -> Self {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_runtime-probe"));
        cmd.args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .env("RUST_LOG", "warn");
        let mut child = cmd.spawn().expect("spawn runtime-probe");
        let stdout: ChildStdout = child.stdout.take().expect("stdout");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Self {
            child: Some(child),
            lines: rx,
            name: name.to_owned(),
        }
    }

    /// The next stdout line, or panic after `timeout`.
    pub fn line(&self, timeout: Duration) -> String {
        self.lines
            .recv_timeout(timeout)
            .unwrap_or_else(|e| panic!("{}: no line within {timeout:?}: {e}", self.name))
    }

    /// Reads lines until one starts with `prefix`; panics after `timeout`.
    pub fn wait_for(&self, prefix: &str, timeout: Duration) -> String {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let l = self.lines.recv_timeout(left).unwrap_or_else(|e| {
                panic!("{}: no {prefix:?} line within {timeout:?}: {e}", self.name)
            });
            if l.starts_with(prefix) {
                return l;
            }
        }
    }

    /// Every remaining line until the child closes stdout (or `timeout`).
    pub fn rest(&self, timeout: Duration) -> Vec<String> {
        let deadline = Instant::now() + timeout;
        let mut out = Vec::new();
        while let Ok(l) = self
            .lines
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
        {
            out.push(l);
        }
        out
    }

    /// Waits for the child to exit; panics after `timeout` (the guard then kills it).
    pub fn wait(&mut self, timeout: Duration) -> std::process::ExitStatus {
        let deadline = Instant::now() + timeout;
        let child = self.child.as_mut().expect("child");
        loop {
            if let Some(st) = child.try_wait().expect("try_wait") {
                self.child = None;
                return st;
            }
            if Instant::now() > deadline {
                panic!("{} did not exit within {timeout:?}", self.name);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// SIGKILL now and reap.
    pub fn kill9(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// SIGTERM (orderly stop).
    pub fn term(&self) {
        if let Some(c) = &self.child {
            // SAFETY: sending a signal to our own child by pid.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        }
    }
}

impl Drop for ChildGuard {
    /// SIGTERM, up to 2 s for an orderly exit, then SIGKILL.
    fn drop(&mut self) {
        if let Some(c) = self.child.as_mut() {
            // SAFETY: sending a signal to our own child by pid.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
            let deadline = Instant::now() + Duration::from_secs(2);
            while Instant::now() < deadline {
                if let Ok(Some(_)) = c.try_wait() {
                    self.child = None;
                    return;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        self.kill9();
    }
}

/// A test's domain: cleaned of dead nodes' resources when dropped (declare it before the
/// children, so that it drops after them).
pub struct Domain(pub String);

impl Domain {
    /// A fresh unique domain for `test`.
    pub fn new(test: &str) -> Self {
        Self(unique_domain(test))
    }
}

impl std::ops::Deref for Domain {
    type Target = str;
    fn deref(&self) -> &str {
        &self.0
    }
}

impl Drop for Domain {
    fn drop(&mut self) {
        let _ = handarm_runtime::clean_domain(&self.0);
    }
}
