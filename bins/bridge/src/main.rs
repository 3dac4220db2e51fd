//! `bridge`: see the library docs of `handarm_bridge`. Exit codes: 0 stopped by
//! SIGTERM/SIGINT or by the peer's bye, 1 an error, 2 a bad command line (clap),
//! [`handarm_bridge::EXIT_PEER_LOST`] the peer was lost.

use clap::Parser;
use handarm_bridge::{BridgeError, End};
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
                "bridge: {} topic(s) to export, {} to import, {} to exchange",
                plan.exports.len(),
                plan.imports.len(),
                plan.exchanges.len()
            );
        })
    } else {
        handarm_bridge::run(&cli).map(|o| {
            let d = o.done;
            handarm_runtime::eprintln_quiet!(
                "bridge: exported {} ({} lost by the taps, {} of its own not sent back), \
                 imported {} ({} sent before the first received, {} lost on the way, {} \
                 dropped by a full queue)",
                d.exported,
                d.tap_lost,
                d.echoes,
                d.imported,
                d.before_first,
                d.wire_lost,
                d.overflow
            );
            match o.end {
                End::Stopped => handarm_runtime::eprintln_quiet!("bridge: stopped, bye sent"),
                End::PeerEnded(peer) => {
                    handarm_runtime::eprintln_quiet!("bridge: peer {peer} ended the run")
                }
            }
        })
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let code = match e {
                BridgeError::PeerLost { .. } => ExitCode::from(handarm_bridge::EXIT_PEER_LOST),
                _ => ExitCode::FAILURE,
            };
            handarm_runtime::eprintln_quiet!("bridge: {:#}", anyhow::Error::from(e));
            code
        }
    }
}
