//! `handarm-replay`: see the library docs of `handarm_replay`.

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = handarm_replay::Cli::parse();
    if let Err(e) = handarm_runtime::init_tracing(cli.rt.log_format) {
        handarm_runtime::eprintln_quiet!("handarm-replay: {:#}", anyhow::Error::from(e));
        return ExitCode::FAILURE;
    }
    let result = if cli.rt.check {
        handarm_replay::check(&cli).map(|plan| {
            handarm_runtime::eprintln_quiet!(
                "handarm-replay: {} samples of {} topics to replay",
                plan.samples,
                plan.topics
            );
        })
    } else {
        handarm_replay::run(&cli).map(|done| {
            handarm_runtime::eprintln_quiet!(
                "handarm-replay: {} samples published{}",
                done.published,
                done.capture
                    .map(|(path, n, lost)| format!(
                        "; {n} captured ({lost} lost) in {}",
                        path.display()
                    ))
                    .unwrap_or_default()
            );
        })
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            handarm_runtime::eprintln_quiet!("handarm-replay: {:#}", anyhow::Error::from(e));
            ExitCode::FAILURE
        }
    }
}
