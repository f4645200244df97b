//! The iceoryx2 side of the server (SPEC.md §9.1–§9.4): services with explicit QoS, one I/O
//! thread owning every port, a WaitSet on the `request_ready` listener plus a 1 s interval, batch
//! evaluation inside the rayon pool, and targeted `response_ready` notifications.
//!
//! # Scheduling (schema/README.md §6)
//!
//! Before every step the I/O thread moves all pending requests (eval and control) from the ports
//! into one queue, bounded by the QoS (every client port with all its active requests). Eval
//! requests are validated there; their response slice is loaned at once and filled chunk by chunk.
//! A step serves the request at the front: a control command completely, an eval batch for one
//! chunk (`chunk_particles`, automatic by measured cost). Then every queued request of that
//! client port moves to the back, so client ports take turns (round robin per client, FIFO within
//! one client) and a small batch waits at most one chunk per other client. Before each chunk a
//! batch whose deadline has passed is answered `cancelled` with its finished prefix; one whose
//! client disconnected is dropped.

use std::collections::VecDeque;
use std::sync::Arc;
use std::thread::sleep;
use std::time::{Duration, Instant};

use iceoryx2::active_request::ActiveRequest;
use iceoryx2::identifiers::{UniqueClientId, UniqueNodeId};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use iceoryx2::response_mut::ResponseMut;
use iceoryx2::service::port_factory::{event, request_response};
use iceoryx2::waitset::WaitSetRunResult;
use prfit_schema::control::{ErrorBody, error_reply};
use prfit_schema::{
    BatchStatus, ControlHeader, EvalRequestHeader, EvalResponseHeader, PROTOCOL_VERSION, ServiceNames, qos,
};
use tracing::{debug, error, info, warn};

use crate::batch::{ValidRequest, chunk_len, evaluate_batch, unix_now_ns, validate_request};
use crate::config::ServerConfig;
use crate::model::{Evaluator, ModelFactory};
use crate::state::ServerState;

type Ipc = ipc::Service;
type EvalFactory = request_response::PortFactory<Ipc, [f64], EvalRequestHeader, [f64], EvalResponseHeader>;
type ControlFactory = request_response::PortFactory<Ipc, [u8], ControlHeader, [u8], ControlHeader>;
type EvalServer = Server<Ipc, [f64], EvalRequestHeader, [f64], EvalResponseHeader>;
type ControlServer = Server<Ipc, [u8], ControlHeader, [u8], ControlHeader>;
type EvalActive = ActiveRequest<Ipc, [f64], EvalRequestHeader, [f64], EvalResponseHeader>;
type ControlActive = ActiveRequest<Ipc, [u8], ControlHeader, [u8], ControlHeader>;
type EvalResponse = ResponseMut<Ipc, [f64], EvalResponseHeader>;

/// Attempts to create or open a service or port before giving up (SPEC.md §9.4).
const SETUP_ATTEMPTS: usize = 5;
/// Pause between setup attempts.
const SETUP_BACKOFF: Duration = Duration::from_millis(100);
/// WaitSet interval: dead-node cleanup and a fallback poll of the request queues; also the
/// cleanup interval while batches are being computed (a killed client is noticed after it).
const TICK: Duration = Duration::from_secs(1);
/// Requests the scheduler holds at most: every client port of both request-response services
/// with all its active requests (QoS, README §1).
const QUEUE_CAPACITY: usize = 2 * qos::MAX_CLIENTS * qos::MAX_ACTIVE_REQUESTS_PER_CLIENT;

/// Initial control response capacity in bytes: above the largest `load_model` reply, so that the
/// response segment does not grow (and clients need not remap it) in normal operation; larger
/// replies (`evaluate_detail`) grow it by powers of two.
const CONTROL_INITIAL_SLICE_BYTES: usize = 64 * 1024;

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

/// A sticky record of SIGINT/SIGTERM. iceoryx2 keeps only the *last* signal (SIGCONT, SIGTSTP,
/// SIGUSR1 … overwrite it) and its WaitSet reports every interrupted wait as `Interrupt`; a stop
/// by a service manager (SIGTERM immediately followed by SIGCONT) would be lost, and a plain
/// SIGCONT would look like an interrupt. This handler replaces iceoryx2's for SIGINT and SIGTERM
/// only (installed after iceoryx2 set up its own), so other signals keep resuming the loop.
#[allow(unsafe_code)]
mod termination {
    use std::sync::atomic::{AtomicI32, Ordering};

    use super::Shutdown;

    /// First termination signal received (0 = none).
    static SIGNAL: AtomicI32 = AtomicI32::new(0);

