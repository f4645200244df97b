//! Where a batch is evaluated (cargo feature `local`): in this process over
//! [`prfit_core::evaluation::evaluate_batch`], or through `prfit-server` over shared memory (the
//! service every third-party optimizer uses, docs/model.md §9). Both give bit-identical records
//! (docs/model.md §5.6), so `prfit synth`, `prfit eval` and `prfit bench` hold a
//! `dyn` [`BatchEvaluator`] and do not care which.

use std::collections::VecDeque;
use std::io;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use prfit_core::evaluation::batch::{BatchPart, batch_len, evaluate_parts, start_order};
use prfit_core::evaluation::{BatchError, Model, evaluate_batch, evaluate_batch_in};
use prfit_schema::BatchStatus;
use rayon::ThreadPool;

use crate::{Client, ClientError, DEFAULT_DEADLINE, MAX_IN_FLIGHT, Pending};

/// Why a batch could not be evaluated.
#[derive(Debug, thiserror::Error)]
pub enum EvaluatorError {
    /// The server refused or failed a request (or could not be reached).
    #[error("prfit-server: {0}")]
    Server(#[from] ClientError),
    /// The server binary could not be started (or located).
    #[error("cannot start {path}: {source}")]
    Spawn {
        /// Server executable.
        path: PathBuf,
        /// What went wrong.
        #[source]
        source: io::Error,
    },
    /// The server's model differs from the local one (another prfit version).
    #[error(
        "prfit-server: model {:016x} of {structure} (dimension {}, record width {}) differs from the \
         local model {:016x} (dimension {}, record width {})",
        .server.id, .server.dimension, .server.width, .local.id, .local.dimension, .local.width
    )]
    Mismatch {
        /// Structure (short name) loaded.
        structure: String,
        /// The server's model.
        server: ModelShape,
        /// The local model.
        local: ModelShape,
    },
    /// The buffers do not describe a batch of the model (a caller bug).
    #[error("batch: {0}")]
    Batch(#[from] BatchError),
    /// The in-process worker threads could not be started.
    #[error("cannot start the worker threads: {0}")]
    Threads(#[from] rayon::ThreadPoolBuildError),
}

/// What must agree between a local model and the server's (docs/model.md §9.3).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ModelShape {
    /// Model id (FNV-1a-64 of the canonical description).
    pub id: u64,
    /// Parameters per particle.
    pub dimension: usize,
    /// Record width (`f64` per particle).
    pub width: usize,
}

/// What a batch evaluation reports besides the records.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Evaluated {
    /// Server compute time of the batch (`compute_ns` of the responses, summed), ns; `None`
    /// in-process, where the whole call computes.
    pub compute_ns: Option<u64>,
}

impl Evaluated {
    /// Adds the report of another batch (compute times summed).
    fn add(&mut self, other: Evaluated) {
        self.compute_ns = match (self.compute_ns, other.compute_ns) {
            (Some(a), Some(b)) => Some(a.saturating_add(b)),
            (a, b) => a.or(b),
        };
    }
}

/// Evaluates batches of normalized parameter vectors of compiled models.
pub trait BatchEvaluator {
    /// `server` or `in-process` (recorded in run settings and reports).
    fn kind(&self) -> &'static str;

    /// Evaluation threads: the in-process pool's, or the server's pool.
    fn threads(&self) -> usize;

    /// Evaluates the `x.len() / d` particles `x` (row-major, `d` = [`Model::dimension`]) of
    /// `model` and writes their records (docs/model.md §9.3, [`Model::record`] width each, in the
    /// order of `x`) into `out`, which must hold exactly `n × width` values
    /// ([`batch_len`]).
    fn evaluate(&mut self, model: &Model, x: &[f64], out: &mut [f64]) -> Result<Evaluated, EvaluatorError>;

