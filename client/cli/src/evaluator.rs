//! The batch evaluator of `prfit eval` and `prfit bench` from their flags: in-process on a pool
//! of `--threads` threads, or a running `prfit-server` (`--server`, `--service`).

use std::num::NonZeroUsize;
use std::time::Duration;

use prfit_client::{BatchEvaluator, EvaluatorError, InProcess, ServerEvaluator};

use crate::error::CliError;
use crate::lists::{available_cores, worker_threads};

/// How long `--server` waits for the server's services to appear.
pub const SERVER_CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

/// In-process evaluation on `--threads` threads (at most the available cores, with a warning).
pub fn in_process(threads: Option<NonZeroUsize>) -> Result<InProcess, CliError> {
    InProcess::with_threads(worker_threads(threads, available_cores())).map_err(system)
}

/// The running server on `service` (default: `$PRFIT_SERVICE`, else `prfit`) for models of the
/// task `task_source` (`hrc` or the task file's text).
pub fn server(service: Option<&str>, task_source: &str) -> Result<ServerEvaluator, CliError> {
    let server = ServerEvaluator::attach(service, SERVER_CONNECT_TIMEOUT).map_err(system)?;
    Ok(server.with_task_source(task_source))
}

/// [`server`] with `--server`, else [`in_process`].
pub fn evaluator(
    use_server: bool,
    service: Option<&str>,
    threads: Option<NonZeroUsize>,
    task_source: &str,
) -> Result<Box<dyn BatchEvaluator>, CliError> {
    Ok(if use_server { Box::new(server(service, task_source)?) } else { Box::new(in_process(threads)?) })
}

/// An evaluator failure: a server, IPC or thread failure (exit status 1).
pub fn system(e: EvaluatorError) -> CliError {
    CliError::System(e.to_string())
}
