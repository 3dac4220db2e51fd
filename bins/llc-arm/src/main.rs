//! `llc-arm`: see the library docs of `handarm_llc_arm`.

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = handarm_llc_arm::Cli::parse();
    match handarm_llc_arm::run(&cli) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            handarm_runtime::eprintln_quiet!("llc-arm: {:#}", anyhow::Error::from(e));
            ExitCode::FAILURE
        }
    }
}
