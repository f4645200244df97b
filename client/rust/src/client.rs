//! The connection to one `prfit-server`: opening the services, control commands and eval
//! batches with responses matched to their requests (schema/README.md §6).

use std::collections::BTreeMap;
use std::hash::{BuildHasher, Hash, Hasher, RandomState};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::client::Client as IoxClient;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::EventOpenError;
use iceoryx2::service::builder::request_response::RequestResponseOpenError;
use iceoryx2::service::port_factory::{event, request_response};
use prfit_schema::control::{
    ControlRequest, LoadModel, LoadModelReply, PingReply, RecordInfo, ServerInfoReply, StatsReply,
    parse_reply,
};
use prfit_schema::{
    BatchStatus, ControlHeader, EvalRequestHeader, EvalResponseHeader, PROTOCOL_VERSION, Record,
    RecordLayout, ServiceNames, parse_model_id,
};
use serde_json::{Map, Value};

use crate::error::{ClientError, ipc, ipc_err};
use crate::{CANCEL_RESERVE, DEFAULT_DEADLINE, MAX_CANCEL_RESERVE};

/// iceoryx2 service flavour of the client: thread-safe ports, so a [`Client`] is `Send` and can
/// be moved to a worker thread (C ABI, Python wheel). Interoperates with the server's `ipc` ports.
type Svc = ipc_threadsafe::Service;
/// A request-response service with slice payloads of `P` and the headers `Rq` and `Rs`.
type SliceFactory<P, Rq, Rs> = request_response::PortFactory<Svc, [P], Rq, [P], Rs>;
type EvalFactory = SliceFactory<f64, EvalRequestHeader, EvalResponseHeader>;
type ControlFactory = SliceFactory<u8, ControlHeader, ControlHeader>;
type EvalPort = IoxClient<Svc, [f64], EvalRequestHeader, [f64], EvalResponseHeader>;
type ControlPort = IoxClient<Svc, [u8], ControlHeader, [u8], ControlHeader>;

/// Longest single wait on the listener before re-checking the response queue.
const WAIT_SLICE: Duration = Duration::from_millis(100);
/// How long a request the server has let go of is still polled for its response before the
/// server counts as gone.
const DISCONNECT_GRACE: Duration = Duration::from_millis(100);
/// Poll interval during [`DISCONNECT_GRACE`].
const DISCONNECT_POLL: Duration = Duration::from_millis(2);
/// Interval of dead-node cleanup while waiting (detects a killed server before the deadline).
const CLEANUP_INTERVAL: Duration = Duration::from_millis(500);
/// Pause between attempts to open the services.
const OPEN_RETRY: Duration = Duration::from_millis(20);

/// Consumer of a successful eval response payload (records) and its header, called once while
/// the response is still in shared memory.
pub type ResponseSink<'a> = dyn FnMut(&[f64], &EvalResponseHeader) -> Result<(), ClientError> + 'a;

/// A loaded model (reply of `load_model`).
#[derive(Debug, Clone, PartialEq)]
pub struct ModelHandle {
    /// Model identifier for [`Client::evaluate`].
    pub model_id: u64,
    /// Canonical description the id is computed from.
    pub description: String,
    /// Parameters per particle.
    pub dim: usize,
    /// Record layout of the results.
    pub record: RecordInfo,
    /// `prfit layout --json` object.
    pub layout: Value,
}

/// Header summary of a successful batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BatchInfo {
    /// Batch identifier.
    pub batch_id: u64,
    /// Number of records.
    pub n_particles: usize,
    /// Record layout.
    pub layout: RecordLayout,
    /// Server compute time, ns.
    pub compute_ns: u64,
}

/// Result of [`Client::evaluate`]: `n_particles` records of `layout.width()` `f64`.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchResult {
    /// Header summary.
    pub info: BatchInfo,
    /// Records, row-major.
    pub records: Vec<f64>,
}

impl BatchResult {
    /// View of record `i`.
    pub fn record(&self, i: usize) -> Option<Record<'_>> {
        self.info.layout.record(&self.records, i)
    }
}

/// Builder of a [`Client`].
#[derive(Debug, Clone)]
pub struct ClientBuilder {
    service: Option<String>,
    deadline: Duration,
    connect_timeout: Option<Duration>,
    initial_max_slice_len: usize,
}

impl Default for ClientBuilder {
    fn default() -> Self {
        Self {
            service: None,
            deadline: DEFAULT_DEADLINE,
            connect_timeout: None,
            initial_max_slice_len: 1 << 14,
        }
    }
}

impl ClientBuilder {
    /// Service prefix (default: `$PRFIT_SERVICE`, else `prfit`).
    pub fn service(mut self, prefix: impl Into<String>) -> Self {
        self.service = Some(prefix.into());
        self
    }

    /// Deadline of every call (default 600 s; zero is raised to 1 ms).
    pub fn deadline(mut self, deadline: Duration) -> Self {
        self.deadline = deadline.max(Duration::from_millis(1));
        self
    }

