//! `prfit-server [--config FILE] [--service NAME] [--threads N] [--null-model]`
//! (docs/interfaces.md §4); the code is [`prfit_server::cli::run`], shared with the
//! `prfit-server` command of the Python wheel.

use std::process::ExitCode;

fn main() -> ExitCode {
    ExitCode::from(prfit_server::cli::run(std::env::args_os()))
}
