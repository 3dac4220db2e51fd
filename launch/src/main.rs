//! `handarm-launch LAUNCH_FILE`: start, supervise and stop a handarm process set.

use std::process::ExitCode;

use clap::Parser;
use handarm_launch::{Cli, RunOutcome, lib_main};

fn main() -> ExitCode {
    match lib_main(Cli::parse()) {
        Ok(RunOutcome::Completed) => ExitCode::SUCCESS,
        Ok(RunOutcome::Interrupted) => {
            eprintln!("handarm-launch: interrupted, every process stopped");
            ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("handarm-launch: error: {:#}", anyhow::Error::new(e));
            ExitCode::FAILURE
        }
    }
}
