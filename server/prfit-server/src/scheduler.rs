//! Scheduling of received requests without the transport (schema/README.md §6): the bounded
//! queue with round robin per client port, the per-client admission limits, and the chunk by
//! chunk progress of eval batches with their cancellation decisions.
//!
//! The transport supplies the client key `K` (an iceoryx2 client port id in the server), the
//! control request type `C`, and for eval batches a [`BatchPort`]: the received parameters and
//! the loaned response records.
//!
//! Order: the I/O thread moves all pending requests into the queue; a step serves the first
//! request that has a step to take ([`Scheduler::next_ready`]: a control command completely, an
//! eval batch for one chunk), then [`Scheduler::rotate`] moves every queued request of that
//! client port behind all others, so client ports take turns (FIFO within one). A chunk goes to
//! the pool as a [`Chunk`] without waiting for it: up to [`POOL_DEPTH`] chunks of any batches are
//! in the pool at a time, so a worker that finished its share of one chunk takes the particles
//! of the next instead of idling while the slowest particle of the first runs; its records come
//! back as a [`ChunkDone`] ([`Batch::complete`]). A batch whose deadline passes is cancelled
//! with its finished prefix: the deadline is checked before each chunk and, inside a chunk, before
//! every particle (`run_batch_until`). One whose client disconnected is dropped between chunks.

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use prfit_schema::{BatchStatus, EvalRequestHeader};
use tracing::{debug, warn};

use crate::batch::{eval_us_sum, run_inline_until, run_par_until};
use crate::config::ServerConfig;
use crate::model::ServedModel;
use crate::protocol::ValidRequest;
use crate::state::ServerState;
use crate::stats::ServerStats;

/// Target compute time of one automatic chunk (`chunk_particles = 0`): long enough that the
/// per-chunk overhead (one dispatch to the pool, some µs) is negligible, short enough that a small
/// batch of another client waits at most this long per queued client.
pub const AUTO_CHUNK_TARGET: Duration = Duration::from_millis(5);

/// Particles per automatic chunk while a model's cost is still unknown (times the pool size), and
/// the least an automatic chunk holds per thread on a pool of several: a chunk ends when its
/// slowest particle does, so with one particle per thread a pool of two idles for the difference
/// of two particles' costs (up to 10⁴×, docs/model.md §10.2) after every chunk; with four per
/// thread, taken one at a time ([`crate::batch::run_batch`]) and clients that send the expensive
/// particles first, the idle tail is about one cheap particle.
const MIN_PARTICLES_PER_THREAD: usize = 4;

/// Particles in the next chunk of a batch with `remaining` particles left: `configured`
/// (`chunk_particles`) if nonzero, else about [`AUTO_CHUNK_TARGET`] at the measured `cost_ns` per
/// particle and at least [`MIN_PARTICLES_PER_THREAD`] per thread with a pool of several (the
/// probe while the cost is unknown), rounded up to a multiple of `threads`. Always in
/// `1..=remaining` (for `remaining ≥ 1`).
pub fn chunk_len(configured: usize, threads: usize, cost_ns: Option<f64>, remaining: usize) -> usize {
    let threads = threads.max(1);
    let n = if configured > 0 {
        configured
    } else {
        let auto = match cost_ns {
            Some(ns) if ns > 0.0 => (AUTO_CHUNK_TARGET.as_nanos() as f64 / ns).min(u32::MAX as f64) as usize,
            Some(_) => usize::MAX,
            None => MIN_PARTICLES_PER_THREAD * threads,
        };
        let least = if threads > 1 { MIN_PARTICLES_PER_THREAD * threads } else { 1 };
        auto.max(least).div_ceil(threads).saturating_mul(threads)
    };
    n.clamp(1, remaining.max(1))
}

/// Longest estimated compute time (on one thread) of a chunk that the serving thread evaluates
/// itself instead of handing it to the pool: about one hand-off to the pool and back (waking a
/// worker and being woken again, some µs; docs/model.md §10.3 IPC budget).
pub const INLINE_CHUNK: Duration = Duration::from_micros(20);

/// Whether the serving thread evaluates a chunk of `k` particles itself while the pool is idle
/// (bit-identical records, [`crate::batch::run_inline`]): always with a pool of one worker (the
/// serving thread would only wait for it), else when `k` particles at the measured `eval_ns` per
/// particle on one thread take at most [`INLINE_CHUNK`]. A model of unknown cost goes to the pool.
pub fn runs_inline(threads: usize, eval_ns: Option<f64>, k: usize) -> bool {
    threads <= 1 || eval_ns.is_some_and(|ns| ns * k as f64 <= INLINE_CHUNK.as_nanos() as f64)
}

