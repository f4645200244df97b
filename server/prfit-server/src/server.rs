//! The iceoryx2 side of the server (SPEC.md §9.1–§9.4): services with explicit QoS, one I/O
//! thread owning every port, a WaitSet on the `request_ready` listener plus a 1 s interval, batch
//! evaluation inside the rayon pool, and targeted `response_ready` notifications.

use std::sync::Arc;
use std::thread::sleep;
use std::time::{Duration, Instant};

use iceoryx2::active_request::ActiveRequest;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, request_response};
use iceoryx2::waitset::WaitSetRunResult;
use prfit_schema::control::{ErrorBody, error_reply};
use prfit_schema::{
    BatchStatus, ControlHeader, EvalRequestHeader, EvalResponseHeader, PROTOCOL_VERSION, ServiceNames, qos,
};
use tracing::{debug, error, info, warn};

use crate::batch::{evaluate_batch, unix_now_ns, validate_request};
use crate::config::ServerConfig;
use crate::model::ModelFactory;
use crate::state::ServerState;

type Ipc = ipc::Service;
type EvalFactory = request_response::PortFactory<Ipc, [f64], EvalRequestHeader, [f64], EvalResponseHeader>;
type ControlFactory = request_response::PortFactory<Ipc, [u8], ControlHeader, [u8], ControlHeader>;
type EvalServer = Server<Ipc, [f64], EvalRequestHeader, [f64], EvalResponseHeader>;
type ControlServer = Server<Ipc, [u8], ControlHeader, [u8], ControlHeader>;
type EvalActive = ActiveRequest<Ipc, [f64], EvalRequestHeader, [f64], EvalResponseHeader>;
type ControlActive = ActiveRequest<Ipc, [u8], ControlHeader, [u8], ControlHeader>;

/// Attempts to create or open a service or port before giving up (SPEC.md §9.4).
const SETUP_ATTEMPTS: usize = 5;
/// Pause between setup attempts.
const SETUP_BACKOFF: Duration = Duration::from_millis(100);
/// WaitSet interval: dead-node cleanup and a fallback poll of the request queues.
const TICK: Duration = Duration::from_secs(1);

/// Fatal server error (setup failed or the event loop broke).
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// A service or port could not be set up.
    #[error("iceoryx2 setup failed: {0}")]
    Setup(String),
    /// The WaitSet loop failed.
    #[error("event loop failed: {0}")]
    EventLoop(String),
    /// The evaluation pool could not be built.
    #[error(transparent)]
    Pool(#[from] crate::state::PoolError),
}

/// Why [`run`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shutdown {
    /// SIGTERM.
    Terminate,
    /// SIGINT.
    Interrupt,
}

/// Retries `f` up to [`SETUP_ATTEMPTS`] times, cleaning up dead nodes between attempts.
fn with_retry<T, E: core::fmt::Debug>(
    node: &Node<Ipc>,
    what: &str,
    mut on_failure: impl FnMut(usize, &E),
    mut f: impl FnMut() -> Result<T, E>,
) -> Result<T, ServerError> {
    let mut last = String::new();
    for attempt in 1..=SETUP_ATTEMPTS {
        match f() {
            Ok(v) => return Ok(v),
            Err(e) => {
                warn!(what, attempt, error = ?e, "setup failed, cleaning up dead nodes and retrying");
                let cleaned = node.try_cleanup_dead_nodes();
                debug!(cleanups = cleaned.cleanups, failed = cleaned.failed_cleanups, "dead-node cleanup");
                on_failure(attempt, &e);
                last = format!("{e:?}");
                if attempt < SETUP_ATTEMPTS {
                    sleep(SETUP_BACKOFF);
                }
            }
        }
    }
    let hint = if last.contains("ExceedsMaxSupportedServers") {
        " (another prfit-server is running on this service)"
    } else {
        ""
    };
    Err(ServerError::Setup(format!("{what}: {last} after {SETUP_ATTEMPTS} attempts{hint}")))
}

fn service_name(name: &str) -> Result<ServiceName, ServerError> {
    ServiceName::new(name).map_err(|e| ServerError::Setup(format!("invalid service name {name:?}: {e:?}")))
}

