//! `oscilens`: the command line of the Oscilens workbench (the GUI comes later).
//!
//! Each subcommand parses its flags into an `Args`, checks them and opens the inputs,
//! then calls the same `oscilens_core::pipeline` function the workbench will call.

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