    /// Evaluates several batches of one model each (every part's records as
    /// [`BatchEvaluator::evaluate`] writes them); [`BatchPart::cost`] orders the particles,
    /// most expensive first. In-process all parts are one batch of the pool (no worker idles
    /// while a particle of any part is unstarted); through the server every part is one request,
    /// its particles sent in that order so that the server's chunks hold particles of similar
    /// cost. This default evaluates the parts one after the other in row order.
    fn evaluate_parts(&mut self, parts: &mut [BatchPart<'_>]) -> Result<Evaluated, EvaluatorError> {
        for part in parts.iter() {
            part.n_particles()?;
        }
        let mut total = Evaluated::default();
        for part in parts.iter_mut() {
            total.add(self.evaluate(part.model, part.params, part.out)?);
        }
        Ok(total)
    }

    /// [`BatchEvaluator::evaluate`] into `out` resized to the batch (NaN before evaluation).
    fn evaluate_vec(
        &mut self,
        model: &Model,
        x: &[f64],
        out: &mut Vec<f64>,
    ) -> Result<Evaluated, EvaluatorError> {
        let n = x.len() / model.dimension().max(1);
        out.clear();
        out.resize(n * model.record().width(), f64::NAN);
        self.evaluate(model, x, out)
    }

    /// The server evaluator, for what only a server has (control commands, its transport dummy
    /// `null:<d>`); `None` in-process.
    fn as_server(&mut self) -> Option<&mut ServerEvaluator> {
        None
    }
}

/// In-process evaluation: [`evaluate_batch`] on the global rayon pool, or on a private pool of a
/// chosen size (work stealing across particles, docs/model.md §10.2).
#[derive(Debug, Default)]
pub struct InProcess {
    pool: Option<ThreadPool>,
}

impl InProcess {
    /// Evaluation on the global rayon pool.
    pub fn new() -> Self {
        Self::default()
    }

    /// Evaluation on a private pool of `threads` worker threads (0 = rayon's default, all cores).
    pub fn with_threads(threads: usize) -> Result<Self, EvaluatorError> {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
        Ok(InProcess { pool: Some(pool) })
    }

    /// Runs `op` on the evaluation pool (for work beside the batches, e.g. per-sample detail).
    pub fn install<R: Send>(&self, op: impl FnOnce() -> R + Send) -> R {
        match &self.pool {
            Some(pool) => pool.install(op),
            None => op(),
        }
    }
}

impl BatchEvaluator for InProcess {
    fn kind(&self) -> &'static str {
        "in-process"
    }

    fn threads(&self) -> usize {
        self.pool.as_ref().map_or_else(rayon::current_num_threads, ThreadPool::current_num_threads)
    }

    fn evaluate(&mut self, model: &Model, x: &[f64], out: &mut [f64]) -> Result<Evaluated, EvaluatorError> {
        match &self.pool {
            Some(pool) => evaluate_batch_in(pool, model, x, out)?,
            None => evaluate_batch(model, x, out)?,
        };
        Ok(Evaluated { compute_ns: None })
    }

    fn evaluate_parts(&mut self, parts: &mut [BatchPart<'_>]) -> Result<Evaluated, EvaluatorError> {
        self.install(|| evaluate_parts(parts))?;
        Ok(Evaluated { compute_ns: None })
    }
}

/// Evaluation through `prfit-server`: attaches to a running server or starts a private one.
/// Models are loaded on first use by their short structure name and the evaluator's task source
/// and checked against the local model; batches larger than the server accepts are sent in parts.
#[derive(Debug)]
pub struct ServerEvaluator {
    client: Client,
    /// Task source of the models loaded: `hrc` or the task file's text (docs/model.md §9.3).
    task_source: String,
    /// Ids of the models loaded (the local and the server's id agree; checked on load).
    loaded: Vec<u64>,
    threads: usize,
    max_batch_particles: usize,
    /// Rows of every part in cost order and their row indices ([`BatchEvaluator::evaluate_parts`]).
    sorted: (Vec<Vec<f64>>, Vec<Vec<usize>>),
    /// Dropped after `client`: the client detaches before its server stops.
    server: Option<SpawnedServer>,
}

/// How long to look for a running server before starting one.
const ATTACH_TIMEOUT: Duration = Duration::from_millis(300);
/// How long a started server may take to open its services.
const SPAWN_TIMEOUT: Duration = Duration::from_secs(20);

impl ServerEvaluator {
    /// Attaches to the server on `service` (default: `$PRFIT_SERVICE`, else `prfit`), waiting up
    /// to `timeout` for it, with the default deadline per batch (a swarm of valid particles on a
    /// loaded machine takes seconds) and the built-in task `hrc`.
    pub fn attach(service: Option<&str>, timeout: Duration) -> Result<Self, EvaluatorError> {
        let mut builder = Client::builder().deadline(DEFAULT_DEADLINE).connect_timeout(timeout);
        if let Some(service) = service {
            builder = builder.service(service);
        }
        let mut client = builder.connect()?;
        let info = client.server_info()?;
        Ok(ServerEvaluator {
            client,
            task_source: "hrc".to_owned(),
            loaded: Vec::new(),
            threads: info.threads as usize,
            max_batch_particles: (info.max_batch_particles as usize).max(1),
            sorted: Default::default(),
            server: None,
        })
    }

