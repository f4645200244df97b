//! Scheduling of received requests without the transport (schema/README.md §6): the bounded
//! queue with round robin per client port, the per-client admission limits, and the chunk by
//! chunk progress of one eval batch with its cancellation decisions.
//!
//! The transport supplies the client key `K` (an iceoryx2 client port id in the server), the
//! control request type `C`, and for eval batches a [`BatchPort`]: the received parameters and
//! the loaned response records.
//!
//! Order: the I/O thread moves all pending requests into the queue; a step serves the request at
//! the front (a control command completely, an eval batch for one chunk), then
//! [`Scheduler::rotate`] moves every queued request of that client port behind all others, so
//! client ports take turns (FIFO within one client). A batch whose deadline passes is cancelled
//! with its finished prefix: the deadline is checked before each chunk and, inside a chunk, before
//! every particle (`run_batch_until`). One whose client disconnected is dropped between chunks.

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::{Duration, Instant};

use prfit_schema::{BatchStatus, EvalRequestHeader};
use tracing::{debug, warn};

use crate::batch::{eval_us_sum, run_batch_until, run_inline_until};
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

/// Whether the serving thread evaluates a chunk of `k` particles itself (bit-identical records,
/// [`run_inline`]): always with a pool of one worker (the serving thread would only wait for it),
/// else when `k` particles at the measured `eval_ns` per particle on one thread take at most
/// [`INLINE_CHUNK`]. A model of unknown cost goes to the pool.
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
    /// Particles finished (a prefix in request order).
    pub done: usize,
    /// Time spent evaluating chunks, ns (the `stats` compute time).
    pub busy_ns: u64,
}