/// The transport side of one accepted eval batch.
pub trait BatchPort {
    /// The loaned response records, `n_particles × record_width`.
    fn records(&self) -> &[f64];
    /// The received parameters (`n_particles × n_params`, row-major) and the writable records.
    fn params_and_records_mut(&mut self) -> (&[f64], &mut [f64]);
    /// Whether the client still waits for the response.
    fn is_connected(&self) -> bool;
}

/// Chunks in the evaluation pool at a time, over all batches: the one the workers evaluate and
/// one queued behind it, so the tail of a chunk (its slowest particle; costs differ by up to
/// 10⁴×, docs/model.md §10.2) never idles a worker while admitted work exists.
pub const POOL_DEPTH: usize = 2;

/// Source of [`Batch::seq`].
static NEXT_SEQ: AtomicU64 = AtomicU64::new(0);

/// An accepted eval batch, evaluated chunk by chunk into its response records.
pub struct Batch<P> {
    /// Parameters and response records.
    pub port: P,
    /// The request header.
    pub header: EvalRequestHeader,
    /// The model of `header.model_id`.
    pub model: Arc<dyn ServedModel>,
    /// Monotonic receipt time (start of `compute_ns`).
    pub received: Instant,
    /// `deadline_unix_ns` converted once at receipt.
    pub deadline: Option<Instant>,
    /// Process of the client's node (for `max_clients_per_process`).
    pub pid: Option<i32>,
    /// Number of the batch, unique in this process: matches a [`ChunkDone`] to its batch.
    pub seq: u64,
    /// Particles finished (a prefix in request order).
    pub done: usize,
    /// Time spent evaluating chunks, ns (the `stats` compute time).
    pub busy_ns: u64,
    /// Particles handed to chunks so far (`done ≤ next ≤ n_particles`).
    next: usize,
    /// Chunks of this batch in the pool.
    in_pool: usize,
    /// Finished ranges `lo .. end` of chunks past `done` (they finished before an earlier one).
    ahead: Vec<(usize, usize)>,
    /// The first particle left unevaluated because the deadline passed.
    stopped: Option<usize>,
}

/// What [`Batch::advance`] and [`Batch::complete`] left the batch in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Progress {
    /// More chunks to go, or chunks in the pool: keep it queued.
    Unfinished,
    /// To be answered with this status: `ok` (all records) or `cancelled` (the finished prefix,
    /// deadline passed).
    Respond(BatchStatus),
    /// The client disconnected: dropped without a response (counted as `cancelled`); results
    /// of its chunks still in the pool are discarded.
    Dropped,
}

/// The outcome of one step of a batch ([`Batch::advance`]).
pub enum Advance {
    /// A chunk for the pool; its [`ChunkDone`] goes back to [`Batch::complete`].
    Pool(Chunk),
    /// No chunk for the pool (one ran on the serving thread, or there is none to start).
    Progress(Progress),
}

/// A chunk handed to the pool: its own copy of the rows, so it runs while the serving thread
/// goes on with other requests.
pub struct Chunk {
    /// [`Batch::seq`] of its batch.
    pub seq: u64,
    /// Index of its first particle in the batch.
    pub lo: usize,
    params: Vec<f64>,
    model: Arc<dyn ServedModel>,
    deadline: Option<Instant>,
}

/// The records of a [`Chunk`] evaluated in the pool.
pub struct ChunkDone {
    /// [`Batch::seq`] of its batch.
    pub seq: u64,
    lo: usize,
    /// `k × record_width`; only the first `stopped.unwrap_or(k)` records are evaluated.
    records: Vec<f64>,
    /// As [`crate::batch::run_batch_until`] returns it.
    stopped: Option<usize>,
    /// Wall time of the chunk on the pool, ns.
    ns: u64,
}

impl Chunk {
    /// Evaluates the chunk in the **current** rayon pool (on a worker of the evaluation pool):
    /// every particle a job of its own, the deadline checked before each.
    pub fn run(self) -> ChunkDone {
        let model = self.model.as_ref();
        let k = self.params.len() / model.dimension().max(1);
        let mut records = vec![f64::NAN; k * model.record_info().width as usize];
        let t = Instant::now();
        let stopped = run_par_until(model, &self.params, &mut records, self.deadline);
        ChunkDone { seq: self.seq, lo: self.lo, records, stopped, ns: t.elapsed().as_nanos() as u64 }
    }
}

impl<P: BatchPort> Batch<P> {
    /// The batch of a request validated at `received` by the client of process `pid`.
    pub fn new(
        port: P,
        header: EvalRequestHeader,
        valid: ValidRequest,
        received: Instant,
        pid: Option<i32>,
    ) -> Self {
        let deadline = valid.time_left.map(|t| received + t);
        Self {
            port,
            header,
            model: valid.model,
            received,
            deadline,
            pid,
            seq: NEXT_SEQ.fetch_add(1, Ordering::Relaxed),
            done: 0,
            busy_ns: 0,
            next: 0,
            in_pool: 0,
            ahead: Vec::new(),
            stopped: None,
        }
    }