    /// How long [`ClientBuilder::connect`] waits for the server (default: the deadline).
    pub fn connect_timeout(mut self, timeout: Duration) -> Self {
        self.connect_timeout = Some(timeout);
        self
    }

    /// Initial request slice capacity in `f64` (grows power-of-two on demand).
    pub fn initial_max_slice_len(mut self, len: usize) -> Self {
        self.initial_max_slice_len = len.max(1);
        self
    }

    /// Opens the services, retrying until they exist and a server is attached, and creates the ports.
    pub fn connect(self) -> Result<Client, ClientError> {
        let prefix = self.service.clone().unwrap_or_else(prfit_schema::service_prefix_from_env);
        let names = ServiceNames::new(&prefix);
        let sn = |s: &str| ServiceName::new(s).map_err(|_| ClientError::InvalidServiceName(s.to_owned()));
        let (eval_n, control_n) = (sn(&names.eval)?, sn(&names.control)?);
        let (rq_n, rs_n) = (sn(&names.request_ready)?, sn(&names.response_ready)?);
        let config = prfit_schema::ipc::ipc_config().map_err(|e| ClientError::IpcRoot(e.to_string()))?;
        let node = ipc!(
            "node creation",
            NodeBuilder::new()
                .name(&NodeName::new("prfit-client").map_err(|e| ipc_err("node name")(&e))?)
                .config(&config)
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<Svc>()
        )?;

        let start = Instant::now();
        let timeout = self.connect_timeout.unwrap_or(self.deadline);
        let not_found = || ClientError::ServiceNotFound { service: prefix.clone(), waited: start.elapsed() };
        let retry = Retry { node: &node, start, timeout, not_found: &not_found };

        // Open (never create) each service; retry while it does not exist yet.
        let eval_s: EvalFactory = retry.open(rr_transient, || open_request_response(&node, &eval_n))?;
        let control_s: ControlFactory =
            retry.open(rr_transient, || open_request_response(&node, &control_n))?;
        let rq_s = retry.open(event_transient, || node.service_builder(&rq_n).event().open())?;
        let rs_s = retry.open(event_transient, || node.service_builder(&rs_n).event().open())?;
        retry.until(|| {
            eval_s.dynamic_config().number_of_servers() > 0
                && control_s.dynamic_config().number_of_servers() > 0
        })?;

        // Port creation: on Exceeds* (slots held by dead nodes) clean up and retry (docs/model.md §9.4).
        let listener = retry.port("response_ready listener", || rs_s.listener_builder().create())?;
        let notifier = retry.port("request_ready notifier", || rq_s.notifier_builder().create())?;
        let eval = retry.port("eval client port", || {
            eval_s
                .client_builder()
                .initial_max_slice_len(self.initial_max_slice_len)
                .allocation_strategy(AllocationStrategy::PowerOfTwo)
                .create()
        })?;
        let control = retry.port("control client port", || {
            control_s
                .client_builder()
                .initial_max_slice_len(4096)
                .allocation_strategy(AllocationStrategy::PowerOfTwo)
                .create()
        })?;
        Ok(Client {
            prefix,
            deadline: self.deadline,
            batch_ids: IdSequence::random(&node),
            request_ids: IdSequence::random(&node),
            discarded: 0,
            models: BTreeMap::new(),
            eval,
            control,
            listener,
            notifier,
            _services: (eval_s, control_s, rq_s, rs_s),
            node,
            last_cleanup: Instant::now(),
            in_flight: Vec::new(),
        })
    }
}

/// Opens (never creates) the request-response service `name` with slice payloads of `P` and the
/// request and response headers `Rq` and `Rs` (schema/README.md §2).
fn open_request_response<P, Rq, Rs>(
    node: &Node<Svc>,
    name: &ServiceName,
) -> Result<SliceFactory<P, Rq, Rs>, RequestResponseOpenError>
where
    P: core::fmt::Debug + ZeroCopySend,
    Rq: core::fmt::Debug + ZeroCopySend,
    Rs: core::fmt::Debug + ZeroCopySend,
{
    node.service_builder(name)
        .request_response::<[P], [P]>()
        .request_user_header::<Rq>()
        .response_user_header::<Rs>()
        .open()
}

/// Open errors that go away once the server has (re)created the service.
fn rr_transient(e: &RequestResponseOpenError) -> bool {
    use RequestResponseOpenError as E;
    matches!(
        e,
        E::DoesNotExist
            | E::HangsInCreation
            | E::IsMarkedForDestruction
            | E::ServiceInCorruptedState
            | E::ExceedsMaxNumberOfNodes
    )
}

/// Open errors of event services that go away once the server has (re)created the service.
fn event_transient(e: &EventOpenError) -> bool {
    use EventOpenError as E;
    matches!(
        e,
        E::DoesNotExist | E::HangsInCreation | E::ServiceInCorruptedState | E::ExceedsMaxNumberOfNodes
    )
}

