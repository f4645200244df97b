//! The I/O thread of the server (docs/model.md §9.1–§9.4): a WaitSet on the `request_ready` listener
//! plus a 1 s interval, the serving loop that moves requests between the iceoryx2 ports
//! (`crate::ipc`) and the transport-free protocol (`crate::protocol`) and scheduler
//! (`crate::scheduler`, schema/README.md §6), batch evaluation inside the rayon pool, targeted
//! `response_ready` notifications, and the graceful shutdown on SIGINT/SIGTERM.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::time::{Duration, Instant};

use iceoryx2::identifiers::UniqueClientId;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use prfit_schema::{BatchStatus, EvalRequestHeader, qos};
use tracing::{debug, error, info, warn};

use crate::config::ServerConfig;
use crate::ipc::{
    ControlActive, EvalActive, Ipc, IpcBatch, Ports, ServerError, cleanup_dead_nodes, create_node,
};
use crate::model::ModelFactory;
use crate::protocol::{control_reply, response_header, unix_now_ns, validate_request};
use crate::scheduler::{Advance, Batch, Chunk, ChunkDone, POOL_DEPTH, Progress, Queued, Scheduler, Work};
use crate::state::ServerState;

/// WaitSet interval: dead-node cleanup and a fallback poll of the request queues; also the
/// cleanup interval while batches are being computed (a killed client is noticed after it).
const TICK: Duration = Duration::from_secs(1);
/// Requests the scheduler holds at most: every client port of both request-response services
/// with all its active requests (QoS, README §1).
const QUEUE_CAPACITY: usize = 2 * qos::MAX_CLIENTS * qos::MAX_ACTIVE_REQUESTS_PER_CLIENT;
/// Longest wait for a chunk in the pool before the ports are polled again: a request that
/// arrives while the pool is busy is received after at most this long.
const POOL_POLL: Duration = Duration::from_micros(500);
/// How long the I/O thread polls the request queues after its last step before it blocks on the
/// WaitSet: a client that sends its next request right after a response (a benchmark loop, an
/// optimizer's next iteration) is served without the wake-up of a blocked thread. Bounded, so
/// an idle server uses no CPU.
const IDLE_SPIN: Duration = Duration::from_micros(20);

/// The request queue of the I/O thread over the iceoryx2 ports.
type Queue = Scheduler<UniqueClientId, IpcBatch, ControlActive>;
/// An accepted eval batch on the iceoryx2 ports.
type IpcJob = Box<Batch<IpcBatch>>;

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

/// The serving side of the I/O thread: the ports, the server state and the queue.
struct Io<'a> {
    node: &'a Node<Ipc>,
    ports: &'a Ports,
    state: ServerState,
    queue: Queue,
    last_cleanup: Instant,
    /// Chunks in the pool (at most [`POOL_DEPTH`]).
    in_pool: usize,
    /// Where the pool sends finished chunks, and where the I/O thread takes them.
    chunks: (Sender<ChunkDone>, Receiver<ChunkDone>),
}

