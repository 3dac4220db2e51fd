//! `mlc-master`: see the library docs of `handarm_mlc_master`.

use clap::Parser;
use handarm_mlc_master::{EXIT_TASK_FAILED, Outcome};
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = handarm_mlc_master::Cli::parse();
    match handarm_mlc_master::run(&cli) {
        Ok(Outcome::Done(_) | Outcome::Stopped | Outcome::Checked) => ExitCode::SUCCESS,
        Ok(Outcome::Failed(s)) => {
            handarm_runtime::eprintln_quiet!("mlc-master: task failed: {:?}", s.failure);
            ExitCode::from(EXIT_TASK_FAILED)
        }
        Err(e) => {
            handarm_runtime::eprintln_quiet!("mlc-master: {:#}", anyhow::Error::from(e));
            ExitCode::FAILURE
        }
    }
}
