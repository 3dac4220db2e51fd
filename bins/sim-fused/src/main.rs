//! `sim-fused`: see the library docs of `handarm_sim_fused`.

use std::process::ExitCode;

use handarm_sim_fused::{Cli, USAGE, exit, run};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "--help" || a == "-h") && !args.iter().any(|a| a == "--node") {
        handarm_runtime::print_quiet(format_args!("{USAGE}\n"));
        return ExitCode::SUCCESS;
    }
    let cli = match Cli::parse(&args) {
        Ok(c) => c,
        Err(e) => {
            handarm_runtime::eprintln_quiet!("sim-fused: {e}\n{USAGE}");
            return ExitCode::from(exit::USAGE);
        }
    };
    match run(&cli) {
        Ok(outcome) => ExitCode::from(outcome.exit_code()),
        Err(e) => {
            handarm_runtime::eprintln_quiet!("sim-fused: {:#}", anyhow::Error::from(e));
            ExitCode::from(exit::ERROR)
        }
    }
}
