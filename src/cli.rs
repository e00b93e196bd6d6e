//! Command-line interface: `clap` definitions and dispatch to the library's subcommands.
//! Owns argument parsing and exit codes only; every subcommand's work lives in its module.

use std::process::ExitCode;

/// Entry point used by `src/main.rs`.
pub fn main() -> ExitCode {
    ExitCode::SUCCESS
}
