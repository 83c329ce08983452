//! The `facemorph` command line: flags parsed by clap, then checked and turned into
//! library calls. `main` calls [`main`], which returns the process exit code: 0 ok,
//! 1 error (the whole error chain printed once), 2 usage.

mod args;
mod batch;
mod bench;
mod commands;
mod shared;
mod sweep;

use clap::Parser;

pub use args::Cli;

/// Parses the process arguments, runs the command, and returns the exit code.
pub fn main() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            // clap prints usage errors with exit code 2, and --help/--version with 0.
            e.exit();
        }
    };
    match commands::run(cli) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e:#}");
            1
        }
    }
}
