//! `oscilens`: the Oscilens workbench (no arguments) and its command line.
//!
//! Each subcommand parses its flags into an `Args`, checks them and opens the inputs,
//! then calls the same `oscilens_core::pipeline` function the workbench will call.

use std::process::ExitCode;

use clap::Parser;
use oscilens_app::{cli, gui};

fn main() -> ExitCode {
    // Without arguments the workbench opens with its demo.
    if std::env::args_os().len() == 1 {
        return match gui::run(None) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: the workbench could not start: {e}");
                ExitCode::FAILURE
            }
        };
    }
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