/// Removes a service whose resources cannot be opened any more (`force_recreate`, SPEC.md §9.4).
#[allow(unsafe_code)]
fn force_remove(node: &Node<Ipc>, name: &ServiceName, pattern: MessagingPattern) {
    // SAFETY: only reached with `force_recreate = true`, whose documented contract is that no
    // other process uses the service (a stale service left by a crash with different QoS).
    let removed = unsafe { node.force_remove_service(name, pattern) };
    warn!(service = %name, ?removed, "force_recreate: removed stale service");
}

fn eval_service(node: &Node<Ipc>, name: &ServiceName) -> Result<EvalFactory, String> {
    node.service_builder(name)
        .request_response::<[f64], [f64]>()
        .request_user_header::<EvalRequestHeader>()
        .response_user_header::<EvalResponseHeader>()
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
        .map_err(|e| format!("{e:?}"))
}

fn control_service(node: &Node<Ipc>, name: &ServiceName) -> Result<ControlFactory, String> {
    node.service_builder(name)
        .request_response::<[u8], [u8]>()
        .request_user_header::<ControlHeader>()
        .response_user_header::<ControlHeader>()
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
        .map_err(|e| format!("{e:?}"))
}

fn event_service(node: &Node<Ipc>, name: &ServiceName) -> Result<event::PortFactory<Ipc>, String> {
    node.service_builder(name)
        .event()
        .max_listeners(qos::EVENT_MAX_LISTENERS)
        .max_notifiers(qos::EVENT_MAX_NOTIFIERS)
        .max_nodes(qos::EVENT_MAX_NODES)
        .open_or_create()
        .map_err(|e| format!("{e:?}"))
}

/// The four services and the server's ports on them (owned by the I/O thread).
struct Ports {
    _eval_service: EvalFactory,
    _control_service: ControlFactory,
    _request_ready: event::PortFactory<Ipc>,
    _response_ready: event::PortFactory<Ipc>,
    eval: EvalServer,
    control: ControlServer,
    listener: Listener<Ipc>,
    notifier: Notifier<Ipc>,
}

fn open_service<T>(
    node: &Node<Ipc>,
    cfg: &ServerConfig,
    name: &ServiceName,
    pattern: MessagingPattern,
    mut build: impl FnMut() -> Result<T, String>,
) -> Result<T, ServerError> {
    with_retry(
        node,
        name.as_str(),
        |attempt, _| {
            if cfg.force_recreate && attempt >= 2 {
                force_remove(node, name, pattern);
            }
        },
        &mut build,
    )
}

