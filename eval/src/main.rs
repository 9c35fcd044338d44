//! `eval`: plan, fly, estimate and score the paper's experiments (see `eval --help`).

use clap::Parser;

fn main() -> std::process::ExitCode {
    match eval::cli::run(eval::cli::Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
