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
    // A closed pipe (`oscilens calibrate … | head`) ends the program quietly, as it
    // does other command-line tools, instead of a panic in println!.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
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