fn setup(node: &Node<Ipc>, cfg: &ServerConfig) -> Result<Ports, ServerError> {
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

    let request_ready =
        open_service(node, cfg, &rq_n, MessagingPattern::Event, || event_service(node, &rq_n))?;
    let response_ready =
        open_service(node, cfg, &rs_n, MessagingPattern::Event, || event_service(node, &rs_n))?;
    let control_service = open_service(node, cfg, &control_n, MessagingPattern::RequestResponse, || {
        control_service(node, &control_n)
    })?;
    let eval_service =
        open_service(node, cfg, &eval_n, MessagingPattern::RequestResponse, || eval_service(node, &eval_n))?;

    // The listener exists before any server port, so no client can notify into the void.
    let listener =
        with_retry(node, "request_ready listener", |_, _| {}, || request_ready.listener_builder().create())?;
    let notifier = with_retry(
        node,
        "response_ready notifier",
        |_, _| {},
        || response_ready.notifier_builder().create(),
    )?;
    let control = with_retry(
        node,
        "control server",
        |_, _| {},
        || {
            control_service
                .server_builder()
                .max_loaned_responses_per_request(1)
                .initial_max_slice_len(4096)
                .allocation_strategy(AllocationStrategy::PowerOfTwo)
                .create()
        },
    )?;
    let eval = with_retry(
        node,
        "eval server",
        |_, _| {},
        || {
            eval_service
                .server_builder()
                .max_loaned_responses_per_request(1)
                .initial_max_slice_len(cfg.initial_max_slice_len.max(1))
                .allocation_strategy(AllocationStrategy::PowerOfTwo)
                .create()
        },
    )?;
    Ok(Ports {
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

/// Notifies the `response_ready` listeners created under `node_id` only (SPEC.md §9.2).
fn notify_origin(notifier: &Notifier<Ipc>, node_id: iceoryx2::identifiers::UniqueNodeId) {
    notifier.for_each_listener(|monofier, details| {
        if details.node_id == node_id
            && let Err(e) = monofier.notify()
        {
            debug!(error = ?e, "response_ready notification failed");
        }
        CallbackProgression::Continue
    });
}

impl Ports {
    fn send_eval_error(&self, req: &EvalActive, h: &EvalRequestHeader, status: BatchStatus, compute_ns: u64) {
        match req.loan_slice(0) {
            Ok(mut resp) => {
                *resp.user_header_mut() = EvalResponseHeader {
                    protocol_version: PROTOCOL_VERSION,
                    batch_status: status.code(),
                    batch_id: h.batch_id,
                    model_id: h.model_id,
                    compute_ns,
                    ..Default::default()
                };
                if let Err(e) = resp.send() {
                    warn!(error = ?e, "sending error response failed");
                }
            }
            Err(e) => warn!(error = ?e, "cannot loan error response"),
        }
    }

    fn serve_eval(&self, state: &mut ServerState, req: EvalActive, shutting_down: bool) {
        let t0 = Instant::now();
        let h = *req.user_header();
        let input = req.payload();
        let validated = if shutting_down {
            Err(BatchStatus::ShuttingDown)
        } else {
            validate_request(
                &h,
                input.len(),
                state.config.max_batch_particles,
                &mut state.registry,
                unix_now_ns(),
            )
        };
        match validated {
            Err(status) => {
                warn!(batch_id = h.batch_id, model_id = h.model_id, n_particles = h.n_particles,
                      n_params = h.n_params, len = input.len(), %status, "eval request rejected");
                state.stats.record_failed_batch(status);
                self.send_eval_error(&req, &h, status, t0.elapsed().as_nanos() as u64);
            }
            Ok(model) => {
                let info = model.record_info();
                let (n, w) = (h.n_particles as usize, info.width as usize);
                match req.loan_slice(n * w) {
                    Err(e) => {
                        error!(error = ?e, n, w, "cannot loan response slice");
                        state.stats.record_failed_batch(BatchStatus::Internal);
                        self.send_eval_error(&req, &h, BatchStatus::Internal, t0.elapsed().as_nanos() as u64);
                    }
                    Ok(mut resp) => {
                        evaluate_batch(&state.pool, model.as_ref(), input, resp.payload_mut());
                        let compute_ns = t0.elapsed().as_nanos() as u64;
                        *resp.user_header_mut() = EvalResponseHeader {
                            protocol_version: PROTOCOL_VERSION,
                            batch_status: BatchStatus::Ok.code(),
                            batch_id: h.batch_id,
                            model_id: h.model_id,
                            n_particles: h.n_particles,
                            record_width: info.width,
                            n_objectives: info.n_objectives,
                            n_constraints: info.n_constraints,
                            compute_ns,
                        };
                        state.stats.record_batch(resp.payload(), w, compute_ns);
                        debug!(batch_id = h.batch_id, n, compute_us = compute_ns as f64 * 1e-3, "batch done");
                        if let Err(e) = resp.send() {
                            warn!(batch_id = h.batch_id, error = ?e, "sending response failed (client gone?)");
                        }
                    }
                }
            }
        }
        notify_origin(&self.notifier, req.header().node_id());
    }

    fn serve_control(&self, state: &mut ServerState, req: ControlActive, shutting_down: bool) {
        let h = *req.user_header();
        let payload = req.payload();
        let (status, body) = if h.protocol_version != PROTOCOL_VERSION {
            let e = ErrorBody::new(
                BatchStatus::ProtocolMismatch,
                format!("protocol version {} (server: {PROTOCOL_VERSION})", h.protocol_version),
            );
            (BatchStatus::ProtocolMismatch, error_reply(&e))
        } else if h.payload_len as usize != payload.len() || h.reserved0 != 0 {
            let e = ErrorBody::new(
                BatchStatus::Malformed,
                format!("payload_len {} but {} bytes", h.payload_len, payload.len()),
            );
            (BatchStatus::Malformed, error_reply(&e))
        } else if shutting_down {
            let e = ErrorBody::new(BatchStatus::ShuttingDown, "server is shutting down");
            (BatchStatus::ShuttingDown, error_reply(&e))
        } else {
            state.handle_control(payload)
        };
        match req.loan_slice_uninit(body.len()) {
            Ok(mut resp) => {
                *resp.user_header_mut() = ControlHeader {
                    protocol_version: PROTOCOL_VERSION,
                    status: status.code(),
                    request_id: h.request_id,
                    payload_len: body.len() as u32,
                    reserved0: 0,
                };
                if let Err(e) = resp.write_from_slice(&body).send() {
                    warn!(error = ?e, "sending control response failed");
                }
            }
            Err(e) => error!(error = ?e, "cannot loan control response"),
        }
        notify_origin(&self.notifier, req.header().node_id());
    }

    /// Serves every queued request (eval and control), FIFO per service.
    fn serve_all(&self, state: &mut ServerState, shutting_down: bool) {
        loop {
            let mut served = false;
            match self.control.receive() {
                Ok(Some(req)) => {
                    self.serve_control(state, req, shutting_down);
                    served = true;
                }
                Ok(None) => {}
                Err(e) => warn!(error = ?e, "control receive failed"),
            }
            match self.eval.receive() {
                Ok(Some(req)) => {
                    self.serve_eval(state, req, shutting_down);
                    served = true;
                }
                Ok(None) => {}
                Err(e) => warn!(error = ?e, "eval receive failed"),
            }
            if !served {
                break;
            }
        }
    }
}

/// Runs a server until SIGINT/SIGTERM (SPEC.md §9.1): sets up the services and ports, then
/// serves batches on this thread, computing each inside the rayon pool.
pub fn run(config: ServerConfig, factory: Arc<dyn ModelFactory>) -> Result<Shutdown, ServerError> {
    let mut state = ServerState::new(config, factory)?;
    let cfg = state.config.clone();
    let node_name = NodeName::new("prfit-server").map_err(|e| ServerError::Setup(format!("{e:?}")))?;
    let ipc_config = prfit_schema::ipc::ipc_config().map_err(|e| ServerError::Setup(e.to_string()))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(&ipc_config)
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Ipc>()
        .map_err(|e| ServerError::Setup(format!("node: {e:?}")))?;
    let ports = setup(&node, &cfg)?;

    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Ipc>()
        .map_err(|e| ServerError::Setup(format!("waitset: {e:?}")))?;
    let listener_guard =
        waitset.attach_notification(&ports.listener).map_err(|e| ServerError::Setup(format!("{e:?}")))?;
    let tick_guard = waitset.attach_interval(TICK).map_err(|e| ServerError::Setup(format!("{e:?}")))?;

    info!(service = %cfg.service, threads = state.threads(), max_batch_particles = cfg.max_batch_particles,
          pid = std::process::id(), "prfit-server ready");

    let on_event = |id: WaitSetAttachmentId<Ipc>| {
        if id.has_event_from(&tick_guard) {
            let c = node.try_cleanup_dead_nodes();
            if c.cleanups + c.failed_cleanups > 0 {
                info!(cleanups = c.cleanups, failed = c.failed_cleanups, "cleaned up dead nodes");
            }
        }
        if id.has_event_from(&listener_guard)
            && let Err(e) = ports.listener.try_wait(|_| {})
        {
            warn!(error = ?e, "draining request_ready failed");
        }
        ports.serve_all(&mut state, false);
        CallbackProgression::Continue
    };
    let result = waitset.wait_and_process(on_event);
    drop(listener_guard);
    drop(tick_guard);

    let reason = match result {
        Ok(WaitSetRunResult::Interrupt) => Shutdown::Interrupt,
        Ok(WaitSetRunResult::TerminationRequest) => Shutdown::Terminate,
        Ok(other) => return Err(ServerError::EventLoop(format!("unexpected end of loop: {other:?}"))),
        Err(e) => return Err(ServerError::EventLoop(format!("{e:?}"))),
    };
    info!(?reason, "shutting down: answering queued requests with shutting_down");
    ports.serve_all(&mut state, true);
    let s = state.stats.reply(state.registry.len());
    info!(batches = s.batches, particles = s.particles, compute_s = s.compute_s, "prfit-server stopped");
    Ok(reason)
}