/// Retry policy of [`ClientBuilder::connect`]: everything is bounded by the connect timeout.
struct Retry<'a> {
    node: &'a Node<Svc>,
    start: Instant,
    timeout: Duration,
    not_found: &'a dyn Fn() -> ClientError,
}

impl Retry<'_> {
    fn expired(&self) -> bool {
        self.start.elapsed() >= self.timeout
    }

    /// Opens a service, retrying while `transient(error)` holds.
    fn open<T, E: core::fmt::Debug>(
        &self,
        transient: fn(&E) -> bool,
        mut f: impl FnMut() -> Result<T, E>,
    ) -> Result<T, ClientError> {
        for attempt in 1u32.. {
            match f() {
                Ok(v) => return Ok(v),
                Err(e) if transient(&e) => {
                    if self.expired() {
                        return Err((self.not_found)());
                    }
                    if attempt % 10 == 0 {
                        // Dead nodes may hold the node slots of the service.
                        let _ = self.node.try_cleanup_dead_nodes();
                    }
                    std::thread::sleep(OPEN_RETRY);
                }
                Err(e) => return Err(ipc_err("opening a service")(&e)),
            }
        }
        Err((self.not_found)())
    }

    /// Waits until `ready()` holds.
    fn until(&self, ready: impl Fn() -> bool) -> Result<(), ClientError> {
        while !ready() {
            if self.expired() {
                return Err((self.not_found)());
            }
            std::thread::sleep(OPEN_RETRY);
        }
        Ok(())
    }

    /// Creates a port; failures (typically `Exceeds*` while dead nodes hold the slots) are retried
    /// after a dead-node cleanup, at most 5 times.
    fn port<T, E: core::fmt::Debug>(
        &self,
        op: &'static str,
        mut f: impl FnMut() -> Result<T, E>,
    ) -> Result<T, ClientError> {
        let mut attempt = 0;
        loop {
            match f() {
                Ok(v) => return Ok(v),
                Err(_) if attempt < 5 => {
                    attempt += 1;
                    let _ = self.node.try_cleanup_dead_nodes();
                    std::thread::sleep(OPEN_RETRY);
                }
                Err(e) => return Err(ipc_err(op)(&e)),
            }
        }
    }
}

/// Connection to one `prfit-server` instance (`Send`; methods take `&mut self`, so one call at a
/// time per client — use one client per thread for concurrency).
pub struct Client {
    prefix: String,
    deadline: Duration,
    /// Ids of eval requests (`batch_id`).
    batch_ids: IdSequence,
    /// Ids of control requests (`request_id`).
    request_ids: IdSequence,
    /// Responses discarded because they did not answer the request waited for.
    discarded: u64,
    models: BTreeMap<u64, (LoadModel, usize)>,
    eval: EvalPort,
    control: ControlPort,
    listener: Listener<Svc>,
    notifier: Notifier<Svc>,
    _services: (EvalFactory, ControlFactory, event::PortFactory<Svc>, event::PortFactory<Svc>),
    node: Node<Svc>,
    last_cleanup: Instant,
    /// Requests of [`Client::submit`] not yet collected (at most [`MAX_IN_FLIGHT`]).
    in_flight: Vec<InFlight>,
}

impl core::fmt::Debug for Client {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Client").field("service", &self.prefix).field("deadline", &self.deadline).finish()
    }
}

