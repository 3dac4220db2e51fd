//! `handarm-model`: validate and evaluate the robot description (see `handarm_model::cli`).

fn main() -> std::process::ExitCode {
    match handarm_model::cli::run(std::env::args_os(), &mut std::io::stdout()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            let code = e.exit_code();
            eprintln!("error: {:#}", anyhow::Error::from(e));
            std::process::ExitCode::from(code)
        }
    }
}
