//! `handarm-sweep SWEEP.toml`: run a matrix of scene and task variations and map where the
//! task succeeds. Exit codes: see [`handarm_sweep::exit`].

use std::io::Write as _;
use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    match handarm_sweep::lib_main(handarm_sweep::Cli::parse()) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            let code = e.exit_code();
            let _ = writeln!(
                std::io::stderr(),
                "handarm-sweep: error: {:#}",
                anyhow::Error::from(e)
            );
            ExitCode::from(code)
        }
    }
}