fn unix_ns(at: SystemTime) -> u64 {
    at.duration_since(UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

/// Outcome of one receive attempt on a pending response.
enum Received<R> {
    /// No response (yet).
    Nothing,
    /// A response to another request (the reason why): discarded.
    Foreign(String),
    /// The response to the request.
    Mine(R),
}

/// Request ids of one client: a random nonzero start, then consecutive values (0 skipped), so
/// that two clients — in particular a client and an earlier one that held the same iceoryx2
/// connection slot — practically never use the same id (schema/README.md §6).
#[derive(Debug, Clone, Copy)]
struct IdSequence(u64);

impl IdSequence {
    /// A sequence starting at a random nonzero value: std's randomly keyed hasher over the process
    /// id, the time, a per-process counter and the iceoryx2 node id.
    fn random(node: &Node<Svc>) -> Self {
        static CREATED: AtomicU64 = AtomicU64::new(0);
        let mut h = RandomState::new().build_hasher();
        std::process::id().hash(&mut h);
        unix_ns(SystemTime::now()).hash(&mut h);
        CREATED.fetch_add(1, Ordering::Relaxed).hash(&mut h);
        node.id().value().hash(&mut h);
        Self(h.finish().max(1))
    }

    fn next(&mut self) -> u64 {
        let id = self.0;
        self.0 = self.0.wrapping_add(1).max(1);
        id
    }
}

/// Why eval response `h` (with `len` payload values) does not answer request `req`, if it does
/// not (schema/README.md §6): `batch_id` and `model_id` must be echoed, `n_particles` must equal
/// the request's (status `ok`) or not exceed it (`cancelled`), and the record width must be the
/// model's (`width`, when known) and fit the payload. Error statuses carry no records.
fn eval_mismatch(
    req: &EvalRequestHeader,
    h: &EvalResponseHeader,
    len: usize,
    width: Option<usize>,
) -> Option<String> {
    if h.batch_id != req.batch_id || h.model_id != req.model_id {
        return Some(format!("batch {} of model {:016x}", h.batch_id, h.model_id));
    }
    let count_ok = match BatchStatus::from_code(h.batch_status) {
        Ok(BatchStatus::Ok) => h.n_particles == req.n_particles,
        Ok(BatchStatus::Cancelled) => h.n_particles <= req.n_particles,
        _ => return None,
    };
    let w = h.record_width as usize;
    if !count_ok
        || h.record_layout().width() != w
        || width.is_some_and(|m| m != w)
        || len != h.n_particles as usize * w
    {
        return Some(format!(
            "status {}, {} records of width {} in {len} values (requested {})",
            h.batch_status, h.n_particles, h.record_width, req.n_particles
        ));
    }
    None
}

impl Client {
    /// A builder with the defaults (service from `$PRFIT_SERVICE` or `prfit`, deadline 600 s).
    pub fn builder() -> ClientBuilder {
        ClientBuilder::default()
    }

    /// Service prefix of this client.
    pub fn service(&self) -> &str {
        &self.prefix
    }

    /// Per-call deadline.
    pub fn deadline(&self) -> Duration {
        self.deadline
    }

    /// Changes the per-call deadline.
    pub fn set_deadline(&mut self, deadline: Duration) {
        self.deadline = deadline.max(Duration::from_millis(1));
    }

    /// Responses this client discarded because they did not answer the request it waited for
    /// (typically the response to a request of an earlier client on the same connection slot,
    /// schema/README.md §6).
    pub fn discarded_responses(&self) -> u64 {
        self.discarded
    }

    /// Counts and logs a discarded response.
    fn discard(&mut self, what: &str, why: &str) {
        self.discarded += 1;
        tracing::warn!(service = %self.prefix, why, "discarded a {what} response that does not answer the request");
    }

    /// Receives with `receive` until a response answers the request, waiting on the
    /// `response_ready` listener in between; responses that `receive` reports as
    /// [`Received::Foreign`] are discarded and the wait continues. Fails at `deadline_at` or when
    /// `connected` turns false without a response.
    fn wait_for<R>(
        &mut self,
        what: &'static str,
        deadline_at: Instant,
        mut receive: impl FnMut() -> Result<Received<R>, ClientError>,
        connected: impl Fn() -> bool,
    ) -> Result<R, ClientError> {
        let mut drain = |client: &mut Self| loop {
            match receive()? {
                Received::Nothing => return Ok(None),
                Received::Mine(r) => return Ok(Some(r)),
                Received::Foreign(why) => client.discard(what, &why),
            }
        };
        loop {
            if let Some(r) = drain(self)? {
                return Ok(r);
            }
            let now = Instant::now();
            if now >= deadline_at {
                return Err(ClientError::Timeout(self.deadline));
            }
            if now.duration_since(self.last_cleanup) >= CLEANUP_INTERVAL {
                self.last_cleanup = now;
                let _ = self.node.try_cleanup_dead_nodes();
            }
            if !connected() {
                // The server dropped the request: either it answered in between (the response may
                // take a moment to become receivable, e.g. while its data segment is mapped) or
                // it is gone.
                let grace = Instant::now() + DISCONNECT_GRACE;
                loop {
                    if let Some(r) = drain(self)? {
                        return Ok(r);
                    }
                    if Instant::now() >= grace {
                        return Err(ClientError::ServerGone);
                    }
                    self.wait_ready(DISCONNECT_POLL)?;
                }
            }
            let slice = (deadline_at - now).min(WAIT_SLICE);
            self.wait_ready(slice)?;
        }
    }

    /// Waits on the `response_ready` listener for at most `timeout`. A signal that interrupts the
    /// wait (a SIGINT the application handles, e.g. `prfit synth` stopping after its iteration in
    /// progress) only wakes it: the caller checks for a response and the deadline again.
    fn wait_ready(&self, timeout: Duration) -> Result<(), ClientError> {
        match self.listener.timed_wait(|_| {}, timeout) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
            Err(e) => Err(ipc_err("waiting on response_ready")(&e)),
        }
    }

    /// Sends one control command (any JSON object with `"cmd"`) and returns the reply body
    /// (`"ok": true` object); a failed command is [`ClientError::Command`].
    pub fn control(&mut self, command: &Value) -> Result<Value, ClientError> {
        let body = serde_json::to_vec(command).map_err(|e| ClientError::InvalidArgument(e.to_string()))?;
        self.control_raw(&body)
    }

    /// Sends raw control payload bytes (normally one JSON object) and returns the reply body.
    /// Replies with another `request_id` are discarded (schema/README.md §6).
    ///
    /// Control commands are idempotent, so a command whose request the server let go of without
    /// a receivable reply (a reply lost in transit, e.g. while a grown data segment is mapped)
    /// is sent once more before [`ClientError::ServerGone`] is reported.
    pub fn control_raw(&mut self, body: &[u8]) -> Result<Value, ClientError> {
        let deadline_at = Instant::now() + self.deadline;
        match self.control_once(body, deadline_at) {
            Err(ClientError::ServerGone) => {
                tracing::warn!("control reply lost in transit: sending the command once more");
                self.control_once(body, deadline_at)
            }
            r => r,
        }
    }

    fn control_once(&mut self, body: &[u8], deadline_at: Instant) -> Result<Value, ClientError> {
        let request_id = self.request_ids.next();
        let mut req = ipc!("loaning a control request", self.control.loan_slice_uninit(body.len()))?;
        *req.user_header_mut() = ControlHeader {
            protocol_version: PROTOCOL_VERSION,
            status: 0,
            request_id,
            payload_len: body.len() as u32,
            reserved0: 0,
        };
        let pending = ipc!("sending a control request", req.write_from_slice(body).send())?;
        if pending.number_of_server_connections() == 0 {
            return Err(ClientError::NoServer);
        }
        ipc!("notifying request_ready", self.notifier.notify())?;
        let bytes = self.wait_for(
            "control",
            deadline_at,
            || {
                let Some(r) = ipc!("receiving a control response", pending.receive())? else {
                    return Ok(Received::Nothing);
                };
                let got = r.user_header().request_id;
                if got != request_id {
                    return Ok(Received::Foreign(format!("request {got} (expected {request_id})")));
                }
                Ok(Received::Mine(r.payload().to_vec()))
            },
            || pending.is_connected(),
        )?;
        parse_reply(&bytes).map_err(ClientError::Command)
    }

    fn typed<T: serde::de::DeserializeOwned>(&mut self, req: &ControlRequest) -> Result<T, ClientError> {
        let cmd = serde_json::to_value(req).map_err(|e| ClientError::InvalidArgument(e.to_string()))?;
        let v = self.control(&cmd)?;
        serde_json::from_value(v).map_err(|e| ClientError::Protocol(format!("reply does not match: {e}")))
    }

    /// `ping`.
    pub fn ping(&mut self) -> Result<PingReply, ClientError> {
        self.typed(&ControlRequest::Ping)
    }

    /// `server_info`.
    pub fn server_info(&mut self) -> Result<ServerInfoReply, ClientError> {
        self.typed(&ControlRequest::ServerInfo)
    }

    /// `stats` (optionally resetting the counters).
    pub fn stats(&mut self, reset: bool) -> Result<StatsReply, ClientError> {
        self.typed(&ControlRequest::Stats { reset })
    }

    /// `load_model`: `structure` (e.g. `6-RUS:G6P4`, `null:17`), `task` (`"hrc"` or task TOML
    /// text), model `options`.
    pub fn load_model(
        &mut self,
        structure: &str,
        task: &str,
        options: Map<String, Value>,
    ) -> Result<ModelHandle, ClientError> {
        let load = LoadModel { structure: structure.to_owned(), task: task.to_owned(), options };
        self.load(load)
    }

    fn load(&mut self, load: LoadModel) -> Result<ModelHandle, ClientError> {
        let reply: LoadModelReply = self.typed(&ControlRequest::LoadModel(load.clone()))?;
        let model_id = parse_model_id(&reply.model_id)
            .ok_or_else(|| ClientError::Protocol(format!("invalid model_id {:?}", reply.model_id)))?;
        self.models.insert(model_id, (load, reply.record.width as usize));
        Ok(ModelHandle {
            model_id,
            description: reply.description,
            dim: reply.dim as usize,
            record: reply.record,
            layout: reply.layout,
        })
    }

    /// `unload_model`; returns whether the server had it loaded.
    pub fn unload_model(&mut self, model_id: u64) -> Result<bool, ClientError> {
        self.models.remove(&model_id);
        let v = self.control(&serde_json::json!({
            "cmd": "unload_model", "model_id": prfit_schema::format_model_id(model_id)
        }))?;
        Ok(v.get("unloaded").and_then(Value::as_bool).unwrap_or(false))
    }

    /// `evaluate_detail`: one particle with per-sample detail (docs/interfaces.md §3 object).
    pub fn evaluate_detail(&mut self, model_id: u64, params: &[f64]) -> Result<Value, ClientError> {
        let v = self.control(&serde_json::json!({
            "cmd": "evaluate_detail", "model_id": prfit_schema::format_model_id(model_id), "params": params
        }))?;
        Ok(v.get("result").cloned().unwrap_or(Value::Null))
    }

    /// Evaluates `n` particles `x` (`n × d` row-major) and returns the records. A batch the server
    /// cancelled is [`ClientError::Cancelled`] without records (use [`Client::evaluate_into`] to
    /// keep those of the finished particles).
    pub fn evaluate(&mut self, model_id: u64, x: &[f64], n: usize) -> Result<BatchResult, ClientError> {
        let mut records = Vec::new();
        let info = self.evaluate_with(model_id, x, n, |payload, _| {
            records.clear();
            records.extend_from_slice(payload);
            Ok(())
        })?;
        Ok(BatchResult { info, records })
    }

    /// Evaluates `n` particles into the caller's buffer `out` (at least `n × record_width`;
    /// only that prefix is written). On [`ClientError::Cancelled`] `{ finished, .. }` the first
    /// `finished × record_width` entries hold the records of the first `finished` particles.
    pub fn evaluate_into(
        &mut self,
        model_id: u64,
        x: &[f64],
        n: usize,
        out: &mut [f64],
    ) -> Result<BatchInfo, ClientError> {
        if let Some((_, width)) = self.models.get(&model_id)
            && out.len() < n.saturating_mul(*width)
        {
            return Err(ClientError::InvalidArgument(format!(
                "output buffer has {} < {n}·{width} entries",
                out.len()
            )));
        }
        self.evaluate_with(model_id, x, n, |payload, _| {
            let have = out.len();
            let dst = out.get_mut(..payload.len()).ok_or_else(|| {
                ClientError::InvalidArgument(format!("output buffer has {have} < {} entries", payload.len()))
            })?;
            dst.copy_from_slice(payload);
            Ok(())
        })
    }

    fn evaluate_with(
        &mut self,
        model_id: u64,
        x: &[f64],
        n: usize,
        mut sink: impl FnMut(&[f64], &EvalResponseHeader) -> Result<(), ClientError>,
    ) -> Result<BatchInfo, ClientError> {
        match self.evaluate_once(model_id, x, n, &mut sink) {
            Err(ClientError::Batch(BatchStatus::UnknownModel)) if self.models.contains_key(&model_id) => {
                // Server restarted or evicted the model: reload it (same id) and retry once.
                let load = self.models[&model_id].0.clone();
                let handle = self.load(load)?;
                if handle.model_id != model_id {
                    return Err(ClientError::Protocol("reloaded model has a different id".into()));
                }
                self.evaluate_once(model_id, x, n, &mut sink)
            }
            r => r,
        }
    }

    fn evaluate_once(
        &mut self,
        model_id: u64,
        x: &[f64],
        n: usize,
        sink: &mut ResponseSink<'_>,
    ) -> Result<BatchInfo, ClientError> {
        let header = self.eval_header(model_id, x, n)?;
        self.send_eval(header, x, sink)
    }

    /// The request header of `n` particles `x` of model `model_id` with a fresh batch id and the
    /// server deadline of schema/README.md §6, step 3.
    fn eval_header(&mut self, model_id: u64, x: &[f64], n: usize) -> Result<EvalRequestHeader, ClientError> {
        if n == 0 || !x.len().is_multiple_of(n) {
            return Err(ClientError::InvalidArgument(format!("{} values for {n} particles", x.len())));
        }
        let d = x.len() / n;
        let (n32, d32) = match (u32::try_from(n), u32::try_from(d)) {
            (Ok(a), Ok(b)) => (a, b),
            _ => return Err(ClientError::InvalidArgument("batch too large".into())),
        };
        let reserve = self.deadline.mul_f64(CANCEL_RESERVE).min(MAX_CANCEL_RESERVE);
        let server_deadline = SystemTime::now() + (self.deadline - reserve);
        Ok(EvalRequestHeader::new(self.batch_ids.next(), model_id, n32, d32, unix_ns(server_deadline)))
    }

    /// Sends a raw eval request with an arbitrary header (for protocol tests and foreign
    /// tooling); the payload is sent as is. Responses that do not answer this header are
    /// discarded (schema/README.md §6). `sink` receives the records of status `ok` and of the
    /// finished particles of status `cancelled` (then the result is [`ClientError::Cancelled`]).
    pub fn send_eval(
        &mut self,
        header: EvalRequestHeader,
        payload: &[f64],
        sink: &mut ResponseSink<'_>,
    ) -> Result<BatchInfo, ClientError> {
        let request = self.send_request(header, payload)?;
        self.wait_for(
            "eval",
            request.deadline_at,
            || receive_eval(&request, sink),
            || request.response.is_connected(),
        )?
    }

    /// Loans, writes and sends one eval request and wakes the server (schema/README.md §6, step 3).
    fn send_request(&mut self, header: EvalRequestHeader, payload: &[f64]) -> Result<InFlight, ClientError> {
        let deadline_at = Instant::now() + self.deadline;
        let width = self.models.get(&header.model_id).map(|(_, w)| *w);
        let mut req = ipc!("loaning an eval request", self.eval.loan_slice_uninit(payload.len()))?;
        *req.user_header_mut() = header;
        let response = ipc!("sending an eval request", req.write_from_slice(payload).send())?;
        if response.number_of_server_connections() == 0 {
            return Err(ClientError::NoServer);
        }
        ipc!("notifying request_ready", self.notifier.notify())?;
        Ok(InFlight { header, width, deadline_at, response })
    }

    /// Sends `n` particles `x` (`n × d` row-major) of model `model_id` and returns at once; the
    /// records are collected with [`Client::poll`] or [`Client::wait`]. At most
    /// [`MAX_IN_FLIGHT`] requests of one client are outstanding at a time (the QoS of
    /// schema/README.md §1), blocking calls included: the server works on them in turn, so
    /// while it evaluates one batch the client prepares or sends the next. Every request keeps its
    /// own deadline (the client's, from submission) and its records are matched to it by batch
    /// id, never mixed. A model the server no longer has is [`ClientError::Batch`]
    /// `(unknown_model)` here (no reload: load it again and resubmit).
    pub fn submit(&mut self, model_id: u64, x: &[f64], n: usize) -> Result<Pending, ClientError> {
        if self.in_flight.len() >= MAX_IN_FLIGHT {
            return Err(ClientError::InvalidArgument(format!(
                "{MAX_IN_FLIGHT} requests are in flight: poll or wait for one first"
            )));
        }
        let header = self.eval_header(model_id, x, n)?;
        let request = self.send_request(header, x)?;
        self.in_flight.push(request);
        Ok(Pending { batch_id: header.batch_id })
    }

    /// Requests submitted and not yet collected.
    pub fn in_flight(&self) -> usize {
        self.in_flight.len()
    }

    /// The result of `pending` if it has arrived (`Ok(None)`: not yet, `pending` stays valid);
    /// never blocks. A result or an error consumes the request: do not poll it again.
    pub fn poll(&mut self, pending: &Pending) -> Result<Option<BatchResult>, ClientError> {
        self.poll_for(pending, Duration::ZERO)
    }

    /// [`Client::poll`] that waits up to `timeout` for the result. Past the request's own
    /// deadline (the client deadline at submission) the request is dropped: [`ClientError::Timeout`].
    pub fn poll_for(
        &mut self,
        pending: &Pending,
        timeout: Duration,
    ) -> Result<Option<BatchResult>, ClientError> {
        let request = self.take_in_flight(pending)?;
        let until =
            Instant::now().checked_add(timeout).map_or(request.deadline_at, |t| t.min(request.deadline_at));
        let mut records = Vec::new();
        let got = self.wait_for(
            "eval",
            until,
            || {
                receive_eval(&request, &mut |payload, _| {
                    records.clear();
                    records.extend_from_slice(payload);
                    Ok(())
                })
            },
            || request.response.is_connected(),
        );
        match got {
            Err(ClientError::Timeout(_)) if Instant::now() < request.deadline_at => {
                self.in_flight.push(request);
                Ok(None)
            }
            r => Ok(Some(BatchResult { info: r??, records })),
        }
    }

    /// Blocks until the result of `pending` arrives or its deadline passes
    /// ([`ClientError::Timeout`]); the records of a batch the server cancelled are dropped
    /// ([`ClientError::Cancelled`]).
    pub fn wait(&mut self, pending: Pending) -> Result<BatchResult, ClientError> {
        self.poll_for(&pending, Duration::MAX)?.ok_or(ClientError::Timeout(self.deadline))
    }

    /// Removes the request of `pending` from the in-flight list.
    fn take_in_flight(&mut self, pending: &Pending) -> Result<InFlight, ClientError> {
        let i =
            self.in_flight.iter().position(|r| r.header.batch_id == pending.batch_id).ok_or_else(|| {
                ClientError::InvalidArgument(format!(
                    "batch {} is not in flight on this client",
                    pending.batch_id
                ))
            })?;
        Ok(self.in_flight.swap_remove(i))
    }
}

/// Most eval requests one client has outstanding at a time ([`Client::submit`]): the
/// `max_active_requests_per_client` of the eval service (schema/README.md §1).
pub const MAX_IN_FLIGHT: usize = 2;

/// An eval request sent by [`Client::submit`], not yet collected: the ticket for
/// [`Client::poll`] and [`Client::wait`] on the client that sent it.
#[derive(Debug, PartialEq, Eq)]
#[must_use = "a submitted batch occupies one of the client's in-flight slots until it is collected"]
pub struct Pending {
    batch_id: u64,
}

impl Pending {
    /// The `batch_id` of the request (echoed by its response).
    pub fn batch_id(&self) -> u64 {
        self.batch_id
    }
}

/// An eval request on the wire: its header, deadline and pending response.
struct InFlight {
    header: EvalRequestHeader,
    /// Record width of the model, if this client loaded it.
    width: Option<usize>,
    deadline_at: Instant,
    response: PendingResponse<Svc, [f64], EvalRequestHeader, [f64], EvalResponseHeader>,
}

/// One receive attempt on `request` (schema/README.md §6, step 5): a response that does not answer
/// it is [`Received::Foreign`]; the records of status `ok` and `cancelled` go to `sink`.
fn receive_eval(
    request: &InFlight,
    sink: &mut ResponseSink<'_>,
) -> Result<Received<Result<BatchInfo, ClientError>>, ClientError> {
    let Some(r) = ipc!("receiving an eval response", request.response.receive())? else {
        return Ok(Received::Nothing);
    };
    let (header, h) = (&request.header, *r.user_header());
    if let Some(why) = eval_mismatch(header, &h, r.payload().len(), request.width) {
        return Ok(Received::Foreign(why));
    }
    let finished = h.n_particles as usize;
    let outcome = match BatchStatus::from_code(h.batch_status) {
        Ok(BatchStatus::Ok) => Ok(BatchInfo {
            batch_id: h.batch_id,
            n_particles: finished,
            layout: h.record_layout(),
            compute_ns: h.compute_ns,
        }),
        Ok(BatchStatus::Cancelled) => {
            Err(ClientError::Cancelled { finished, requested: header.n_particles as usize })
        }
        Ok(s) => return Ok(Received::Mine(Err(ClientError::Batch(s)))),
        Err(c) => return Ok(Received::Mine(Err(ClientError::UnknownStatus(c)))),
    };
    sink(r.payload(), &h)?;
    Ok(Received::Mine(outcome))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn client_is_send() {
        fn assert_send<T: Send>() {}
        assert_send::<Client>();
    }

    /// The response the server sends for `req` with `status`, `n` records of width 9.
    fn response(req: &EvalRequestHeader, status: BatchStatus, n: u32) -> EvalResponseHeader {
        EvalResponseHeader {
            protocol_version: PROTOCOL_VERSION,
            batch_status: status.code(),
            batch_id: req.batch_id,
            model_id: req.model_id,
            n_particles: n,
            record_width: 9,
            n_objectives: 2,
            n_constraints: 1,
            compute_ns: 0,
        }
    }

    #[test]
    fn responses_must_echo_the_request() {
        let req = EvalRequestHeader::new(0x1234_5678_9abc_def0, 42, 8, 3, 0);
        let ok = response(&req, BatchStatus::Ok, 8);
        assert_eq!(eval_mismatch(&req, &ok, 72, Some(9)), None);
        assert_eq!(eval_mismatch(&req, &ok, 72, None), None);
        let other = [
            (EvalResponseHeader { batch_id: 1, ..ok }, 72, Some(9)),
            (EvalResponseHeader { model_id: 43, ..ok }, 72, Some(9)),
            (EvalResponseHeader { n_particles: 7, ..ok }, 63, Some(9)),
            (EvalResponseHeader { n_particles: 9, ..ok }, 81, Some(9)),
            (ok, 72, Some(31)),
            (ok, 71, Some(9)),
            (EvalResponseHeader { record_width: 8, ..ok }, 64, None),
        ];
        for (h, len, width) in other {
            assert!(eval_mismatch(&req, &h, len, width).is_some(), "{h:?}, {len} values, width {width:?}");
        }
        // `cancelled`: fewer records than requested, never more.
        let cut = response(&req, BatchStatus::Cancelled, 3);
        assert_eq!(eval_mismatch(&req, &cut, 27, Some(9)), None);
        assert!(eval_mismatch(&req, &EvalResponseHeader { n_particles: 9, ..cut }, 81, Some(9)).is_some());
        // Errors carry no records; only the ids are checked.
        let err = EvalResponseHeader { record_width: 0, ..response(&req, BatchStatus::UnknownModel, 0) };
        assert_eq!(eval_mismatch(&req, &err, 0, Some(9)), None);
        assert!(eval_mismatch(&req, &EvalResponseHeader { batch_id: 7, ..err }, 0, Some(9)).is_some());
    }

    #[test]
    fn id_sequences_skip_zero() {
        let mut ids = IdSequence(u64::MAX);
        assert_eq!([ids.next(), ids.next(), ids.next()], [u64::MAX, 1, 2]);
    }

    #[test]
    fn connect_times_out_without_server() {
        let t = Instant::now();
        let e = Client::builder()
            .service(format!("prfit-client-unit-{}", std::process::id()))
            .connect_timeout(Duration::from_millis(100))
            .connect()
            .unwrap_err();
        assert!(matches!(e, ClientError::ServiceNotFound { .. }), "{e:?}");
        assert!(t.elapsed() < Duration::from_secs(5));
    }

    #[test]
    fn invalid_service_name_is_reported() {
        let e = Client::builder().service("").connect_timeout(Duration::ZERO).connect().unwrap_err();
        assert!(
            matches!(e, ClientError::InvalidServiceName(_) | ClientError::ServiceNotFound { .. }),
            "{e:?}"
        );
    }
}
