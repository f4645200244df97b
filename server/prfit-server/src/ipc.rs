//! The iceoryx2 services and ports of the server (docs/model.md §9.1, §9.2, §9.4): the four services
//! with the explicit QoS of `prfit_schema::qos`, created with retries and dead-node cleanup, the
//! server's ports on them, targeted `response_ready` notifications, and the [`BatchPort`] of an
//! active eval request. Errors keep the iceoryx2 error types as their sources.

use std::fmt::Debug;
use std::thread::sleep;
use std::time::Duration;

use iceoryx2::active_request::ActiveRequest;
use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::port::listener::{Listener, ListenerCreateError};
use iceoryx2::port::notifier::{Notifier, NotifierCreateError};
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use iceoryx2::response_mut::ResponseMut;
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::request_response::RequestResponseOpenOrCreateError;
use iceoryx2::service::port_factory::server::ServerCreateError;
use iceoryx2::service::port_factory::{event, request_response};
use iceoryx2::service::service_name::ServiceNameError;
use iceoryx2::waitset::WaitSetRunError;
use prfit_schema::ipc::IpcRootError;
use prfit_schema::{ControlHeader, EvalRequestHeader, EvalResponseHeader, ServiceNames, qos};
use tracing::{debug, info, warn};

use crate::config::ServerConfig;
use crate::scheduler::BatchPort;

/// The iceoryx2 service variant of every prfit node.
pub type Ipc = ipc::Service;
/// A request-response service with slice payloads of `Req`/`Resp` and the user headers
/// `ReqH`/`RespH`.
type RequestResponse<Req, ReqH, Resp, RespH> = request_response::PortFactory<Ipc, [Req], ReqH, [Resp], RespH>;
/// The server port of such a service.
type ServerPort<Req, ReqH, Resp, RespH> = Server<Ipc, [Req], ReqH, [Resp], RespH>;
/// A received eval request.
pub type EvalActive = ActiveRequest<Ipc, [f64], EvalRequestHeader, [f64], EvalResponseHeader>;
/// A received control request.
pub type ControlActive = ActiveRequest<Ipc, [u8], ControlHeader, [u8], ControlHeader>;
/// A loaned eval response.
pub type EvalResponse = ResponseMut<Ipc, [f64], EvalResponseHeader>;

/// Attempts to create or open a service or port before giving up (docs/model.md §9.4).
pub const SETUP_ATTEMPTS: usize = 5;
/// Pause between setup attempts.
const SETUP_BACKOFF: Duration = Duration::from_millis(100);

/// Initial control response capacity in bytes: above the largest `load_model` reply, so that the
/// response segment does not grow (and clients need not remap it) in normal operation; larger
/// replies (`evaluate_detail`) grow it by powers of two.
const CONTROL_INITIAL_SLICE_BYTES: usize = 64 * 1024;

