//! `llc-finger`: see the library docs of `handarm_llc_finger`.

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = handarm_llc_finger::Cli::parse();
    match handarm_llc_finger::run(&cli) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            handarm_runtime::eprintln_quiet!("llc-finger: {:#}", anyhow::Error::from(e));
            ExitCode::FAILURE
        }
    }
}
