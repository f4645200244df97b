//! Errors of the client and the conversion of iceoryx2 errors into them.

use std::time::Duration;

use prfit_schema::BatchStatus;
use prfit_schema::control::ErrorBody;

/// Errors of the client.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClientError {
    /// The service prefix is not a valid iceoryx2 service name.
    #[error("invalid service name {0:?}")]
    InvalidServiceName(String),
    /// The services did not appear (or had no server) within the connect timeout.
    #[error("no prfit-server on service {service:?} after {waited:?}")]
    ServiceNotFound {
        /// Service prefix.
        service: String,
        /// Time spent waiting.
        waited: Duration,
    },
    /// The private iceoryx2 root directory is unusable (schema/README.md §1.1).
    #[error("{0}")]
    IpcRoot(String),
    /// An iceoryx2 operation failed (open, port creation, loan, send, receive).
    #[error("iceoryx2 error during {op}: {detail}")]
    Ipc {
        /// Operation.
        op: &'static str,
        /// iceoryx2 error.
        detail: String,
    },
    /// The request reached no server (zero connections after `send()`).
    #[error("no server received the request")]
    NoServer,
    /// The server disconnected (died) before answering.
    #[error("the server disconnected before answering")]
    ServerGone,
    /// No response within the deadline; the pending response was dropped.
    #[error("no response within the deadline of {0:?}")]
    Timeout(Duration),
    /// The server rejected the batch.
    #[error("batch rejected by the server: {0}")]
    Batch(BatchStatus),
    /// The server stopped the batch (status `cancelled`, schema/README.md §3: its deadline passed
    /// during compute; the server checks it before every particle). Only the first `finished` particles were evaluated:
    /// [`Client::evaluate_into`] has written their records to the front of its buffer
    /// (`finished × record_width` values); [`Client::evaluate`] drops them.
    #[error("batch cancelled by the server after {finished} of {requested} particles")]
    Cancelled {
        /// Leading particles evaluated (records delivered).
        finished: usize,
        /// Particles of the request.
        requested: usize,
    },
    /// The server returned a status code this client does not know.
    #[error("unknown batch status code {0}")]
    UnknownStatus(i32),
    /// A control command failed.
    #[error("control command failed: {} ({}): {}", .0.status, .0.code, .0.message)]
    Command(ErrorBody),
    /// The response violates the protocol (sizes, ids, version, JSON).
    #[error("protocol violation: {0}")]
    Protocol(String),
    /// Invalid arguments (e.g. `x.len() != n·d`, output buffer too small).
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
}

/// Maps an iceoryx2 error of operation `op` to [`ClientError::Ipc`] (its `Debug` text).
pub(crate) fn ipc_err(op: &'static str) -> impl FnOnce(&dyn core::fmt::Debug) -> ClientError {
    move |e| ClientError::Ipc { op, detail: format!("{e:?}") }
}

/// `ipc!("operation", result)`: the result with its iceoryx2 error mapped by [`ipc_err`].
macro_rules! ipc {
    ($op:literal, $e:expr) => {
        $e.map_err(|e| $crate::error::ipc_err($op)(&e))
    };
}
pub(crate) use ipc;