/// Why a service or port could not be opened or created (after retries).
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// An event service (`request_ready`, `response_ready`).
    #[error(transparent)]
    Event(#[from] EventOpenOrCreateError),
    /// A request-response service (`eval`, `control`).
    #[error(transparent)]
    RequestResponse(#[from] RequestResponseOpenOrCreateError),
    /// The `request_ready` listener.
    #[error(transparent)]
    Listener(#[from] ListenerCreateError),
    /// The `response_ready` notifier.
    #[error(transparent)]
    Notifier(#[from] NotifierCreateError),
    /// A server port.
    #[error(transparent)]
    Server(#[from] ServerCreateError),
}

impl SetupError {
    /// What the operator should know about this failure, as a suffix of the message.
    fn hint(&self) -> &'static str {
        match self {
            SetupError::Server(ServerCreateError::ExceedsMaxSupportedServers) => {
                " (another prfit-server is running on this service)"
            }
            _ => "",
        }
    }
}

/// Fatal server error (setup failed or the event loop broke).
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// The iceoryx2 configuration (private root directory) could not be prepared.
    #[error("iceoryx2 setup failed: {0}")]
    IpcRoot(#[from] IpcRootError),
    /// A service name derived from the `service` prefix is not a valid iceoryx2 name.
    #[error("iceoryx2 setup failed: invalid service name {name:?}: {source}")]
    ServiceName {
        /// The name.
        name: String,
        /// Why iceoryx2 refused it.
        #[source]
        source: ServiceNameError,
    },
    /// The node or the WaitSet could not be set up (no retries).
    #[error("iceoryx2 setup failed: {what}: {source}")]
    Ipc {
        /// The object.
        what: &'static str,
        /// The iceoryx2 error (`SemanticStringError`, `NodeCreationFailure`,
        /// `WaitSetCreateError` or `WaitSetAttachmentError`).
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A service or port could not be set up within [`SETUP_ATTEMPTS`].
    #[error("iceoryx2 setup failed: {what}: {source} after {attempts} attempts{}", .source.hint())]
    Setup {
        /// The service or port.
        what: String,
        /// Attempts made.
        attempts: usize,
        /// The last failure.
        #[source]
        source: SetupError,
    },
    /// The SIGINT/SIGTERM handler could not be installed.
    #[error("iceoryx2 setup failed: signal handler: {0}")]
    SignalHandler(#[source] std::io::Error),
    /// The WaitSet loop failed.
    #[error("event loop failed: {0}")]
    EventLoop(#[source] WaitSetRunError),
    /// The evaluation pool could not be built.
    #[error(transparent)]
    Pool(#[from] crate::state::PoolError),
}

impl ServerError {
    /// A [`ServerError::Ipc`] for `what`, for `map_err`.
    pub fn ipc<E: std::error::Error + Send + Sync + 'static>(what: &'static str) -> impl FnOnce(E) -> Self {
        move |e| ServerError::Ipc { what, source: Box::new(e) }
    }
}

/// Retries `f` up to [`SETUP_ATTEMPTS`] times, cleaning up dead nodes and calling `on_failure`
/// with the attempt number between attempts; the last error becomes [`ServerError::Setup`].
fn with_retry<T, E>(
    node: &Node<Ipc>,
    what: &str,
    mut on_failure: impl FnMut(usize),
    mut f: impl FnMut() -> Result<T, E>,
) -> Result<T, ServerError>
where
    E: Debug + Into<SetupError>,
{
    let mut attempt = 1;
    loop {
        match f() {
            Ok(v) => return Ok(v),
            Err(e) => {
                warn!(what, attempt, error = ?e, "setup failed, cleaning up dead nodes and retrying");
                let cleaned = node.try_cleanup_dead_nodes();
                debug!(cleanups = cleaned.cleanups, failed = cleaned.failed_cleanups, "dead-node cleanup");
                on_failure(attempt);
                if attempt == SETUP_ATTEMPTS {
                    return Err(ServerError::Setup {
                        what: what.to_owned(),
                        attempts: attempt,
                        source: e.into(),
                    });
                }
                attempt += 1;
                sleep(SETUP_BACKOFF);
            }
        }
    }
}

fn service_name(name: &str) -> Result<ServiceName, ServerError> {
    ServiceName::new(name).map_err(|source| ServerError::ServiceName { name: name.to_owned(), source })
}

/// Removes a service whose resources cannot be opened any more (`force_recreate`, docs/model.md §9.4).
#[allow(unsafe_code)]
fn force_remove(node: &Node<Ipc>, name: &ServiceName, pattern: MessagingPattern) {
    // SAFETY: only reached with `force_recreate = true`, whose documented contract is that no
    // other process uses the service (a stale service left by a crash with different QoS).
    let removed = unsafe { node.force_remove_service(name, pattern) };
    warn!(service = %name, ?removed, "force_recreate: removed stale service");
}

/// Opens or creates a request-response service with the QoS of schema/README.md §1 (the same
/// for `eval` and `control`).
fn request_response_service<Req, ReqH, Resp, RespH>(
    node: &Node<Ipc>,
    name: &ServiceName,
) -> Result<RequestResponse<Req, ReqH, Resp, RespH>, RequestResponseOpenOrCreateError>
where
    Req: Debug + ZeroCopySend,
    ReqH: Debug + ZeroCopySend,
    Resp: Debug + ZeroCopySend,
    RespH: Debug + ZeroCopySend,
{
    node.service_builder(name)
        .request_response::<[Req], [Resp]>()
        .request_user_header::<ReqH>()
        .response_user_header::<RespH>()
        .max_servers(qos::MAX_SERVERS)
        .max_clients(qos::MAX_CLIENTS)
        .max_nodes(qos::MAX_NODES)
        .max_active_requests_per_client(qos::MAX_ACTIVE_REQUESTS_PER_CLIENT)
        .max_loaned_requests(qos::MAX_LOANED_REQUESTS)
        .max_response_buffer_size(qos::MAX_RESPONSE_BUFFER_SIZE)
        .max_borrowed_responses_per_pending_response(qos::MAX_BORROWED_RESPONSES_PER_PENDING_RESPONSE)
        .enable_safe_overflow_for_requests(qos::SAFE_OVERFLOW)
        .enable_safe_overflow_for_responses(qos::SAFE_OVERFLOW)
        .enable_fire_and_forget_requests(qos::FIRE_AND_FORGET)
        .open_or_create()
}

/// The server port of `service`: one loaned response per request, an initial response slice of
/// `initial_len` elements that grows by powers of two.
fn server_port<Req, ReqH, Resp, RespH>(
    service: &RequestResponse<Req, ReqH, Resp, RespH>,
    initial_len: usize,
) -> Result<ServerPort<Req, ReqH, Resp, RespH>, ServerCreateError>
where
    Req: Debug + ZeroCopySend,
    ReqH: Debug + ZeroCopySend,
    Resp: Debug + ZeroCopySend,
    RespH: Debug + ZeroCopySend,
{
    service
        .server_builder()
        .max_loaned_responses_per_request(1)
        .initial_max_slice_len(initial_len)
        .allocation_strategy(AllocationStrategy::PowerOfTwo)
        .create()
}

fn event_service(
    node: &Node<Ipc>,
    name: &ServiceName,
) -> Result<event::PortFactory<Ipc>, EventOpenOrCreateError> {
    node.service_builder(name)
        .event()
        .max_listeners(qos::EVENT_MAX_LISTENERS)
        .max_notifiers(qos::EVENT_MAX_NOTIFIERS)
        .max_nodes(qos::EVENT_MAX_NODES)
        .open_or_create()
}

/// Opens or creates the service `name` with `build`, retrying; with `force_recreate` a service
/// that fails twice is removed before the further attempts.
fn open_service<T, E>(
    node: &Node<Ipc>,
    cfg: &ServerConfig,
    name: &ServiceName,
    pattern: MessagingPattern,
    build: impl FnMut() -> Result<T, E>,
) -> Result<T, ServerError>
where
    E: Debug + Into<SetupError>,
{
    let on_failure = |attempt| {
        if cfg.force_recreate && attempt >= 2 {
            force_remove(node, name, pattern);
        }
    };
    with_retry(node, name.as_str(), on_failure, build)
}

/// The iceoryx2 node of the server (private root directory of `prfit_schema::ipc`, iceoryx2's
/// handling of termination signals).
pub fn create_node() -> Result<Node<Ipc>, ServerError> {
    let node_name = NodeName::new("prfit-server").map_err(ServerError::ipc("node name"))?;
    let ipc_config = prfit_schema::ipc::ipc_config()?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&ipc_config)
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Ipc>()
        .map_err(ServerError::ipc("node"))
}

/// The four services and the server's ports on them (owned by the I/O thread).
pub struct Ports {
    _eval_service: RequestResponse<f64, EvalRequestHeader, f64, EvalResponseHeader>,
    _control_service: RequestResponse<u8, ControlHeader, u8, ControlHeader>,
    _request_ready: event::PortFactory<Ipc>,
    _response_ready: event::PortFactory<Ipc>,
    /// Server port of the eval service.
    pub eval: ServerPort<f64, EvalRequestHeader, f64, EvalResponseHeader>,
    /// Server port of the control service.
    pub control: ServerPort<u8, ControlHeader, u8, ControlHeader>,
    /// Listener of `request_ready`.
    pub listener: Listener<Ipc>,
    /// Notifier of `response_ready`.
    pub notifier: Notifier<Ipc>,
}

impl Ports {
    /// Opens or creates the services of `cfg.service` and the ports on them.
    pub fn open(node: &Node<Ipc>, cfg: &ServerConfig) -> Result<Self, ServerError> {
        let names = ServiceNames::new(&cfg.service);
        let (eval_n, control_n) = (service_name(&names.eval)?, service_name(&names.control)?);
        let (rq_n, rs_n) = (service_name(&names.request_ready)?, service_name(&names.response_ready)?);

        let cleaned = node.try_cleanup_dead_nodes();
        if cleaned.cleanups + cleaned.failed_cleanups > 0 {
            info!(
                cleanups = cleaned.cleanups,
                failed = cleaned.failed_cleanups,
                "cleaned up dead nodes at start"
            );
        }

        use MessagingPattern::{Event, RequestResponse};
        let request_ready = open_service(node, cfg, &rq_n, Event, || event_service(node, &rq_n))?;
        let response_ready = open_service(node, cfg, &rs_n, Event, || event_service(node, &rs_n))?;
        let control_service = open_service(node, cfg, &control_n, RequestResponse, || {
            request_response_service(node, &control_n)
        })?;
        let eval_service =
            open_service(node, cfg, &eval_n, RequestResponse, || request_response_service(node, &eval_n))?;

        // The listener exists before any server port, so no client can notify into the void.
        let listener =
            with_retry(node, "request_ready listener", |_| {}, || request_ready.listener_builder().create())?;
        let notifier = with_retry(
            node,
            "response_ready notifier",
            |_| {},
            || response_ready.notifier_builder().create(),
        )?;
        let control = with_retry(
            node,
            "control server",
            |_| {},
            || server_port(&control_service, CONTROL_INITIAL_SLICE_BYTES),
        )?;
        let eval = with_retry(
            node,
            "eval server",
            |_| {},
            || server_port(&eval_service, cfg.initial_max_slice_len.max(1)),
        )?;
        Ok(Self {
            _eval_service: eval_service,
            _control_service: control_service,
            _request_ready: request_ready,
            _response_ready: response_ready,
            eval,
            control,
            listener,
            notifier,
        })
    }

    /// Notifies the `response_ready` listeners created under `node_id` only (docs/model.md §9.2).
    pub fn notify_origin(&self, node_id: UniqueNodeId) {
        self.notifier.for_each_listener(|monofier, details| {
            if details.node_id == node_id
                && let Err(e) = monofier.notify()
            {
                debug!(error = ?e, "response_ready notification failed");
            }
            CallbackProgression::Continue
        });
    }
}

/// Cleans up the resources of dead nodes (killed clients or servers), logging what it did.
pub fn cleanup_dead_nodes(node: &Node<Ipc>) {
    let c = node.try_cleanup_dead_nodes();
    if c.cleanups + c.failed_cleanups > 0 {
        info!(cleanups = c.cleanups, failed = c.failed_cleanups, "cleaned up dead nodes");
    }
}

/// An active eval request and its loaned response slice.
pub struct IpcBatch {
    /// The request (parameters, connection, origin).
    pub req: EvalActive,
    /// The response, `n_particles × record_width` records.
    pub resp: EvalResponse,
}

impl BatchPort for IpcBatch {
    fn records(&self) -> &[f64] {
        self.resp.payload()
    }

    fn params_and_records_mut(&mut self) -> (&[f64], &mut [f64]) {
        (self.req.payload(), self.resp.payload_mut())
    }

    fn is_connected(&self) -> bool {
        self.req.is_connected()
    }
}

#[cfg(test)]
mod tests {
    use std::error::Error;

    use iceoryx2::waitset::WaitSetCreateError;

    use super::*;

    #[test]
    fn errors_keep_the_iceoryx2_error_as_source() {
        let e = ServerError::Setup {
            what: "eval server".into(),
            attempts: SETUP_ATTEMPTS,
            source: ServerCreateError::ExceedsMaxSupportedServers.into(),
        };
        let text = e.to_string();
        assert!(text.contains("after 5 attempts (another prfit-server is running"), "{text}");
        let source = e.source().and_then(|s| s.downcast_ref::<SetupError>());
        assert!(matches!(source, Some(SetupError::Server(ServerCreateError::ExceedsMaxSupportedServers))));

        let e = ServerError::Setup {
            what: "request_ready listener".into(),
            attempts: SETUP_ATTEMPTS,
            source: ListenerCreateError::ExceedsMaxSupportedListeners.into(),
        };
        assert!(!e.to_string().contains("another prfit-server"), "{e}");

        let e = ServerError::ipc("waitset")(WaitSetCreateError::InternalError);
        let source = e.source().and_then(|s| s.downcast_ref::<WaitSetCreateError>());
        assert_eq!(source, Some(&WaitSetCreateError::InternalError));
        assert!(e.to_string().starts_with("iceoryx2 setup failed: waitset: "), "{e}");
    }
}
