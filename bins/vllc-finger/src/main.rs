//! `vllc-finger --finger i --robot-urdf P --robot-tendons P [--config F]`: see the library.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = handarm_vllc_finger::Cli::parse();
    match handarm_vllc_finger::run(&cli).map_err(anyhow::Error::from) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            handarm_runtime::eprintln_quiet!("vllc-finger {}: error: {e:#}", cli.finger);
            ExitCode::FAILURE
        }
    }
}
