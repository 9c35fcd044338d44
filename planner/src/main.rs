//! `planner plan [SCENARIO] …`: a 4D tag placement plan from a scenario file.

use clap::Parser;

fn main() -> std::process::ExitCode {
    match planner::cli::run(planner::cli::Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