    /// Record width of the model, in `f64`.
    pub fn width(&self) -> usize {
        self.model.record_info().width as usize
    }

    fn n(&self) -> usize {
        self.header.n_particles as usize
    }

    /// Whether [`Batch::advance`] has something to do: no chunk of the batch is in the pool (it
    /// starts one or decides the response), or particles are left to hand out.
    pub fn wants_step(&self) -> bool {
        self.in_pool == 0 || (self.stopped.is_none() && self.next < self.n())
    }

    /// Takes the next step unless the client disconnected (dropped, its finished prefix counted
    /// in the statistics) or the deadline passed (cancelled once no chunk is in the pool): the
    /// next chunk of [`chunk_len`] particles at the model's measured cost. With `pool_idle`, a
    /// small or cheap chunk is evaluated on this thread ([`runs_inline`]); else it goes to the
    /// pool ([`Advance::Pool`]).
    pub fn advance(&mut self, state: &mut ServerState, pool_idle: bool) -> Advance {
        let n = self.n();
        if !self.port.is_connected() {
            return Advance::Progress(self.drop_disconnected(state));
        }
        if self.stopped.is_none() && self.next < n && self.deadline.is_some_and(|d| Instant::now() >= d) {
            self.stopped = Some(self.next);
        }
        if self.stopped.is_some() || self.next == n {
            return Advance::Progress(self.settled());
        }
        let (id, d, w) = (self.header.model_id, self.model.dimension(), self.width());
        let k = chunk_len(
            state.config.chunk_particles,
            state.threads(),
            state.registry.cost_ns(id),
            n - self.next,
        );
        let (lo, hi) = (self.next, self.next + k);
        self.next = hi;
        if pool_idle && runs_inline(state.threads(), state.registry.eval_ns(id), k) {
            let t = Instant::now();
            let (params, records) = self.port.params_and_records_mut();
            let stopped = run_inline_until(
                self.model.as_ref(),
                &params[lo * d..hi * d],
                &mut records[lo * w..hi * w],
                self.deadline,
            );
            self.finish_chunk(state, lo, k, stopped, t.elapsed().as_nanos() as u64);
            return Advance::Progress(self.settled());
        }
        self.in_pool += 1;
        let params = self.port.params_and_records_mut().0[lo * d..hi * d].to_vec();
        Advance::Pool(Chunk {
            seq: self.seq,
            lo,
            params,
            model: Arc::clone(&self.model),
            deadline: self.deadline,
        })
    }

    /// Takes back a chunk of this batch from the pool: its finished records go into the response
    /// records, its particles and time per stage group to the statistics. The connection is
    /// checked before the next chunk only, as for a chunk on the serving thread.
    pub fn complete(&mut self, state: &mut ServerState, chunk: ChunkDone) -> Progress {
        let w = self.width();
        let k = chunk.records.len() / w.max(1);
        let finished = chunk.stopped.unwrap_or(k);
        let (lo, end) = (chunk.lo, chunk.lo + finished);
        self.port.params_and_records_mut().1[lo * w..end * w].copy_from_slice(&chunk.records[..finished * w]);
        self.in_pool -= 1;
        self.finish_chunk(state, lo, k, chunk.stopped, chunk.ns);
        self.settled()
    }

    /// Counts the finished prefix of a batch whose client disconnected.
    fn drop_disconnected(&self, state: &mut ServerState) -> Progress {
        let w = self.width();
        debug!(
            batch_id = self.header.batch_id,
            done = self.done,
            n = self.n(),
            "client disconnected: batch dropped"
        );
        state.stats.record_cancelled(&self.port.records()[..self.done * w], w, self.busy_ns);
        Progress::Dropped
    }

    /// Books the chunk of `k` particles from `lo` whose records are in the port (the first
    /// `stopped.unwrap_or(k)` evaluated) and that took `ns`: cost, statistics, finished prefix.
    fn finish_chunk(
        &mut self,
        state: &mut ServerState,
        lo: usize,
        k: usize,
        stopped: Option<usize>,
        ns: u64,
    ) {
        let (id, w, model) = (self.header.model_id, self.width(), self.model.as_ref());
        let finished = stopped.unwrap_or(k);
        let end = lo + finished;
        let eval_us = eval_us_sum(model, &self.port.records()[lo * w..end * w]);
        if finished > 0 {
            state.registry.record_cost(id, ns as f64 / finished as f64, eval_us * 1e3 / finished as f64);
        }
        state.stats.record_chunk(id, model.description(), finished, eval_us, &model.take_group_times());
        self.busy_ns += ns;
        if stopped.is_some() {
            // The deadline passed during the chunk: the response ends at its finished prefix.
            self.stopped = Some(self.stopped.map_or(end, |s| s.min(end)));
        }
        self.ahead.push((lo, end));
        while let Some(i) = self.ahead.iter().position(|&(a, _)| a == self.done) {
            self.done = self.ahead.swap_remove(i).1;
        }
    }

