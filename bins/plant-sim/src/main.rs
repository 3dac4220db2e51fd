//! `plant-sim`: the simulated hand-arm-object world (see `handarm_plant::process`).

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = handarm_plant::process::Cli::parse();
    match handarm_plant::process::run(&cli) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            handarm_runtime::eprintln_quiet!("plant-sim: {:#}", anyhow::Error::from(e));
            ExitCode::FAILURE
        }
    }
}
