//! `dxl-emu --bus F --link P --finger i [--plant-link | --scene S]`: see the library.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = handarm_dxl_emu::Cli::parse();
    match handarm_dxl_emu::run(&cli).map_err(anyhow::Error::from) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            handarm_runtime::eprintln_quiet!("dxl-emu {}: error: {e:#}", cli.finger);
            ExitCode::FAILURE
        }
    }
}
