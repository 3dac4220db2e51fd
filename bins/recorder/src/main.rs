//! `recorder`: see the library docs of `handarm_recorder`.

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = handarm_recorder::Cli::parse();
    if let Err(e) = handarm_runtime::init_tracing(cli.rt.log_format) {
        handarm_runtime::eprintln_quiet!("recorder: {:#}", anyhow::Error::from(e));
        return ExitCode::FAILURE;
    }
    if cli.rt.check {
        return match handarm_recorder::check(&cli) {
            Ok(()) => {
                handarm_runtime::eprintln_quiet!(
                    "{}: inputs valid",
                    handarm_recorder::PROCESS_NAME
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                handarm_runtime::eprintln_quiet!("recorder: {:#}", anyhow::Error::from(e));
                ExitCode::FAILURE
            }
        };
    }
    match handarm_recorder::run(&cli) {
        Ok(stats) => {
            handarm_runtime::eprintln_quiet!(
                "recorder: {} messages ({} lost) and {} /tf transforms in {}",
                stats.messages(),
                stats.lost(),
                stats.tf_messages,
                stats.path.display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            handarm_runtime::eprintln_quiet!("recorder: {:#}", anyhow::Error::from(e));
            ExitCode::FAILURE
        }
    }
}