    extern "C" fn on_signal(signal: libc::c_int) {
        // Only an atomic operation: async-signal-safe. The first termination signal is kept.
        let _ = SIGNAL.compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst);
    }

    /// Installs the handler for SIGINT and SIGTERM (process-wide).
    pub(super) fn install() -> std::io::Result<()> {
        let handler: extern "C" fn(libc::c_int) = on_signal;
        for signal in [libc::SIGINT, libc::SIGTERM] {
            // SAFETY: `action` is zero-initialized (a valid `sigaction`), then gets a handler that
            // only performs an atomic store and an empty mask; the old action is not requested.
            // SA_RESTART keeps blocking calls of the pool going; the WaitSet's wait is never
            // restarted by the kernel, so it still returns on the signal.
            let rc = unsafe {
                let mut action: libc::sigaction = std::mem::zeroed();
                action.sa_sigaction = handler as libc::sighandler_t;
                action.sa_flags = libc::SA_RESTART;
                libc::sigemptyset(&mut action.sa_mask);
                libc::sigaction(signal, &action, std::ptr::null_mut())
            };
            if rc != 0 {
                return Err(std::io::Error::last_os_error());
            }
        }
        Ok(())
    }

    /// The requested shutdown, if SIGINT or SIGTERM arrived since [`install`].
    pub(super) fn requested() -> Option<Shutdown> {
        match SIGNAL.load(Ordering::SeqCst) {
            0 => None,
            libc::SIGINT => Some(Shutdown::Interrupt),
            _ => Some(Shutdown::Terminate),
        }
    }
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
                .initial_max_slice_len(CONTROL_INITIAL_SLICE_BYTES)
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
fn notify_origin(notifier: &Notifier<Ipc>, node_id: UniqueNodeId) {
    notifier.for_each_listener(|monofier, details| {
        if details.node_id == node_id
            && let Err(e) = monofier.notify()
        {
            debug!(error = ?e, "response_ready notification failed");
        }
        CallbackProgression::Continue
    });
}

/// Response header for request `h`: `n` records of the layout `record` (`None` for an error
/// without records).
fn response_header(
    h: &EvalRequestHeader,
    status: BatchStatus,
    record: Option<&prfit_schema::control::RecordInfo>,
    n: usize,
    compute_ns: u64,
) -> EvalResponseHeader {
    let mut header = EvalResponseHeader {
        protocol_version: PROTOCOL_VERSION,
        batch_status: status.code(),
        batch_id: h.batch_id,
        model_id: h.model_id,
        compute_ns,
        ..Default::default()
    };
    if let Some(info) = record {
        header.n_particles = n as u32;
        header.record_width = info.width;
        header.n_objectives = info.n_objectives;
        header.n_constraints = info.n_constraints;
    }
    header
}

/// An accepted eval batch, evaluated chunk by chunk into its loaned response.
struct EvalJob {
    req: EvalActive,
    resp: EvalResponse,
    header: EvalRequestHeader,
    model: Arc<dyn Evaluator>,
    /// Monotonic receipt time (start of `compute_ns`).
    received: Instant,
    /// `deadline_unix_ns` converted once at receipt.
    deadline: Option<Instant>,
    /// Process of the client's node (for `max_clients_per_process`).
    pid: Option<i32>,
    /// Particles finished (a prefix in request order).
    done: usize,
    /// Time spent evaluating chunks, ns (the `stats` compute time).
    busy_ns: u64,
}

enum Work {
    Eval(Box<EvalJob>),
    Control(ControlActive),
}

/// A queued request and the client port that sent it (the round-robin key).
struct Queued {
    client: UniqueClientId,
    work: Work,
}

/// The bounded queue of received requests (see the module docs).
struct Scheduler {
    queue: VecDeque<Queued>,
    last_cleanup: Instant,
}

impl Scheduler {
    fn new() -> Self {
        Self { queue: VecDeque::with_capacity(QUEUE_CAPACITY), last_cleanup: Instant::now() }
    }

    fn eval_jobs(&self) -> impl Iterator<Item = (UniqueClientId, &EvalJob)> {
        self.queue.iter().filter_map(|q| match &q.work {
            Work::Eval(job) => Some((q.client, job.as_ref())),
            Work::Control(_) => None,
        })
    }

    /// Particles of the batches queued or in flight for `client`.
    fn client_particles(&self, client: UniqueClientId) -> usize {
        self.eval_jobs().filter(|(c, _)| *c == client).map(|(_, j)| j.header.n_particles as usize).sum()
    }

