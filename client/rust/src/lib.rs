//! Rust client of the prfit evaluation service (docs/model.md §9.5, docs/interfaces.md §4).
//!
//! ```no_run
//! use std::time::Duration;
//! let mut client = prfit_client::Client::builder()
//!     .service("prfit")                      // default: $PRFIT_SERVICE or "prfit"
//!     .deadline(Duration::from_secs(60))     // per call; default 600 s
//!     .connect()?;
//! let model = client.load_model("null:17", "hrc", serde_json::Map::new())?;
//! let x = vec![0.5; 64 * 17];
//! let result = client.evaluate(model.model_id, &x, 64)?;
//! println!("fval of particle 0: {}", result.record(0).unwrap().fval());
//! # Ok::<(), prfit_client::ClientError>(())
//! ```
//!
//! Every call has a deadline. The client opens the services (retrying until they exist and a
//! server is attached), sends the request, wakes the server via `request_ready`, and waits on its
//! own `response_ready` listener. A request no server received fails with
//! [`ClientError::NoServer`]; a server that dies mid-request is detected by dead-node cleanup
//! ([`ClientError::ServerGone`]) or at the deadline ([`ClientError::Timeout`]), after which the
//! pending response is dropped. Models are remembered: a batch answered with `unknown_model`
//! (server restarted, model evicted) reloads the model once and is retried.
//!
//! **Responses are matched to their request** (schema/README.md §6). iceoryx2 may hand a client
//! the response to a request of an earlier client that held the same connection slot (a client
//! killed or timed out while the server computed). Every client therefore starts its batch ids
//! and its control request ids at random 64-bit values, and every response is checked against the
//! request: the echoed `batch_id` / `request_id`, `model_id`, `n_particles` and the record width
//! of the model. A response that fails a check is discarded (counted by
//! [`Client::discarded_responses`], logged as a `tracing` warning) and the client keeps waiting
//! for its own response until the deadline.
//!
//! **Pipelining.** [`Client::submit`] sends a batch and returns a [`Pending`] ticket at once;
//! [`Client::poll`] (non-blocking) or [`Client::wait`] collects its records. Up to
//! [`MAX_IN_FLIGHT`] (2, the QoS) requests are outstanding per client, each matched to its own
//! response: while the server evaluates one batch, the client prepares and sends the next.
//!
//! A batch the server stopped early (status `cancelled`: the deadline passed during compute) is
//! [`ClientError::Cancelled`]; [`Client::evaluate_into`] has then written the records of the
//! finished leading particles. To give such a partial answer time to arrive, the deadline sent to
//! the server is [`CANCEL_RESERVE`] of the call deadline (at most 1 s) earlier than the client's own.

mod client;
mod error;
#[cfg(feature = "local")]
pub mod evaluator;

use std::sync::Once;
use std::time::Duration;

pub use client::{
    BatchInfo, BatchResult, Client, ClientBuilder, MAX_IN_FLIGHT, ModelHandle, Pending, ResponseSink,
};
pub use error::ClientError;
#[cfg(feature = "local")]
pub use evaluator::{BatchEvaluator, Evaluated, EvaluatorError, InProcess, ServerEvaluator};
pub use prfit_schema;

/// Default per-call deadline (docs/model.md §9.4).
pub const DEFAULT_DEADLINE: Duration = Duration::from_secs(600);
/// Fraction of the call deadline by which the deadline sent to the server precedes the client's
/// own (capped at [`MAX_CANCEL_RESERVE`]): time for the records of a `cancelled` batch to arrive.
pub const CANCEL_RESERVE: f64 = 0.1;
/// Upper bound of the reserve of [`CANCEL_RESERVE`].
pub const MAX_CANCEL_RESERVE: Duration = Duration::from_secs(1);

/// Sets the iceoryx2 log level from `IOX2_LOG_LEVEL`, else to errors only; only the first call
/// in a process has an effect. For command-line tools and the C and Python bindings, whose users
/// need no notice that iceoryx2 runs with its default configuration (they learn of failures
/// through [`ClientError`]); the bindings reach iceoryx2 only through this crate.
pub fn quiet_ipc_logging() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error));
}