    /// Attaches to a running server on `service`, or, if there is none, starts the executable
    /// `locate_server` returns on a private service (`<service>-synth-<pid>`) that ends with this
    /// evaluator. `locate_server` is called only when no server runs on `service`, so attaching
    /// needs no server binary. Its log goes to `log` if given. Returns the evaluator and whether
    /// it started the server.
    pub fn attach_or_spawn(
        service: Option<&str>,
        locate_server: impl FnOnce() -> Result<PathBuf, EvaluatorError>,
        log: Option<&Path>,
    ) -> Result<(Self, bool), EvaluatorError> {
        match Self::attach(service, ATTACH_TIMEOUT) {
            Ok(e) => return Ok((e, false)),
            Err(EvaluatorError::Server(ClientError::ServiceNotFound { .. })) => {}
            Err(e) => return Err(e),
        }
        let server_exe = locate_server()?;
        let base = service.map(str::to_owned).or_else(|| std::env::var("PRFIT_SERVICE").ok());
        let private = format!("{}-synth-{}", base.as_deref().unwrap_or("prfit"), std::process::id());
        let server = SpawnedServer::start(&server_exe, &private, log)?;
        let mut evaluator = Self::attach(Some(&private), SPAWN_TIMEOUT)?;
        evaluator.server = Some(server);
        Ok((evaluator, true))
    }

    /// The evaluator for models of the task `task_source` (`hrc`, the default, or the text of a
    /// task file, as `load_model` takes it).
    pub fn with_task_source(mut self, task_source: impl Into<String>) -> Self {
        self.task_source = task_source.into();
        self
    }

    /// The service prefix in use.
    pub fn service(&self) -> &str {
        self.client.service()
    }

    /// The process id of the server this evaluator started ([`ServerEvaluator::attach_or_spawn`]),
    /// `None` if it attached to a running one. The server runs in its own process group, so a
    /// terminal's Ctrl-C does not reach it; it is stopped when the evaluator is dropped.
    pub fn spawned_server_pid(&self) -> Option<u32> {
        self.server.as_ref().map(|s| s.child.id())
    }

    /// Sends `requests` (part, first and end position in the part's cost order `orders`, rows
    /// `rows` in that order) with up to [`MAX_IN_FLIGHT`] outstanding and writes every response's
    /// records to its particles' rows of the part's `out`. A request answered `unknown_model`
    /// (the server evicted or reloaded the model) is evaluated again by the blocking call, which
    /// loads the model anew. On an error the requests still in flight are collected first.
    fn pipeline(
        &mut self,
        parts: &mut [BatchPart<'_>],
        rows: &[Vec<f64>],
        orders: &[Vec<usize>],
        requests: &[(usize, usize, usize)],
    ) -> Result<Evaluated, EvaluatorError> {
        let mut total = Evaluated::default();
        let mut in_flight: VecDeque<(Pending, usize)> = VecDeque::new();
        let mut next = 0;
        let outcome = 'requests: loop {
            while in_flight.len() < MAX_IN_FLIGHT && next < requests.len() {
                let (j, lo, hi) = requests[next];
                let (id, d) = (parts[j].model.id(), parts[j].model.dimension());
                match self.client.submit(id, &rows[j][lo * d..hi * d], hi - lo) {
                    Ok(pending) => in_flight.push_back((pending, next)),
                    Err(e) => break 'requests Err(e),
                }
                next += 1;
            }
            let Some((pending, k)) = in_flight.pop_front() else {
                break Ok(());
            };
            let (j, lo, hi) = requests[k];
            let part = &mut parts[j];
            let (d, w) = (part.model.dimension(), part.model.record().width());
            let records = match self.client.wait(pending) {
                Ok(result) => {
                    total.add(Evaluated { compute_ns: Some(result.info.compute_ns) });
                    result.records
                }
                Err(ClientError::Batch(BatchStatus::UnknownModel)) => {
                    let mut records = vec![f64::NAN; (hi - lo) * w];
                    match self.client.evaluate_into(
                        part.model.id(),
                        &rows[j][lo * d..hi * d],
                        hi - lo,
                        &mut records,
                    ) {
                        Ok(info) => total.add(Evaluated { compute_ns: Some(info.compute_ns) }),
                        Err(e) => break Err(e),
                    }
                    records
                }
                Err(e) => break Err(e),
            };
            for (&i, record) in orders[j][lo..hi].iter().zip(records.chunks_exact(w)) {
                part.out[i * w..(i + 1) * w].copy_from_slice(record);
            }
        };
        for (pending, _) in in_flight {
            let _ = self.client.wait(pending);
        }
        outcome?;
        Ok(total)
    }

