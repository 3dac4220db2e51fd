//! `bridge`: see the library docs of `handarm_bridge`.

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = handarm_bridge::Cli::parse();
    if let Err(e) = handarm_runtime::init_tracing(cli.rt.log_format) {
        handarm_runtime::eprintln_quiet!("bridge: {:#}", anyhow::Error::from(e));
        return ExitCode::FAILURE;
    }
    let result = if cli.rt.check {
        handarm_bridge::check(&cli).map(|plan| {
            handarm_runtime::eprintln_quiet!(
                "bridge: {} topic(s) to export, {} to import",
                plan.exports.len(),
                plan.imports.len()
            );
        })
    } else {
        handarm_bridge::run(&cli).map(|d| {
            handarm_runtime::eprintln_quiet!(
                "bridge: exported {} ({} lost by the taps), imported {} ({} sent before the \
                 first received, {} lost on the way, {} dropped by a full queue)",
                d.exported,
                d.tap_lost,
                d.imported,
                d.before_first,
                d.wire_lost,
                d.overflow
            );
        })
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            handarm_runtime::eprintln_quiet!("bridge: {:#}", anyhow::Error::from(e));
            ExitCode::FAILURE
        }
    }
}