    /// Whether `client` of process `pid` may queue a batch: it already has one queued, or fewer
    /// than `max` other client ports of `pid` have.
    fn admits_process(&self, client: UniqueClientId, pid: i32, max: usize) -> bool {
        let jobs: Vec<UniqueClientId> =
            self.eval_jobs().filter(|(_, j)| j.pid == Some(pid)).map(|(c, _)| c).collect();
        if jobs.contains(&client) {
            return true;
        }
        let distinct = jobs.iter().enumerate().filter(|(i, c)| !jobs[..*i].contains(c)).count();
        distinct < max
    }

    /// Puts `served` (if unfinished) and then every other queued request of `client` behind all
    /// other clients' requests, keeping their order: the next step serves another client.
    fn rotate(&mut self, client: UniqueClientId, served: Option<Queued>) {
        let mut boundary = self.queue.len();
        if let Some(q) = served {
            self.queue.push_back(q);
        }
        let mut i = 0;
        while i < boundary {
            if self.queue[i].client == client {
                if let Some(q) = self.queue.remove(i) {
                    self.queue.push_back(q);
                }
                boundary -= 1;
            } else {
                i += 1;
            }
        }
    }
}

impl Ports {
    fn send_eval_error(&self, req: &EvalActive, h: &EvalRequestHeader, status: BatchStatus, compute_ns: u64) {
        match req.loan_slice(0) {
            Ok(mut resp) => {
                *resp.user_header_mut() = response_header(h, status, None, 0, compute_ns);
                if let Err(e) = resp.send() {
                    warn!(error = ?e, "sending error response failed");
                }
            }
            Err(e) => warn!(error = ?e, "cannot loan error response"),
        }
        notify_origin(&self.notifier, req.header().node_id());
    }

    /// Validates a received eval request and applies the per-client limits; answers it at once
    /// on error, else returns the job with its loaned response slice.
    fn admit(
        &self,
        state: &mut ServerState,
        sched: &Scheduler,
        req: EvalActive,
        shutting_down: bool,
    ) -> Option<Box<EvalJob>> {
        let received = Instant::now();
        let h = *req.user_header();
        let client = req.origin();
        let pid = req.header().node_id().pid::<Ipc>().ok().map(|p| p.value());
        let n = h.n_particles as usize;
        let validated = if shutting_down {
            Err(BatchStatus::ShuttingDown)
        } else {
            validate_request(
                &h,
                req.payload().len(),
                state.config.max_batch_particles,
                &mut state.registry,
                unix_now_ns(),
            )
        }
        .and_then(|v| {
            let queued = sched.client_particles(client);
            let per_process = state.config.max_clients_per_process;
            if queued.saturating_add(n) > state.config.client_particle_limit()
                || pid.is_some_and(|p| !sched.admits_process(client, p, per_process))
            {
                warn!(batch_id = h.batch_id, n_particles = n, queued, ?pid, "client limit exceeded");
                return Err(BatchStatus::ClientLimit);
            }
            Ok(v)
        });
        let status = match validated {
            Ok(ValidRequest { model, time_left }) => {
                let w = model.record_info().width as usize;
                match req.loan_slice(n * w) {
                    Ok(resp) => {
                        return Some(Box::new(EvalJob {
                            req,
                            resp,
                            header: h,
                            model,
                            received,
                            deadline: time_left.map(|t| received + t),
                            pid,
                            done: 0,
                            busy_ns: 0,
                        }));
                    }
                    Err(e) => {
                        error!(error = ?e, n, w, "cannot loan response slice");
                        BatchStatus::Internal
                    }
                }
            }
            Err(status) => status,
        };
        if status != BatchStatus::ClientLimit {
            warn!(batch_id = h.batch_id, model_id = h.model_id, n_particles = h.n_particles,
                  n_params = h.n_params, len = req.payload().len(), %status, "eval request rejected");
        }
        state.stats.record_failed_batch(status);
        self.send_eval_error(&req, &h, status, received.elapsed().as_nanos() as u64);
        None
    }