    /// The largest batch the server accepts in one request (`server_info`).
    pub fn max_batch_particles(&self) -> usize {
        self.max_batch_particles
    }

    /// The connection, for control commands and models without a local counterpart.
    pub fn client(&mut self) -> &mut Client {
        &mut self.client
    }

    /// Loads `model` on the server unless it is loaded already, and checks that the server's model
    /// is the local one ([`EvaluatorError::Mismatch`]). [`BatchEvaluator::evaluate`] loads on
    /// first use; call this to load before, e.g. outside a measurement.
    pub fn load(&mut self, model: &Model) -> Result<(), EvaluatorError> {
        if self.loaded.contains(&model.id()) {
            return Ok(());
        }
        let structure = model.structure().short_name();
        let handle = self.client.load_model(&structure, &self.task_source, Default::default())?;
        let server =
            ModelShape { id: handle.model_id, dimension: handle.dim, width: handle.record.width as usize };
        let local =
            ModelShape { id: model.id(), dimension: model.dimension(), width: model.record().width() };
        if server != local {
            return Err(EvaluatorError::Mismatch { structure, server, local });
        }
        self.loaded.push(model.id());
        Ok(())
    }
}

impl BatchEvaluator for ServerEvaluator {
    fn kind(&self) -> &'static str {
        "server"
    }

    fn threads(&self) -> usize {
        self.threads
    }

    fn evaluate(&mut self, model: &Model, x: &[f64], out: &mut [f64]) -> Result<Evaluated, EvaluatorError> {
        batch_len(model, x.len(), out.len())?;
        self.load(model)?;
        let (d, w) = (model.dimension(), model.record().width());
        let mut compute_ns = 0u64;
        let parts = x.chunks(self.max_batch_particles * d).zip(out.chunks_mut(self.max_batch_particles * w));
        for (rows, records) in parts {
            let info = self.client.evaluate_into(model.id(), rows, rows.len() / d, records)?;
            compute_ns = compute_ns.saturating_add(info.compute_ns);
        }
        Ok(Evaluated { compute_ns: Some(compute_ns) })
    }

