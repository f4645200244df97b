//! The wheel's commands `prfit` and `prfit-server` (docs/interfaces.md §6): console scripts of
//! `prfit._entry` that run the native command lines ([`prfit_cli::run_as`],
//! [`prfit_server::cli::run`]) inside the Python process with the GIL released. Exit statuses,
//! stdout and stderr are those of the native binaries; so are the signals, which the commands
//! handle themselves (`prfit synth`: Ctrl-C → 130; the server: SIGINT/SIGTERM → graceful stop).

use std::ffi::OsString;
use std::path::PathBuf;

use pyo3::prelude::*;

use crate::InvalidInput;

/// Runs `prfit` with the command line `args` (`sys.argv`); `program` is the path of the `prfit`
/// command (`prfit synth` starts the `prfit-server` command next to it). Returns the exit status.
#[pyfunction]
pub fn run_cli(py: Python<'_>, program: PathBuf, args: Vec<OsString>) -> u8 {
    py.detach(move || prfit_cli::run_as(&program, args))
}

/// Runs `prfit-server` with the command line `args` (`sys.argv`) until SIGINT or SIGTERM;
/// returns the exit status.
#[pyfunction]
pub fn run_server(py: Python<'_>, args: Vec<OsString>) -> u8 {
    py.detach(move || prfit_server::cli::run(args))
}

/// The structures `prfit synth FLAGS` runs, in list order (the shard plan of `python -m prfit.ray
/// synth`); a usage or input error raises `InvalidInput` with the CLI's message.
#[pyfunction]
pub fn synth_structures(flags: Vec<OsString>) -> PyResult<Vec<String>> {
    prfit_cli::synth_structures(flags).map_err(|m| InvalidInput::new_err((m, None::<i32>, None::<&str>)))
}