    /// [`Progress::Unfinished`] while chunks are in the pool or particles are left to hand out;
    /// else the response: `cancelled` once the deadline stopped it (all chunks before the
    /// stopped particle are back, so `done` is the finished prefix), `ok` otherwise.
    fn settled(&self) -> Progress {
        if self.in_pool > 0 || (self.stopped.is_none() && self.next < self.n()) {
            Progress::Unfinished
        } else if self.stopped.is_some() {
            Progress::Respond(BatchStatus::Cancelled)
        } else {
            Progress::Respond(BatchStatus::Ok)
        }
    }

    /// Counts the batch answered with `status` (`ok` or `cancelled`) in `stats`; returns the
    /// number of `f64` of its response: all records, or the finished prefix.
    pub fn record_response(&self, stats: &mut ServerStats, status: BatchStatus) -> usize {
        let (w, len) = (self.width(), self.done * self.width());
        if status == BatchStatus::Ok {
            stats.record_batch(self.port.records(), w, self.busy_ns);
        } else {
            stats.record_cancelled(&self.port.records()[..len], w, self.busy_ns);
        }
        len
    }
}

/// A queued request: an eval batch or a control request of type `C`.
pub enum Work<P, C> {
    /// An accepted eval batch.
    Eval(Box<Batch<P>>),
    /// A control request, served in one step.
    Control(C),
}

/// A queued request and the client port `K` that sent it (the round-robin key).
pub struct Queued<K, P, C> {
    /// The client port.
    pub client: K,
    /// The request.
    pub work: Work<P, C>,
}

/// The bounded queue of received requests (module docs).
pub struct Scheduler<K, P, C> {
    queue: VecDeque<Queued<K, P, C>>,
    capacity: usize,
}

impl<K: Copy + Eq, P: BatchPort, C> Scheduler<K, P, C> {
    /// An empty queue for at most `capacity` requests.
    pub fn new(capacity: usize) -> Self {
        Self { queue: VecDeque::with_capacity(capacity), capacity }
    }

    /// Whether the queue holds `capacity` requests (receiving pauses).
    pub fn is_full(&self) -> bool {
        self.queue.len() >= self.capacity
    }

    /// Queues `work` of `client` at the back.
    pub fn push(&mut self, client: K, work: Work<P, C>) {
        self.queue.push_back(Queued { client, work });
    }

    /// Index of the first queued request with a step to take: a control request, or a batch
    /// that [`Batch::wants_step`] (the others wait for their chunks in the pool).
    pub fn next_ready(&self) -> Option<usize> {
        self.queue.iter().position(|q| match &q.work {
            Work::Eval(batch) => batch.wants_step(),
            Work::Control(_) => true,
        })
    }

    /// Index of the batch with [`Batch::seq`] `seq`, if still queued.
    pub fn find_batch(&self, seq: u64) -> Option<usize> {
        self.queue.iter().position(|q| matches!(&q.work, Work::Eval(b) if b.seq == seq))
    }

    /// The queued request at `index`.
    pub fn get_mut(&mut self, index: usize) -> Option<&mut Queued<K, P, C>> {
        self.queue.get_mut(index)
    }

    /// Takes the queued request at `index` out of the queue.
    pub fn take(&mut self, index: usize) -> Option<Queued<K, P, C>> {
        self.queue.remove(index)
    }