    /// Every part is sent in requests of at most `max_batch_particles` rows in cost order, up to
    /// [`MAX_IN_FLIGHT`] of them outstanding, so the server has the next request queued while it
    /// evaluates the last chunk of one and its pool never waits for a round trip.
    fn evaluate_parts(&mut self, parts: &mut [BatchPart<'_>]) -> Result<Evaluated, EvaluatorError> {
        for part in parts.iter() {
            part.n_particles()?;
            self.load(part.model)?;
        }
        // Per part: its rows in cost order and their row indices in the part.
        let (mut rows, mut orders) = std::mem::take(&mut self.sorted);
        rows.resize_with(parts.len(), Vec::new);
        orders.resize_with(parts.len(), Vec::new);
        for (j, part) in parts.iter().enumerate() {
            let d = part.model.dimension();
            orders[j].clear();
            orders[j].extend(start_order(std::slice::from_ref(part))?.into_iter().map(|(_, i)| i));
            rows[j].clear();
            rows[j].extend(orders[j].iter().flat_map(|&i| &part.params[i * d..(i + 1) * d]));
        }
        // Requests as (part, first and end position in its cost order).
        let max = self.max_batch_particles;
        let requests: Vec<(usize, usize, usize)> = orders
            .iter()
            .enumerate()
            .flat_map(|(j, order)| {
                (0..order.len()).step_by(max).map(move |lo| (j, lo, (lo + max).min(order.len())))
            })
            .collect();
        let result = self.pipeline(parts, &rows, &orders, &requests);
        self.sorted = (rows, orders);
        result
    }

    fn as_server(&mut self) -> Option<&mut ServerEvaluator> {
        Some(self)
    }
}

/// A `prfit-server` child process, stopped with SIGTERM (graceful shutdown) when dropped.
#[derive(Debug)]
struct SpawnedServer {
    child: Child,
}

impl SpawnedServer {
    fn start(exe: &Path, service: &str, log: Option<&Path>) -> Result<Self, EvaluatorError> {
        let spawn_error = |source: io::Error| EvaluatorError::Spawn { path: exe.to_owned(), source };
        let stderr = match log {
            Some(path) => Stdio::from(std::fs::File::create(path).map_err(spawn_error)?),
            None => Stdio::null(),
        };
        let mut command = Command::new(exe);
        // Its own process group: a Ctrl-C at the terminal reaches the client only, which decides
        // when to stop (after its iteration in progress, `prfit synth`) and then stops the server.
        #[cfg(unix)]
        std::os::unix::process::CommandExt::process_group(&mut command, 0);
        let child = command
            .args(["--service", service])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(stderr)
            .spawn()
            .map_err(spawn_error)?;
        Ok(SpawnedServer { child })
    }
}

impl Drop for SpawnedServer {
    fn drop(&mut self) {
        let pid = self.child.id().to_string();
        let terminated = Command::new("kill")
            .args(["-TERM", &pid])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        let deadline = Instant::now() + Duration::from_secs(5);
        while terminated && Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use prfit_core::task::Task;

    fn model() -> Model {
        Model::compile("6-RUS:G6P4", Task::hrc(), "hrc").expect("admitted structure")
    }

    /// Records without `eval_us` (index 3, the only value that varies between runs).
    fn without_time(records: &[f64], width: usize) -> Vec<u64> {
        records
            .chunks_exact(width)
            .flat_map(|r| r.iter().enumerate().filter(|(k, _)| *k != 3).map(|(_, v)| v.to_bits()))
            .collect()
    }

    #[test]
    fn in_process_pools_give_the_records_of_evaluate_batch() {
        let model = model();
        let (d, w) = (model.dimension(), model.record().width());
        let bounds: Vec<(f64, f64)> =
            model.layout().parameters().iter().map(|p| (p.lower, p.upper)).collect();
        let mut rng = prfit_core::math::SplitMix64::new(3);
        let x: Vec<f64> = (0..8 * d).map(|k| rng.uniform(bounds[k % d].0, bounds[k % d].1)).collect();
        let mut expected = vec![f64::NAN; 8 * w];
        evaluate_batch(&model, &x, &mut expected).unwrap();

        let mut global = InProcess::new();
        assert_eq!((global.kind(), global.threads()), ("in-process", rayon::current_num_threads()));
        let mut out = Vec::new();
        assert_eq!(global.evaluate_vec(&model, &x, &mut out).unwrap(), Evaluated { compute_ns: None });
        assert_eq!(without_time(&out, w), without_time(&expected, w));

        let mut one = InProcess::with_threads(1).unwrap();
        assert_eq!(one.threads(), 1);
        assert_eq!(one.install(rayon::current_num_threads), 1);
        let mut slice = vec![f64::NAN; 8 * w];
        one.evaluate(&model, &x, &mut slice).unwrap();
        assert_eq!(without_time(&slice, w), without_time(&expected, w));
        assert!(one.as_server().is_none());
    }

    #[test]
    fn in_process_refuses_buffers_that_are_not_a_batch() {
        let model = model();
        let mut e = InProcess::new();
        let err = e.evaluate(&model, &[0.0; 5], &mut []).unwrap_err();
        assert!(matches!(err, EvaluatorError::Batch(BatchError::Params { len: 5, .. })), "{err:?}");
        let x = vec![0.0; model.dimension()];
        let err = e.evaluate(&model, &x, &mut [0.0; 2]).unwrap_err();
        assert!(matches!(err, EvaluatorError::Batch(BatchError::Records { len: 2, .. })), "{err:?}");
    }

    #[test]
    fn attaching_without_a_server_reports_it() {
        let service = format!("prfit-evaluator-unit-{}", std::process::id());
        let e = ServerEvaluator::attach(Some(&service), Duration::from_millis(50)).unwrap_err();
        assert!(matches!(e, EvaluatorError::Server(ClientError::ServiceNotFound { .. })), "{e:?}");
        assert!(e.to_string().starts_with("prfit-server: no prfit-server on service"), "{e}");
    }

    #[test]
    fn mismatch_names_both_models() {
        let local = ModelShape { id: 0xab, dimension: 13, width: 40 };
        let e = EvaluatorError::Mismatch {
            structure: "6-RUS:G6P4".into(),
            server: ModelShape { width: 41, ..local },
            local,
        };
        assert_eq!(
            e.to_string(),
            "prfit-server: model 00000000000000ab of 6-RUS:G6P4 (dimension 13, record width 41) differs \
             from the local model 00000000000000ab (dimension 13, record width 40)"
        );
    }
}