/// What [`Batch::advance`] left the batch in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Progress {
    /// More chunks to go: queue it again.
    Unfinished,
    /// To be answered with this status: `ok` (all records) or `cancelled` (the finished prefix,
    /// deadline passed).
    Respond(BatchStatus),
    /// The client disconnected: dropped without a response (counted as `cancelled`).
    Dropped,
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
        Self { port, header, model: valid.model, received, deadline, pid, done: 0, busy_ns: 0 }
    }

    /// Record width of the model, in `f64`.
    pub fn width(&self) -> usize {
        self.model.record_info().width as usize
    }

    /// Evaluates the next chunk unless the client disconnected (dropped, its finished prefix
    /// counted in the statistics) or the deadline passed (to be cancelled); the chunk length is
    /// [`chunk_len`] at the model's measured cost, which the chunk updates. A small or cheap chunk
    /// is evaluated on this thread ([`runs_inline`]), else on the pool; its particles and time per
    /// stage group go to the statistics.
    pub fn advance(&mut self, state: &mut ServerState) -> Progress {
        let n = self.header.n_particles as usize;
        let w = self.width();
        if !self.port.is_connected() {
            debug!(
                batch_id = self.header.batch_id,
                done = self.done,
                n,
                "client disconnected: batch dropped"
            );
            state.stats.record_cancelled(&self.port.records()[..self.done * w], w, self.busy_ns);
            return Progress::Dropped;
        }
        if self.done < n && self.deadline.is_some_and(|d| Instant::now() >= d) {
            return Progress::Respond(BatchStatus::Cancelled);
        }
        if self.done < n {
            let (id, d) = (self.header.model_id, self.model.dimension());
            let k = chunk_len(
                state.config.chunk_particles,
                state.threads(),
                state.registry.cost_ns(id),
                n - self.done,
            );
            let inline = runs_inline(state.threads(), state.registry.eval_ns(id), k);
            let (lo, hi) = (self.done, self.done + k);
            let t = Instant::now();
            let (params, records) = self.port.params_and_records_mut();
            let (params, records) = (&params[lo * d..hi * d], &mut records[lo * w..hi * w]);
            let model = self.model.as_ref();
            let stopped = if inline {
                run_inline_until(model, params, records, self.deadline)
            } else {
                run_batch_until(&state.pool, model, params, records, self.deadline)
            };
            let ns = t.elapsed().as_nanos() as u64;
            let finished = stopped.unwrap_or(k);
            let records = &records[..finished * w];
            let eval_us = eval_us_sum(model, records);
            if finished > 0 {
                state.registry.record_cost(id, ns as f64 / finished as f64, eval_us * 1e3 / finished as f64);
            }
            state.stats.record_chunk(id, model.description(), finished, eval_us, &model.take_group_times());
            self.busy_ns += ns;
            self.done = lo + finished;
            if stopped.is_some() {
                // The deadline passed during the chunk: answer with the finished prefix.
                return Progress::Respond(BatchStatus::Cancelled);
            }
        }
        if self.done < n { Progress::Unfinished } else { Progress::Respond(BatchStatus::Ok) }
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

impl<K: Copy + Eq, P, C> Scheduler<K, P, C> {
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

    /// The request to serve next.
    pub fn pop(&mut self) -> Option<Queued<K, P, C>> {
        self.queue.pop_front()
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

    /// Puts `served` (if unfinished) and then every other queued request of `client` behind all
    /// other clients' requests, keeping their order: the next step serves another client.
    pub fn rotate(&mut self, client: K, served: Option<Work<P, C>>) {
        let mut boundary = self.queue.len();
        if let Some(work) = served {
            self.queue.push_back(Queued { client, work });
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

    #[test]
    fn round_robin_per_client_fifo_within_one() {
        let mut s = Queue::new(8);
        for (client, name) in [(1, "a1"), (1, "a2"), (2, "b1"), (3, "c1"), (2, "b2")] {
            s.push(client, Work::Control(name));
        }
        let served = s.pop().unwrap();
        assert_eq!((served.client, order(&s).len()), (1, 4));
        s.rotate(served.client, None);
        let names = |s: &Queue| order(s).into_iter().map(|(_, n)| n).collect::<Vec<_>>();
        assert_eq!(names(&s), ["b1", "c1", "b2", "a2"], "client 1 moves behind the others");
        // An unfinished batch of client 2 goes back before client 2's other requests.
        let served = s.pop().unwrap();
        s.rotate(served.client, Some(Work::Eval(batch(5, None, None))));
        assert_eq!(order(&s), [(3, "c1".into()), (1, "a2".into()), (2, "5".into()), (2, "b2".into())]);
        assert!(!s.is_full());
        while s.queue.len() < 8 {
            s.push(4, Work::Control("d"));
        }
        assert!(s.is_full());
        assert_eq!(s.drain().count(), 8);
        assert!(s.pop().is_none());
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
        let steps: Vec<(Progress, usize)> = (0..3).map(|_| (b.advance(&mut st), b.done)).collect();
        assert_eq!(
            steps,
            [(Progress::Unfinished, 3), (Progress::Unfinished, 6), (Progress::Respond(BatchStatus::Ok), 7)]
        );
        let mut expected = [0.0; NULL_RECORD_WIDTH];
        for (row, rec) in b.port.params.chunks_exact(2).zip(b.port.records.chunks_exact(NULL_RECORD_WIDTH)) {
            run_particle(b.model.as_ref(), row, &mut expected);
            for k in (0..NULL_RECORD_WIDTH).filter(|&k| k != RecordLayout::EVAL_US) {
                assert_eq!(rec[k].to_bits(), expected[k].to_bits());
            }
        }
        assert_eq!(b.record_response(&mut st.stats, BatchStatus::Ok), 7 * NULL_RECORD_WIDTH);
        assert_eq!(st.stats.reply(0).particles, 7);
        // Zero particles: answered `ok` at once.
        assert_eq!(batch(0, None, None).advance(&mut st), Progress::Respond(BatchStatus::Ok));
    }

    #[test]
    fn deadline_cancels_and_disconnect_drops_between_chunks() {
        let mut st = state(2);
        let mut b = batch(5, None, Some(Duration::ZERO));
        assert_eq!(b.advance(&mut st), Progress::Respond(BatchStatus::Cancelled));
        assert_eq!(b.record_response(&mut st.stats, BatchStatus::Cancelled), 0);

        let mut b = batch(5, None, Some(Duration::from_secs(3600)));
        assert_eq!((b.advance(&mut st), b.done), (Progress::Unfinished, 2));
        b.deadline = Some(Instant::now());
        assert_eq!(b.advance(&mut st), Progress::Respond(BatchStatus::Cancelled));
        assert_eq!(b.record_response(&mut st.stats, BatchStatus::Cancelled), 2 * NULL_RECORD_WIDTH);

        let mut b = batch(5, None, None);
        assert_eq!(b.advance(&mut st), Progress::Unfinished);
        b.port.connected = false;
        assert_eq!(b.advance(&mut st), Progress::Dropped);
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
            assert_eq!(b.advance(&mut st), Progress::Respond(BatchStatus::Cancelled), "inline {inline}");
            assert!(b.done > 0 && b.done < 40, "a prefix of the chunk: {} (inline {inline})", b.done);
            let mut expected = [0.0; NULL_RECORD_WIDTH];
            for (row, rec) in
                b.port.params.chunks_exact(2).zip(b.port.records.chunks_exact(NULL_RECORD_WIDTH)).take(b.done)
            {
                run_particle(&NullModel::new(2, 0).unwrap(), row, &mut expected);
                assert_eq!(rec[RecordLayout::FVAL].to_bits(), expected[RecordLayout::FVAL].to_bits());
            }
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
        while first.advance(&mut st) == Progress::Unfinished {}
        let eval_ns = st.registry.eval_ns(0).expect("measured");
        assert!(runs_inline(st.threads(), Some(eval_ns), 40), "{eval_ns} ns per null particle");
        let mut second = batch(40, None, None);
        assert_eq!(second.advance(&mut st), Progress::Respond(BatchStatus::Ok), "one inline chunk");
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