    /// Evaluates the next chunk of `job` unless it is cancelled; returns it if unfinished.
    fn advance(&self, state: &mut ServerState, mut job: Box<EvalJob>) -> Option<Box<EvalJob>> {
        let n = job.header.n_particles as usize;
        let w = job.model.record_info().width as usize;
        if !job.req.is_connected() {
            debug!(batch_id = job.header.batch_id, done = job.done, n, "client disconnected: batch dropped");
            state.stats.record_cancelled(&job.resp.payload()[..job.done * w], w, job.busy_ns);
            return None;
        }
        if job.done < n && job.deadline.is_some_and(|d| Instant::now() >= d) {
            self.finish(state, job, BatchStatus::Cancelled);
            return None;
        }
        if job.done < n {
            let d = job.model.dimension();
            let k = chunk_len(
                state.config.chunk_particles,
                state.threads(),
                state.registry.cost_ns(job.header.model_id),
                n - job.done,
            );
            let (lo, hi) = (job.done, job.done + k);
            let t = Instant::now();
            evaluate_batch(
                &state.pool,
                job.model.as_ref(),
                &job.req.payload()[lo * d..hi * d],
                &mut job.resp.payload_mut()[lo * w..hi * w],
            );
            let ns = t.elapsed().as_nanos() as u64;
            state.registry.record_cost(job.header.model_id, ns as f64 / k as f64);
            job.busy_ns += ns;
            job.done = hi;
        }
        if job.done < n {
            return Some(job);
        }
        self.finish(state, job, BatchStatus::Ok);
        None
    }

    /// Sends the response of `job`: `Ok` with all records, or `Cancelled` with the finished
    /// prefix (copied into a response slice of that length).
    fn finish(&self, state: &mut ServerState, job: Box<EvalJob>, status: BatchStatus) {
        let EvalJob { req, resp, header: h, model, received, done, busy_ns, .. } = *job;
        let info = model.record_info();
        let w = info.width as usize;
        let resp = if status == BatchStatus::Ok {
            state.stats.record_batch(resp.payload(), w, busy_ns);
            Ok(resp)
        } else {
            let prefix = resp.payload()[..done * w].to_vec();
            state.stats.record_cancelled(&prefix, w, busy_ns);
            drop(resp);
            req.loan_slice_uninit(prefix.len()).map(|r| r.write_from_slice(&prefix))
        };
        let compute_ns = received.elapsed().as_nanos() as u64;
        match resp {
            Ok(mut resp) => {
                *resp.user_header_mut() = response_header(&h, status, Some(info), done, compute_ns);
                debug!(batch_id = h.batch_id, done, %status, compute_us = compute_ns as f64 * 1e-3, "batch done");
                if let Err(e) = resp.send() {
                    warn!(batch_id = h.batch_id, error = ?e, "sending response failed (client gone?)");
                }
                notify_origin(&self.notifier, req.header().node_id());
            }
            Err(e) => {
                error!(error = ?e, done, w, "cannot loan the response of a cancelled batch");
                self.send_eval_error(&req, &h, BatchStatus::Internal, compute_ns);
            }
        }
    }

