//! `handarm-launch LAUNCH_FILE`: start, supervise and stop a handarm process set.
//!
//! Exit codes: see [`handarm_launch::exit`].

use std::process::ExitCode;

use clap::Parser;
use handarm_launch::{Ended, lib_main, say};

fn main() -> ExitCode {
    let code = match lib_main(handarm_launch::Cli::parse()) {
        Ok(mut report) => {
            if let Some(e) = report.error.take() {
                say!("error: {:#}", anyhow::Error::new(e));
            }
            match report.ended {
                Ended::StoppedBySignal => say!("interrupted, every process stopped"),
                Ended::Completed if !report.ok => {
                    say!("the run completed but its result is not ok")
                }
                _ => {}
            }
            report.exit_code()
        }
        Err(e) => {
            let code = e.exit_code();
            say!("error: {:#}", anyhow::Error::new(e));
            code
        }
    };
    ExitCode::from(code)
}