    /// Takes every queued request, in queue order.
    pub fn drain(&mut self) -> impl Iterator<Item = Queued<K, P, C>> + '_ {
        self.queue.drain(..)
    }

    fn batches(&self) -> impl Iterator<Item = (K, &Batch<P>)> {
        self.queue.iter().filter_map(|q| match &q.work {
            Work::Eval(batch) => Some((q.client, batch.as_ref())),
            Work::Control(_) => None,
        })
    }

    /// Particles of the batches queued or in flight for `client`.
    pub fn client_particles(&self, client: K) -> usize {
        self.batches().filter(|(c, _)| *c == client).map(|(_, b)| b.header.n_particles as usize).sum()
    }

    /// Whether `client` of process `pid` may queue a batch: it already has one queued, or fewer
    /// than `max` other client ports of `pid` have.
    pub fn admits_process(&self, client: K, pid: i32, max: usize) -> bool {
        let clients: Vec<K> = self.batches().filter(|(_, b)| b.pid == Some(pid)).map(|(c, _)| c).collect();
        if clients.contains(&client) {
            return true;
        }
        let distinct = clients.iter().enumerate().filter(|(i, c)| !clients[..*i].contains(c)).count();
        distinct < max
    }

    /// The per-client limits of a batch of `n` particles from `client` of process `pid`
    /// (schema/README.md §6): `max_client_particles` queued per client port and
    /// `max_clients_per_process` client ports with queued batches per process; `client_limit`
    /// when exceeded.
    pub fn check_limits(
        &self,
        config: &ServerConfig,
        client: K,
        pid: Option<i32>,
        header: &EvalRequestHeader,
    ) -> Result<(), BatchStatus> {
        let n = header.n_particles as usize;
        let queued = self.client_particles(client);
        if queued.saturating_add(n) > config.client_particle_limit()
            || pid.is_some_and(|p| !self.admits_process(client, p, config.max_clients_per_process))
        {
            warn!(batch_id = header.batch_id, n_particles = n, queued, ?pid, "client limit exceeded");
            return Err(BatchStatus::ClientLimit);
        }
        Ok(())
    }

    /// Puts every queued request of `client` behind all other clients' requests, keeping their
    /// order: the next step serves another client.
    pub fn rotate(&mut self, client: K) {
        let mut boundary = self.queue.len();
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::run_particle;
    use crate::model::{NULL_RECORD_WIDTH, NullFactory, NullModel};
    use prfit_schema::RecordLayout;

    /// A transport-free port: parameters and records in vectors.
    struct VecPort {
        params: Vec<f64>,
        records: Vec<f64>,
        connected: bool,
    }

    impl BatchPort for VecPort {
        fn records(&self) -> &[f64] {
            &self.records
        }
        fn params_and_records_mut(&mut self) -> (&[f64], &mut [f64]) {
            (&self.params, &mut self.records)
        }
        fn is_connected(&self) -> bool {
            self.connected
        }
    }

    fn state(chunk_particles: usize) -> ServerState {
        let config = ServerConfig { threads: 2, null_model: true, chunk_particles, ..Default::default() };
        ServerState::new(config, Arc::new(NullFactory)).unwrap()
    }

    /// A batch of `n` particles of `null:2` from the client of process `pid`.
    fn batch(n: usize, pid: Option<i32>, time_left: Option<Duration>) -> Box<Batch<VecPort>> {
        let params: Vec<f64> = (0..2 * n).map(|i| (i as f64 * 0.3).cos()).collect();
        let records = vec![f64::NAN; n * NULL_RECORD_WIDTH];
        let port = VecPort { params, records, connected: true };
        let header = EvalRequestHeader::new(n as u64, 0, n as u32, 2, 0);
        let valid = ValidRequest { model: Arc::new(NullModel::new(2, 0).unwrap()), time_left };
        Box::new(Batch::new(port, header, valid, Instant::now(), pid))
    }

    type Queue = Scheduler<u32, VecPort, &'static str>;

    /// The queue as (client, control name or batch size) pairs.
    fn order(s: &Queue) -> Vec<(u32, String)> {
        s.queue
            .iter()
            .map(|q| match &q.work {
                Work::Control(name) => (q.client, (*name).to_owned()),
                Work::Eval(b) => (q.client, b.header.n_particles.to_string()),
            })
            .collect()
    }

    /// One step of `b` as the I/O thread takes it, a chunk for the pool evaluated there at once.
    fn step(b: &mut Batch<VecPort>, st: &mut ServerState) -> Progress {
        match b.advance(st, true) {
            Advance::Pool(chunk) => {
                let done = st.pool.install(|| chunk.run());
                b.complete(st, done)
            }
            Advance::Progress(progress) => progress,
        }
    }

    /// Records of `b` without `eval_us` equal those of [`run_particle`] for its first `upto` rows.
    fn assert_records(b: &Batch<VecPort>, upto: usize) {
        let mut expected = [0.0; NULL_RECORD_WIDTH];
        let rows = b.port.params.chunks_exact(2).zip(b.port.records.chunks_exact(NULL_RECORD_WIDTH));
        for (row, rec) in rows.take(upto) {
            run_particle(&NullModel::new(2, 0).unwrap(), row, &mut expected);
            for k in (0..NULL_RECORD_WIDTH).filter(|&k| k != RecordLayout::EVAL_US) {
                assert_eq!(rec[k].to_bits(), expected[k].to_bits());
            }
        }
    }

    #[test]
    fn round_robin_per_client_fifo_within_one() {
        let mut s = Queue::new(8);
        for (client, name) in [(1, "a1"), (1, "a2"), (2, "b1"), (3, "c1"), (2, "b2")] {
            s.push(client, Work::Control(name));
        }
        assert_eq!(s.next_ready(), Some(0));
        let served = s.take(0).unwrap();
        assert_eq!((served.client, order(&s).len()), (1, 4));
        s.rotate(served.client);
        let names = |s: &Queue| order(s).into_iter().map(|(_, n)| n).collect::<Vec<_>>();
        assert_eq!(names(&s), ["b1", "c1", "b2", "a2"], "client 1 moves behind the others");
        // A batch of client 2 still queued after its step stays before client 2's later requests.
        s.take(0);
        s.queue.push_front(Queued { client: 2, work: Work::Eval(batch(5, None, None)) });
        s.rotate(2);
        assert_eq!(order(&s), [(3, "c1".into()), (1, "a2".into()), (2, "5".into()), (2, "b2".into())]);
        assert!(!s.is_full());
        while s.queue.len() < 8 {
            s.push(4, Work::Control("d"));
        }
        assert!(s.is_full());
        assert_eq!(s.drain().count(), 8);
        assert!(s.next_ready().is_none() && s.take(0).is_none());
    }

    #[test]
    fn per_client_limits() {
        let config =
            ServerConfig { max_client_particles: 10, max_clients_per_process: 2, ..Default::default() };
        let mut s = Queue::new(8);
        s.push(1, Work::Eval(batch(6, Some(100), None)));
        s.push(1, Work::Control("ping"));
        s.push(2, Work::Eval(batch(3, Some(100), None)));
        assert_eq!((s.client_particles(1), s.client_particles(2), s.client_particles(3)), (6, 3, 0));
        let h = |n: u32| EvalRequestHeader::new(0, 0, n, 2, 0);
        assert_eq!(s.check_limits(&config, 1, Some(100), &h(4)), Ok(()));
        assert_eq!(s.check_limits(&config, 1, Some(100), &h(5)), Err(BatchStatus::ClientLimit));
        // A third client port of process 100 while two have batches queued; another process is
        // not limited, nor a client of unknown process.
        assert_eq!(s.check_limits(&config, 3, Some(100), &h(1)), Err(BatchStatus::ClientLimit));
        assert_eq!(s.check_limits(&config, 3, Some(200), &h(1)), Ok(()));
        assert_eq!(s.check_limits(&config, 3, None, &h(10)), Ok(()));
        assert!(s.admits_process(2, 100, 1), "a client with a queued batch is admitted again");
    }

    #[test]
    fn batch_advances_chunk_by_chunk_to_the_in_process_records() {
        let mut st = state(3);
        let mut b = batch(7, None, None);
        let steps: Vec<(Progress, usize)> = (0..3).map(|_| (step(&mut b, &mut st), b.done)).collect();
        assert_eq!(
            steps,
            [(Progress::Unfinished, 3), (Progress::Unfinished, 6), (Progress::Respond(BatchStatus::Ok), 7)]
        );
        assert_records(&b, 7);
        assert_eq!(b.record_response(&mut st.stats, BatchStatus::Ok), 7 * NULL_RECORD_WIDTH);
        assert_eq!(st.stats.reply(0).particles, 7);
        // Zero particles: answered `ok` at once.
        assert_eq!(step(&mut batch(0, None, None), &mut st), Progress::Respond(BatchStatus::Ok));
    }

    #[test]
    fn deadline_cancels_and_disconnect_drops_between_chunks() {
        let mut st = state(2);
        let mut b = batch(5, None, Some(Duration::ZERO));
        assert_eq!(step(&mut b, &mut st), Progress::Respond(BatchStatus::Cancelled));
        assert_eq!(b.record_response(&mut st.stats, BatchStatus::Cancelled), 0);

        let mut b = batch(5, None, Some(Duration::from_secs(3600)));
        assert_eq!((step(&mut b, &mut st), b.done), (Progress::Unfinished, 2));
        b.deadline = Some(Instant::now());
        assert_eq!(step(&mut b, &mut st), Progress::Respond(BatchStatus::Cancelled));
        assert_eq!(b.record_response(&mut st.stats, BatchStatus::Cancelled), 2 * NULL_RECORD_WIDTH);

        let mut b = batch(5, None, None);
        assert_eq!(step(&mut b, &mut st), Progress::Unfinished);
        b.port.connected = false;
        assert_eq!(step(&mut b, &mut st), Progress::Dropped);
        let stats = st.stats.reply(0);
        let cancelled = stats.batch_status.iter().find(|s| s.code == BatchStatus::Cancelled.code());
        assert_eq!(cancelled.map(|s| s.count), Some(3));
        assert_eq!(stats.particles, 4, "the finished prefixes are counted");
    }

    #[test]
    fn deadline_inside_a_chunk_cancels_with_the_finished_prefix() {
        // One chunk of 40 particles of 10 ms on 2 workers (about 200 ms); the deadline passes
        // after about 100 ms, inside the chunk.
        for inline in [false, true] {
            let mut st = state(40);
            let mut b = batch(40, None, Some(Duration::from_millis(100)));
            b.model = Arc::new(NullModel::new(2, 10_000).unwrap());
            if inline {
                // Known to be cheap: the chunk runs on the serving thread.
                st.registry.insert(0, Arc::clone(&b.model));
                st.registry.record_cost(0, 1.0, 1.0);
            }
            assert_eq!(runs_inline(st.threads(), st.registry.eval_ns(0), 40), inline);
            assert_eq!(step(&mut b, &mut st), Progress::Respond(BatchStatus::Cancelled), "inline {inline}");
            assert!(b.done > 0 && b.done < 40, "a prefix of the chunk: {} (inline {inline})", b.done);
            assert_records(&b, b.done);
            assert_eq!(b.record_response(&mut st.stats, BatchStatus::Cancelled), b.done * NULL_RECORD_WIDTH);
            assert_eq!(st.stats.reply(0).particles, b.done as u64, "the finished prefix is counted");
        }
    }

    #[test]
    fn small_or_cheap_chunks_run_inline() {
        assert!(runs_inline(1, None, 1000), "one worker: the serving thread would only wait");
        assert!(!runs_inline(2, None, 1), "unknown cost: the pool");
        assert!(runs_inline(2, Some(100.0), 64), "64 × 0.1 µs");
        assert!(runs_inline(4, Some(20_000.0), 1));
        assert!(!runs_inline(2, Some(20_000.0), 2));
        assert!(!runs_inline(2, Some(f64::NAN), 1));
    }

    #[test]
    fn chunks_on_the_serving_thread_give_the_pool_records_and_group_stats() {
        // The second batch of a cheap model runs inline (its cost is known after the first).
        let mut st = state(0);
        let mut first = batch(40, None, None);
        st.registry.insert(first.header.model_id, Arc::clone(&first.model));
        while step(&mut first, &mut st) == Progress::Unfinished {}
        let eval_ns = st.registry.eval_ns(0).expect("measured");
        assert!(runs_inline(st.threads(), Some(eval_ns), 40), "{eval_ns} ns per null particle");
        let mut second = batch(40, None, None);
        assert!(
            matches!(second.advance(&mut st, false), Advance::Pool(_)),
            "inline only while the pool is idle"
        );
        let mut second = batch(40, None, None);
        assert_eq!(step(&mut second, &mut st), Progress::Respond(BatchStatus::Ok), "one inline chunk");
        for (a, b) in first
            .port
            .records
            .chunks_exact(NULL_RECORD_WIDTH)
            .zip(second.port.records.chunks_exact(NULL_RECORD_WIDTH))
        {
            for k in (0..NULL_RECORD_WIDTH).filter(|&k| k != RecordLayout::EVAL_US) {
                assert_eq!(a[k].to_bits(), b[k].to_bits());
            }
        }
        let models = st.stats.reply(1).models;
        assert_eq!((models.len(), models[0].particles, models[0].structure.as_str()), (1, 80, "null:2"));
        assert!(models[0].total_us > 0.0 && models[0].groups.is_empty());
    }

    #[test]
    fn chunks_in_the_pool_finish_in_any_order_into_the_prefix() {
        // Two chunks of one batch in the pool at once; the second comes back first.
        let mut st = state(3);
        let mut b = batch(7, None, None);
        let Advance::Pool(first) = b.advance(&mut st, true) else { panic!("a pool chunk") };
        assert!(b.wants_step(), "particles left: another chunk may go to the pool");
        let Advance::Pool(second) = b.advance(&mut st, false) else { panic!("a pool chunk") };
        let (first, second) = st.pool.install(|| (first.run(), second.run()));
        assert_eq!(b.complete(&mut st, second), Progress::Unfinished);
        assert_eq!(b.done, 0, "3 .. 6 finished, 0 .. 3 not yet");
        assert_eq!(b.complete(&mut st, first), Progress::Unfinished);
        assert_eq!(b.done, 6);
        assert_eq!(step(&mut b, &mut st), Progress::Respond(BatchStatus::Ok));
        assert_records(&b, 7);
        // A batch whose particles are all in the pool waits for them.
        let mut b = batch(3, None, None);
        let Advance::Pool(only) = b.advance(&mut st, true) else { panic!("a pool chunk") };
        assert!(!b.wants_step());
        let only = st.pool.install(|| only.run());
        assert_eq!(b.complete(&mut st, only), Progress::Respond(BatchStatus::Ok));
    }

    #[test]
    fn cancellation_with_chunks_in_the_pool_answers_the_finished_prefix() {
        let mut st = state(2);
        let mut b = batch(6, None, Some(Duration::from_secs(3600)));
        let Advance::Pool(first) = b.advance(&mut st, true) else { panic!("a pool chunk") };
        let Advance::Pool(second) = b.advance(&mut st, false) else { panic!("a pool chunk") };
        let first = st.pool.install(|| first.run());
        // The deadline passes before the second chunk starts and before the batch's next step.
        b.deadline = Some(Instant::now());
        let second = st.pool.install(|| Chunk { deadline: b.deadline, ..second }.run());
        assert!(matches!(b.advance(&mut st, false), Advance::Progress(Progress::Unfinished)));
        assert!(!b.wants_step(), "stopped: only its chunks in the pool are awaited");
        assert_eq!(b.complete(&mut st, second), Progress::Unfinished);
        assert_eq!(b.complete(&mut st, first), Progress::Respond(BatchStatus::Cancelled));
        assert_eq!(b.record_response(&mut st.stats, BatchStatus::Cancelled), 2 * NULL_RECORD_WIDTH);
        assert_records(&b, 2);
        // A client that disconnects while its chunk is in the pool: dropped before the next one.
        let mut b = batch(6, None, None);
        let Advance::Pool(chunk) = b.advance(&mut st, true) else { panic!("a pool chunk") };
        b.port.connected = false;
        let chunk = st.pool.install(|| chunk.run());
        assert_eq!(b.complete(&mut st, chunk), Progress::Unfinished);
        assert_eq!(step(&mut b, &mut st), Progress::Dropped);
    }

    #[test]
    fn the_pool_is_fed_from_both_clients_in_turn() {
        // The I/O thread's loop over the queue: two clients with one batch each, chunks of 2,
        // at most `POOL_DEPTH` chunks in the pool, one taken back whenever it is full.
        let mut st = state(2);
        let mut s = Queue::new(8);
        s.push(1, Work::Eval(batch(6, None, None)));
        s.push(2, Work::Eval(batch(4, None, None)));
        let (mut pool, mut started, mut answered) = (VecDeque::new(), Vec::new(), Vec::new());
        while answered.len() < 2 {
            let ready = if pool.len() < POOL_DEPTH { s.next_ready() } else { None };
            if let Some(i) = ready {
                let q = s.get_mut(i).unwrap();
                let client = q.client;
                let Work::Eval(b) = &mut q.work else { unreachable!("batches only") };
                match b.advance(&mut st, pool.is_empty()) {
                    Advance::Pool(chunk) => {
                        started.push(client);
                        pool.push_back((client, chunk));
                    }
                    Advance::Progress(p) => assert_eq!(p, Progress::Unfinished),
                }
                s.rotate(client);
                continue;
            }
            let (client, chunk) = pool.pop_front().expect("a chunk in the pool");
            let done = st.pool.install(|| chunk.run());
            let i = s.find_batch(done.seq).unwrap();
            let Work::Eval(b) = &mut s.get_mut(i).unwrap().work else { unreachable!("batches only") };
            if let Progress::Respond(status) = b.complete(&mut st, done) {
                assert_eq!(status, BatchStatus::Ok);
                assert_records(b, b.n());
                answered.push(client);
                s.take(i);
            }
        }
        assert_eq!(started, [1, 2, 1, 2, 1], "chunks start in round robin");
        assert_eq!(answered, [2, 1]);
    }

    #[test]
    fn chunk_lengths() {
        assert_eq!(chunk_len(7, 2, None, 100), 7);
        assert_eq!(chunk_len(7, 2, None, 3), 3);
        assert_eq!(chunk_len(0, 2, None, 100), 8, "probe: 4 per thread");
        assert_eq!(chunk_len(0, 2, Some(1e5), 100), 50, "5 ms at 0.1 ms/particle");
        assert_eq!(chunk_len(0, 2, Some(3.5e5), 100), 14, "5 ms at 0.35 ms/particle, multiple of 2 threads");
        assert_eq!(chunk_len(0, 2, Some(1e6), 100), 8, "at least 4 particles per thread");
        assert_eq!(chunk_len(0, 4, Some(1e9), 100), 16, "at least 4 particles per thread");
        assert_eq!(chunk_len(0, 1, Some(1e9), 100), 1, "one thread: no minimum");
        assert_eq!(chunk_len(0, 2, Some(50.0), 64), 64);
        assert_eq!(chunk_len(0, 2, Some(0.0), 64), 64);
        assert_eq!(chunk_len(0, 2, Some(50.0), 0), 1);
    }
}
