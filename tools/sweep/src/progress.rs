//! Progress on stderr: on a terminal a bar redrawn in place (done/total, counts per verdict,
//! elapsed, ETA) with a line per finished run above it; otherwise one plain line per run.

use std::io::{IsTerminal as _, Write as _};
use std::time::Instant;

use crate::classify::Verdict;

/// The progress of a sweep.
#[derive(Debug)]
pub struct Progress {
    total: usize,
    done: usize,
    counts: [usize; 4],
    mismatches: usize,
    start: Instant,
    tty: bool,
    drawn: bool,
}

/// `1h02m03s`, `4m05s`, `6s`.
pub fn duration(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match (s / 3600, (s / 60) % 60, s % 60) {
        (0, 0, sec) => format!("{sec}s"),
        (0, m, sec) => format!("{m}m{sec:02}s"),
        (h, m, sec) => format!("{h}h{m:02}m{sec:02}s"),
    }
}

impl Progress {
    /// Progress over `total` runs; a bar when stderr is a terminal.
    pub fn new(total: usize) -> Progress {
        Progress {
            total,
            done: 0,
            counts: [0; 4],
            mismatches: 0,
            start: Instant::now(),
            tty: std::io::stderr().is_terminal(),
            drawn: false,
        }
    }

    fn counts_text(&self) -> String {
        let mut parts: Vec<String> = Verdict::ALL
            .iter()
            .zip(self.counts)
            .filter(|(_, n)| *n > 0)
            .map(|(v, n)| format!("{} {n}", v.as_str()))
            .collect();
        if self.mismatches > 0 {
            parts.push(format!("unexpected {}", self.mismatches));
        }
        parts.join(", ")
    }

    /// The bar's text: `[#####.....] 12/31 ok 8, refused 2 | running 2 | 3m12s, ETA 5m40s`.
    pub fn bar(&self, running: usize) -> String {
        const W: usize = 24;
        let filled = (self.done * W).checked_div(self.total).unwrap_or(W);
        let elapsed = self.start.elapsed().as_secs_f64();
        let eta = if self.done > 0 && self.done < self.total {
            format!(
                ", ETA {}",
                duration(elapsed / self.done as f64 * (self.total - self.done) as f64)
            )
        } else {
            String::new()
        };
        format!(
            "[{}{}] {}/{} {} | running {running} | {}{eta}",
            "#".repeat(filled),
            ".".repeat(W - filled),
            self.done,
            self.total,
            self.counts_text(),
            duration(elapsed)
        )
    }

    fn clear(&mut self) {
        if self.tty && self.drawn {
            let _ = write!(std::io::stderr(), "\r\x1b[K");
            self.drawn = false;
        }
    }

    /// A line for the person (a run started, a note), above the bar.
    pub fn line(&mut self, text: &str) {
        self.clear();
        let _ = writeln!(std::io::stderr(), "handarm-sweep: {text}");
    }

    /// A run ended with `verdict`; `matched` its expectation; `text` its line.
    pub fn finished(&mut self, verdict: Verdict, matched: bool, text: &str) {
        self.done += 1;
        let k = Verdict::ALL.iter().position(|v| *v == verdict).unwrap_or(3);
        self.counts[k] += 1;
        if !matched {
            self.mismatches += 1;
        }
        let line = format!("[{}/{}] {text}", self.done, self.total);
        self.line(&line);
    }

    /// Redraws the bar (a terminal only).
    pub fn tick(&mut self, running: usize) {
        if self.tty {
            let bar = self.bar(running);
            let _ = write!(std::io::stderr(), "\r\x1b[K{bar}");
            let _ = std::io::stderr().flush();
            self.drawn = true;
        }
    }

    /// Removes the bar before the closing lines.
    pub fn close(&mut self) {
        self.clear();
    }

    /// Elapsed wall time, s.
    pub fn elapsed_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }
}
