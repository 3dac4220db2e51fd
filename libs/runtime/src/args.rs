//! The command-line arguments every handarm binary shares (`#[command(flatten)]` them).

use crate::{ClockMode, RuntimeError};
use std::time::Duration;

/// Log output format (`--log-format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object per line.
    Json,
}

/// Shared arguments of every handarm process.
///
/// ```
/// use clap::Parser;
/// #[derive(Parser)]
/// struct Cli {
///     #[command(flatten)]
///     rt: handarm_runtime::Args,
///     #[arg(long)]
///     finger: usize,
/// }
/// let cli = Cli::parse_from(["llc-finger", "--finger", "2", "--clock", "lockstep", "--rate", "500"]);
/// assert_eq!(cli.rt.rate, Some(500.0));
/// ```
#[derive(Debug, Clone, PartialEq, clap::Args)]
pub struct Args {
    /// Domain of this run: prefixes every service name and the shared-memory files, so that
    /// concurrent runs never see each other.
    #[arg(long, default_value = handarm_msgs::ServiceNames::DEFAULT_DOMAIN)]
    pub domain: String,
    /// Clock mode: absolute real-time deadlines, or lockstep simulated time from plant-sim.
    #[arg(long, value_enum, default_value_t = ClockMode::Realtime)]
    pub clock: ClockMode,
    /// Cycle rate, Hz (each binary has its own default, see docs/DESIGN.md).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Lockstep tick rate of plant-sim's clock, Hz; every process's rate must divide it.
    #[arg(long, default_value_t = 10_000.0)]
    pub tick_rate: f64,
    /// Lockstep: wall-clock timeout for an ack (master) or a clock tick (participant), ms. Past
    /// it the run fails naming who is missing; it never hangs.
    #[arg(long, default_value_t = 5_000)]
    pub lockstep_timeout_ms: u64,
    /// Ask for SCHED_FIFO, mlockall and CPU affinity; warn and go on where refused.
    #[arg(long)]
    pub rt: bool,
    /// SCHED_FIFO priority with --rt.
    #[arg(long, default_value_t = 50)]
    pub rt_priority: i32,
    /// CPU to pin to with --rt (none: no pinning).
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Log format; the filter comes from RUST_LOG (default `info`).
    #[arg(long, value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
    /// Load and validate every input (files, rates, limits), say so and exit 0 without
    /// joining the domain: nothing is created, nothing moves. The launcher runs every process
    /// this way before it starts any.
    #[arg(long)]
    pub check: bool,
}

impl Args {
    /// Defaults for `domain` (as from the command line with no flags), e.g. for tests.
    pub fn with_domain(domain: &str) -> Self {
        Self {
            domain: domain.to_owned(),
            clock: ClockMode::Realtime,
            rate: None,
            tick_rate: 10_000.0,
            lockstep_timeout_ms: 5_000,
            rt: false,
            rt_priority: 50,
            cpu: None,
            log_format: LogFormat::Text,
            check: false,
        }
    }

    /// `--rate`, or `default_hz` when not given.
    pub fn rate_or(&self, default_hz: f64) -> f64 {
        self.rate.unwrap_or(default_hz)
    }

    /// The lockstep wall-clock timeout.
    pub fn lockstep_timeout(&self) -> Duration {
        Duration::from_millis(self.lockstep_timeout_ms)
    }

    /// Period of a process at `rate_hz` in lockstep ticks: `tick_rate / rate`, which must be a
    /// whole number >= 1.
    pub fn period_ticks(&self, rate_hz: f64) -> Result<u32, RuntimeError> {
        let err = RuntimeError::Rate {
            rate_hz,
            tick_rate_hz: self.tick_rate,
        };
        if !(rate_hz > 0.0 && self.tick_rate > 0.0 && rate_hz.is_finite()) {
            return Err(err);
        }
        let ratio = self.tick_rate / rate_hz;
        let n = ratio.round();
        if n < 1.0 || (ratio - n).abs() > 1e-9 * ratio || n > u32::MAX as f64 {
            return Err(err);
        }
        Ok(n as u32)
    }

    /// Lockstep tick length, ns.
    pub fn tick_ns(&self) -> u64 {
        (1e9 / self.tick_rate).round() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        rt: Args,
    }

    #[test]
    fn parses_every_shared_flag() {
        let c = Cli::parse_from([
            "x",
            "--domain",
            "t1",
            "--clock",
            "lockstep",
            "--rate",
            "1000",
            "--rt",
            "--cpu",
            "1",
            "--log-format",
            "json",
            "--tick-rate",
            "2000",
            "--lockstep-timeout-ms",
            "300",
        ]);
        assert_eq!(c.rt.domain, "t1");
        assert_eq!(c.rt.clock, ClockMode::Lockstep);
        assert_eq!(c.rt.rate, Some(1000.0));
        assert!(c.rt.rt);
        assert_eq!(c.rt.cpu, Some(1));
        assert_eq!(c.rt.log_format, LogFormat::Json);
        assert_eq!(c.rt.period_ticks(1000.0).unwrap(), 2);
        assert_eq!(c.rt.lockstep_timeout(), Duration::from_millis(300));
        let d = Cli::parse_from(["x"]);
        assert_eq!(d.rt, Args::with_domain("handarm"));
    }

    #[test]
    fn period_ticks_must_be_whole() {
        let a = Args::with_domain("d");
        assert_eq!(a.period_ticks(500.0).unwrap(), 20);
        assert_eq!(a.period_ticks(10_000.0).unwrap(), 1);
        assert_eq!(a.tick_ns(), 100_000);
        assert!(a.period_ticks(300.0).is_err());
        assert!(a.period_ticks(20_000.0).is_err());
        assert!(a.period_ticks(0.0).is_err());
        assert!(a.period_ticks(f64::NAN).is_err());
    }
}
