//! `handarm-report RUN.mcap [--out DIR]`: the thesis plots and report.md of one run.

use clap::Parser;
use std::io::Write as _;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args = handarm_report::Args::parse();
    match handarm_report::run(&args) {
        Ok(written) => {
            // a closed stdout (`| head`) drops the list instead of panicking
            let mut out = std::io::stdout().lock();
            for p in &written.files {
                let _ = writeln!(out, "{}", p.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            let code = e.exit_code();
            let _ = writeln!(
                std::io::stderr(),
                "handarm-report: {:#}",
                anyhow::Error::from(e)
            );
            ExitCode::from(code)
        }
    }
}