    /// Answers a job that will not be evaluated further (shutdown) with `status`.
    fn reject_job(&self, state: &mut ServerState, job: Box<EvalJob>, status: BatchStatus) {
        let EvalJob { req, resp, header, received, .. } = *job;
        drop(resp);
        state.stats.record_failed_batch(status);
        self.send_eval_error(&req, &header, status, received.elapsed().as_nanos() as u64);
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
        } else if h.reserved0 != 0 {
            let e =
                ErrorBody::new(BatchStatus::Malformed, format!("reserved0 is {}, must be 0", h.reserved0));
            (BatchStatus::Malformed, error_reply(&e))
        } else if h.payload_len as usize != payload.len() {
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

    /// Moves every pending request from the ports into the queue (up to its capacity).
    fn collect(&self, state: &mut ServerState, sched: &mut Scheduler) {
        loop {
            let mut received = false;
            if sched.queue.len() < QUEUE_CAPACITY {
                match self.control.receive() {
                    Ok(Some(req)) => {
                        received = true;
                        sched.queue.push_back(Queued { client: req.origin(), work: Work::Control(req) });
                    }
                    Ok(None) => {}
                    Err(e) => warn!(error = ?e, "control receive failed"),
                }
            }
            if sched.queue.len() < QUEUE_CAPACITY {
                match self.eval.receive() {
                    Ok(Some(req)) => {
                        received = true;
                        let client = req.origin();
                        if let Some(job) = self.admit(state, sched, req, false) {
                            sched.queue.push_back(Queued { client, work: Work::Eval(job) });
                        }
                    }
                    Ok(None) => {}
                    Err(e) => warn!(error = ?e, "eval receive failed"),
                }
            }
            if !received {
                return;
            }
        }
    }

    /// One scheduling step (module docs); false when there was nothing to do.
    fn step(&self, state: &mut ServerState, sched: &mut Scheduler) -> bool {
        self.collect(state, sched);
        let Some(Queued { client, work }) = sched.queue.pop_front() else {
            return false;
        };
        let unfinished = match work {
            Work::Control(req) => {
                self.serve_control(state, req, false);
                None
            }
            Work::Eval(job) => self.advance(state, job).map(|job| Queued { client, work: Work::Eval(job) }),
        };
        sched.rotate(client, unfinished);
        true
    }

    /// Serves until the queue and the ports are empty; returns the shutdown reason if SIGINT or
    /// SIGTERM arrived (checked between steps). Cleans up dead nodes every [`TICK`] meanwhile.
    fn serve(&self, node: &Node<Ipc>, state: &mut ServerState, sched: &mut Scheduler) -> Option<Shutdown> {
        loop {
            if let Some(reason) = termination::requested() {
                return Some(reason);
            }
            if sched.last_cleanup.elapsed() >= TICK {
                cleanup_dead_nodes(node);
                sched.last_cleanup = Instant::now();
            }
            if !self.step(state, sched) {
                return None;
            }
        }
    }

    /// Answers everything queued or pending with `shutting_down`.
    fn shut_down(&self, state: &mut ServerState, sched: &mut Scheduler) {
        for Queued { work, .. } in sched.queue.drain(..) {
            match work {
                Work::Control(req) => self.serve_control(state, req, true),
                Work::Eval(job) => self.reject_job(state, job, BatchStatus::ShuttingDown),
            }
        }
        loop {
            let mut received = false;
            if let Ok(Some(req)) = self.control.receive() {
                received = true;
                self.serve_control(state, req, true);
            }
            if let Ok(Some(req)) = self.eval.receive() {
                received = true;
                // Always answered (shutting_down), never queued.
                let _ = self.admit(state, sched, req, true);
            }
            if !received {
                return;
            }
        }
    }
}

fn cleanup_dead_nodes(node: &Node<Ipc>) {
    let c = node.try_cleanup_dead_nodes();
    if c.cleanups + c.failed_cleanups > 0 {
        info!(cleanups = c.cleanups, failed = c.failed_cleanups, "cleaned up dead nodes");
    }
}

/// Runs a server until SIGINT/SIGTERM (SPEC.md §9.1): sets up the services and ports, then
/// serves requests on this thread (scheduling in the module docs), computing each chunk inside
/// the rayon pool. Installs a process-wide SIGINT/SIGTERM handler; every other signal (SIGCONT
/// after SIGSTOP, a debugger detach, …) only wakes the loop, which carries on.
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

    // iceoryx2 installs its signal handlers on first use; a zero wait makes that happen now (and
    // reports a SIGINT/SIGTERM that arrived during setup), so that ours replaces them.
    let early = node.wait(Duration::ZERO).err();
    termination::install().map_err(|e| ServerError::Setup(format!("signal handler: {e}")))?;

    info!(service = %cfg.service, threads = state.threads(), max_batch_particles = cfg.max_batch_particles,
          chunk_particles = cfg.chunk_particles, max_client_particles = cfg.client_particle_limit(),
          max_clients_per_process = cfg.max_clients_per_process, pid = std::process::id(), "prfit-server ready");

    let mut sched = Scheduler::new();
    let reason = if let Some(e) = early {
        info!(reason = ?e, "termination requested during setup");
        Shutdown::Terminate
    } else {
        let mut on_event = |id: WaitSetAttachmentId<Ipc>| {
            if id.has_event_from(&tick_guard) {
                cleanup_dead_nodes(&node);
                sched.last_cleanup = Instant::now();
            }
            if id.has_event_from(&listener_guard)
                && let Err(e) = ports.listener.try_wait(|_| {})
            {
                warn!(error = ?e, "draining request_ready failed");
            }
            // Stop once SIGINT/SIGTERM is recorded (sticky, read again below).
            if ports.serve(&node, &mut state, &mut sched).is_some() {
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        };
        loop {
            match waitset.wait_and_process_once(&mut on_event) {
                // iceoryx2's own handler saw the signal (before ours was installed).
                Ok(WaitSetRunResult::TerminationRequest) => {
                    break termination::requested().unwrap_or(Shutdown::Terminate);
                }
                // `Interrupt` is any signal: only SIGINT/SIGTERM (recorded by ours) stop the loop.
                Ok(_) => {
                    if let Some(reason) = termination::requested() {
                        break reason;
                    }
                }
                Err(e) => return Err(ServerError::EventLoop(format!("{e:?}"))),
            }
        }
    };
    drop(listener_guard);
    drop(tick_guard);

    info!(?reason, "shutting down: answering queued requests with shutting_down");
    ports.shut_down(&mut state, &mut sched);
    let s = state.stats.reply(state.registry.len());
    info!(batches = s.batches, particles = s.particles, compute_s = s.compute_s, "prfit-server stopped");
    Ok(reason)
}
