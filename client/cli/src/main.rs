//! `prfit`: the command-line interface (docs/interfaces.md §2–§5); the code is the library
//! [`prfit_cli`], shared with the `prfit` command of the Python wheel.

use std::process::ExitCode;

fn main() -> ExitCode {
    ExitCode::from(prfit_cli::run(std::env::args_os()))
}