impl Io<'_> {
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
        self.ports.notify_origin(req.header().node_id());
    }

    /// Validates a received eval request and applies the per-client limits; answers it at once
    /// on error, else returns the batch with its loaned response slice.
    fn admit(&mut self, req: EvalActive, shutting_down: bool) -> Option<IpcJob> {
        let received = Instant::now();
        let h = *req.user_header();
        let client = req.origin();
        let pid = req.header().node_id().pid::<Ipc>().ok().map(|p| p.value());
        let validated = if shutting_down {
            Err(BatchStatus::ShuttingDown)
        } else {
            let state = &mut self.state;
            validate_request(
                &h,
                req.payload().len(),
                state.config.max_batch_particles,
                &mut state.registry,
                unix_now_ns(),
            )
        }
        .and_then(|v| self.queue.check_limits(&self.state.config, client, pid, &h).map(|()| v));
        let status = match validated {
            Ok(valid) => {
                let (n, w) = (h.n_particles as usize, valid.model.record_info().width as usize);
                match req.loan_slice(n * w) {
                    Ok(resp) => {
                        return Some(Box::new(Batch::new(IpcBatch { req, resp }, h, valid, received, pid)));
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
        self.state.stats.record_failed_batch(status);
        self.send_eval_error(&req, &h, status, received.elapsed().as_nanos() as u64);
        None
    }

    /// Sends the response of `job`: `Ok` with all records, or `Cancelled` with the finished
    /// prefix (copied into a response slice of that length).
    fn finish(&mut self, job: IpcJob, status: BatchStatus) {
        let len = job.record_response(&mut self.state.stats, status);
        let Batch { port: IpcBatch { req, resp }, header: h, model, received, done, .. } = *job;
        let resp = if status == BatchStatus::Ok {
            Ok(resp)
        } else {
            let prefix = resp.payload()[..len].to_vec();
            drop(resp);
            req.loan_slice_uninit(len).map(|r| r.write_from_slice(&prefix))
        };
        let compute_ns = received.elapsed().as_nanos() as u64;
        match resp {
            Ok(mut resp) => {
                *resp.user_header_mut() =
                    response_header(&h, status, Some(model.record_info()), done, compute_ns);
                debug!(batch_id = h.batch_id, done, %status, compute_us = compute_ns as f64 * 1e-3, "batch done");
                if let Err(e) = resp.send() {
                    warn!(batch_id = h.batch_id, error = ?e, "sending response failed (client gone?)");
                }
                self.ports.notify_origin(req.header().node_id());
            }
            Err(e) => {
                error!(error = ?e, done, len, "cannot loan the response of a cancelled batch");
                self.send_eval_error(&req, &h, BatchStatus::Internal, compute_ns);
            }
        }
    }

    /// Answers a batch that will not be evaluated further (shutdown) with `status`.
    fn reject(&mut self, job: IpcJob, status: BatchStatus) {
        let Batch { port: IpcBatch { req, resp }, header, received, .. } = *job;
        drop(resp);
        self.state.stats.record_failed_batch(status);
        self.send_eval_error(&req, &header, status, received.elapsed().as_nanos() as u64);
    }

    fn serve_control(&mut self, req: ControlActive, shutting_down: bool) {
        let state = &mut self.state;
        let (header, body) =
            control_reply(req.user_header(), req.payload(), shutting_down, |p| state.handle_control(p));
        match req.loan_slice_uninit(body.len()) {
            Ok(mut resp) => {
                *resp.user_header_mut() = header;
                if let Err(e) = resp.write_from_slice(&body).send() {
                    warn!(error = ?e, "sending control response failed");
                }
            }
            Err(e) => error!(error = ?e, "cannot loan control response"),
        }
        self.ports.notify_origin(req.header().node_id());
    }

    /// Moves every pending request from the ports into the queue (up to its capacity).
    fn collect(&mut self) {
        loop {
            let mut received = false;
            if !self.queue.is_full() {
                match self.ports.control.receive() {
                    Ok(Some(req)) => {
                        received = true;
                        self.queue.push(req.origin(), Work::Control(req));
                    }
                    Ok(None) => {}
                    Err(e) => warn!(error = ?e, "control receive failed"),
                }
            }
            if !self.queue.is_full() {
                match self.ports.eval.receive() {
                    Ok(Some(req)) => {
                        received = true;
                        let client = req.origin();
                        if let Some(job) = self.admit(req, false) {
                            self.queue.push(client, Work::Eval(job));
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

    /// One scheduling step (`crate::scheduler`): serves the first request with a step to take
    /// (a control command, or a chunk of a batch: on this thread or handed to the pool); false
    /// when the pool is full or no queued request has a step to take.
    fn step(&mut self) -> bool {
        self.collect();
        if self.in_pool >= POOL_DEPTH {
            return false;
        }
        let Some(i) = self.queue.next_ready() else {
            return false;
        };
        let Some(queued) = self.queue.get_mut(i) else {
            return false;
        };
        let client = queued.client;
        match &mut queued.work {
            Work::Control(_) => {
                if let Some(Queued { work: Work::Control(req), .. }) = self.queue.take(i) {
                    self.serve_control(req, false);
                }
            }
            Work::Eval(job) => match job.advance(&mut self.state, self.in_pool == 0) {
                Advance::Pool(chunk) => self.spawn(chunk),
                Advance::Progress(progress) => self.settle(i, progress),
            },
        }
        self.queue.rotate(client);
        true
    }

    /// Hands `chunk` to the pool; its result comes back on `self.chunks`.
    fn spawn(&mut self, chunk: Chunk) {
        let done = self.chunks.0.clone();
        self.in_pool += 1;
        self.state.pool.spawn(move || {
            // The receiver lives as long as the server loop; a send after it is gone is moot.
            let _ = done.send(chunk.run());
        });
    }

    /// Takes back a chunk from the pool into its batch (discarded if the batch was dropped or
    /// answered meanwhile).
    fn complete(&mut self, chunk: ChunkDone) {
        self.in_pool -= 1;
        let Some(i) = self.queue.find_batch(chunk.seq) else {
            return;
        };
        if let Some(Queued { work: Work::Eval(job), .. }) = self.queue.get_mut(i) {
            let progress = job.complete(&mut self.state, chunk);
            self.settle(i, progress);
        }
    }

    /// Answers (or drops) the batch at queue index `i` if `progress` says it is done.
    fn settle(&mut self, i: usize, progress: Progress) {
        if progress == Progress::Unfinished {
            return;
        }
        if let Some(Queued { work: Work::Eval(job), .. }) = self.queue.take(i)
            && let Progress::Respond(status) = progress
        {
            self.finish(job, status);
        }
    }

    /// Whether a request arrived within [`IDLE_SPIN`] (polling the request queues).
    fn spin_for_request(&self) -> bool {
        if let Err(e) = self.ports.listener.try_wait(|_| {}) {
            warn!(error = ?e, "draining request_ready failed");
        }
        let until = Instant::now() + IDLE_SPIN;
        loop {
            if self.ports.eval.has_requests().unwrap_or(false)
                || self.ports.control.has_requests().unwrap_or(false)
            {
                return true;
            }
            if Instant::now() >= until {
                return false;
            }
            std::hint::spin_loop();
        }
    }

    /// Cleans up dead nodes and restarts the [`TICK`] interval.
    fn cleanup(&mut self) {
        cleanup_dead_nodes(self.node);
        self.last_cleanup = Instant::now();
    }

    /// Serves until the queue, the pool and the ports are empty; returns the shutdown reason if
    /// SIGINT or SIGTERM arrived (checked between steps). While chunks are in the pool and no
    /// step can be taken it waits for one of them, polling the ports every [`POOL_POLL`]; once
    /// idle it polls them for [`IDLE_SPIN`] before returning. Cleans up dead nodes every
    /// [`TICK`] meanwhile.
    fn serve(&mut self) -> Option<Shutdown> {
        loop {
            if let Some(reason) = termination::requested() {
                return Some(reason);
            }
            if self.last_cleanup.elapsed() >= TICK {
                self.cleanup();
            }
            while let Ok(chunk) = self.chunks.1.try_recv() {
                self.complete(chunk);
            }
            if self.step() {
                continue;
            }
            if self.in_pool == 0 {
                if self.spin_for_request() {
                    continue;
                }
                return None;
            }
            // Never disconnected: the I/O thread holds a sender.
            if let Ok(chunk) = self.chunks.1.recv_timeout(POOL_POLL) {
                self.complete(chunk);
            }
        }
    }

    /// Answers everything queued or pending with `shutting_down`.
    fn shut_down(&mut self) {
        let queued: Vec<_> = self.queue.drain().collect();
        for q in queued {
            match q.work {
                Work::Control(req) => self.serve_control(req, true),
                Work::Eval(job) => self.reject(job, BatchStatus::ShuttingDown),
            }
        }
        loop {
            let mut received = false;
            if let Ok(Some(req)) = self.ports.control.receive() {
                received = true;
                self.serve_control(req, true);
            }
            if let Ok(Some(req)) = self.ports.eval.receive() {
                received = true;
                // Always answered (shutting_down), never queued.
                let _ = self.admit(req, true);
            }
            if !received {
                return;
            }
        }
    }
}

/// Runs a server until SIGINT/SIGTERM (docs/model.md §9.1): sets up the services and ports, then
/// serves requests on this thread (scheduling in `crate::scheduler`), computing each chunk
/// inside the rayon pool. Installs a process-wide SIGINT/SIGTERM handler; every other signal
/// (SIGCONT after SIGSTOP, a debugger detach, …) only wakes the loop, which carries on.
pub fn run(config: ServerConfig, factory: Arc<dyn ModelFactory>) -> Result<Shutdown, ServerError> {
    let state = ServerState::new(config, factory)?;
    let cfg = state.config.clone();
    let node = create_node()?;
    let ports = Ports::open(&node, &cfg)?;

    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Ipc>()
        .map_err(ServerError::ipc("waitset"))?;
    let listener_guard =
        waitset.attach_notification(&ports.listener).map_err(ServerError::ipc("waitset listener"))?;
    let tick_guard = waitset.attach_interval(TICK).map_err(ServerError::ipc("waitset interval"))?;

    // iceoryx2 installs its signal handlers on first use; a zero wait makes that happen now (and
    // reports a SIGINT/SIGTERM that arrived during setup), so that ours replaces them.
    let early = node.wait(Duration::ZERO).err();
    termination::install().map_err(ServerError::SignalHandler)?;

    info!(service = %cfg.service, threads = state.threads(), max_batch_particles = cfg.max_batch_particles,
          chunk_particles = cfg.chunk_particles, max_client_particles = cfg.client_particle_limit(),
          max_clients_per_process = cfg.max_clients_per_process, pid = std::process::id(), "prfit-server ready");

    let mut io = Io {
        node: &node,
        ports: &ports,
        state,
        queue: Scheduler::new(QUEUE_CAPACITY),
        last_cleanup: Instant::now(),
        in_pool: 0,
        chunks: channel(),
    };
    let reason = if let Some(e) = early {
        info!(reason = ?e, "termination requested during setup");
        Shutdown::Terminate
    } else {
        let mut on_event = |id: WaitSetAttachmentId<Ipc>| {
            if id.has_event_from(&tick_guard) {
                io.cleanup();
            }
            if id.has_event_from(&listener_guard)
                && let Err(e) = ports.listener.try_wait(|_| {})
            {
                warn!(error = ?e, "draining request_ready failed");
            }
            // Stop once SIGINT/SIGTERM is recorded (sticky, read again below).
            if io.serve().is_some() { CallbackProgression::Stop } else { CallbackProgression::Continue }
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
                Err(e) => return Err(ServerError::EventLoop(e)),
            }
        }
    };
    drop(listener_guard);
    drop(tick_guard);

    info!(?reason, "shutting down: answering queued requests with shutting_down");
    io.shut_down();
    let s = io.state.stats.reply(io.state.registry.len());
    info!(batches = s.batches, particles = s.particles, compute_s = s.compute_s, "prfit-server stopped");
    Ok(reason)
}
