//! The request mix of one soak client and the expected result of every request.
//!
//! Expected results: `null:17` records from the formula of schema/README.md §5 (sums in index
//! order), `6-RUS:G6P4` records and `evaluate_detail` objects from in-process `prfit_core`
//! evaluation. Records are compared bit for bit except `eval_us` (record index 3, the only entry
//! that is not reproducible); detail objects as JSON values without their `eval_us`.

use std::time::{Duration, Instant};

use prfit_client::prfit_schema::control::{RecordInfo, record_json};
use prfit_client::prfit_schema::{BatchStatus, PROTOCOL_VERSION, RecordLayout, model_id_of};
use prfit_client::{Client, ClientError, ModelHandle};
use prfit_core::evaluation::{Model, Workspace, evaluate_detail, evaluate_record};
use prfit_core::math::SplitMix64;
use prfit_core::report::{Names, ParticleJson};
use prfit_core::task::Task;
use prfit_server::NullModel;
use serde_json::{Map, Value, json};

/// The real model of the mix (built-in HRC task).
pub const REAL_STRUCTURE: &str = "6-RUS:G6P4";
/// Task of every model.
const TASK: &str = "hrc";
/// Dimension of the `null` model.
const NULL_DIM: usize = 17;
/// Busy wait per particle of the slow `null` variant (µs): up to 256 × 5 ms of server time per
/// batch, so that clients get killed while the server evaluates their batch, and their slots are
/// reused by new clients before the response is sent.
const SLOW_SLEEP_US: u64 = 5000;
/// Largest `null` batch (particles).
const MAX_NULL_BATCH: u64 = 256;
/// Largest number of random particles in a real batch.
const MAX_REAL_RANDOM: u64 = 24;
/// Connect timeout of a session (the server is up; dead clients may hold slots for a while).
const CONNECT_TIMEOUT: Duration = Duration::from_secs(30);
/// Statuses a well-formed request may get from a healthy server under load (schema/README.md §3).
const DOCUMENTED: [BatchStatus; 5] = [
    BatchStatus::DeadlineExpired,
    BatchStatus::Cancelled,
    BatchStatus::ClientLimit,
    BatchStatus::ShuttingDown,
    BatchStatus::Internal,
];

/// Kind of one request.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Opening a connection (no response awaited).
    Connect,
    /// `load_model`.
    Load,
    /// `null:17` batch.
    Null,
    /// Batch of the slow (`sleep_us`) `null:17` variant.
    Slow,
    /// `6-RUS:G6P4` batch.
    Real,
    /// `evaluate_detail` on either model.
    Detail,
    /// `ping`.
    Ping,
}

impl Kind {
    const ALL: [Kind; 7] =
        [Kind::Connect, Kind::Load, Kind::Null, Kind::Slow, Kind::Real, Kind::Detail, Kind::Ping];

    /// Whether this is an eval batch.
    pub fn is_batch(self) -> bool {
        matches!(self, Kind::Null | Kind::Slow | Kind::Real)
    }

    /// Name in the worker's event lines.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Connect => "connect",
            Kind::Load => "load",
            Kind::Null => "null",
            Kind::Slow => "slow",
            Kind::Real => "real",
            Kind::Detail => "detail",
            Kind::Ping => "ping",
        }
    }

    /// Kind of an event-line name.
    pub fn parse(name: &str) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| k.name() == name)
    }
}

/// How one request ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// The expected response.
    Ok,
    /// A documented error status (its name).
    Status(String),
    /// No response within the deadline.
    Timeout,
    /// A response that is not the expected one (why).
    Mismatch(String),
    /// No response for another reason: server gone, no server, iceoryx2 error (which).
    Lost(String),
}

impl Outcome {
    /// Word in the worker's event lines.
    pub fn word(&self) -> &'static str {
        match self {
            Outcome::Ok => "ok",
            Outcome::Status(_) => "status",
            Outcome::Timeout => "timeout",
            Outcome::Mismatch(_) => "mismatch",
            Outcome::Lost(_) => "lost",
        }
    }

    /// Detail text (status name or reason; empty for `ok` and `timeout`).
    pub fn detail(&self) -> &str {
        match self {
            Outcome::Ok | Outcome::Timeout => "",
            Outcome::Status(s) | Outcome::Mismatch(s) | Outcome::Lost(s) => s,
        }
    }
}

/// Outcome of a failed client call.
fn classify(e: ClientError) -> Outcome {
    let documented = |code: i32| BatchStatus::from_code(code).is_ok_and(|s| DOCUMENTED.contains(&s));
    match e {
        ClientError::Timeout(_) => Outcome::Timeout,
        // The deadline passed while the batch waited or was evaluated (its prefix is dropped).
        ClientError::Cancelled { .. } => Outcome::Status(BatchStatus::Cancelled.name().to_owned()),
        ClientError::Batch(s) if DOCUMENTED.contains(&s) => Outcome::Status(s.name().to_owned()),
        ClientError::Command(ref b) if documented(b.code) => Outcome::Status(b.status.clone()),
        // A wrong status, a wrong id or a malformed response: the answer to another request.
        ClientError::Batch(_)
        | ClientError::Command(_)
        | ClientError::UnknownStatus(_)
        | ClientError::Protocol(_) => Outcome::Mismatch(e.to_string()),
        other => Outcome::Lost(other.to_string()),
    }
}

/// Receiver of the request events of one client.
pub trait Recorder {
    /// A request of `kind` is about to be sent.
    fn sent(&mut self, kind: Kind);
    /// The request ended with `outcome` after `latency`; `particles` evaluated (0 unless `ok`).
    fn done(&mut self, kind: Kind, outcome: &Outcome, latency: Duration, particles: usize);
}

/// Sends one request through `f` (which checks the response and returns the particle count),
/// reporting it to `rec`.
fn request<T>(
    rec: &mut dyn Recorder,
    kind: Kind,
    f: impl FnOnce() -> Result<(T, usize), Outcome>,
) -> Result<T, Outcome> {
    rec.sent(kind);
    let start = Instant::now();
    let result = f();
    let (outcome, particles) = match &result {
        Ok((_, n)) => (Outcome::Ok, *n),
        Err(o) => (o.clone(), 0),
    };
    rec.done(kind, &outcome, start.elapsed(), particles);
    result.map(|(v, _)| v)
}

/// Model ids of one session.
#[derive(Clone, Copy, Debug)]
pub struct Models {
    null: u64,
    slow: u64,
    real: u64,
}

/// Random request generator of one client with the in-process reference.
pub struct Workload {
    rng: SplitMix64,
    model: Model,
    names: Names,
    ws: Workspace,
    /// Bounds of every parameter of the real model (normalized values).
    bounds: Vec<(f64, f64)>,
    /// Committed valid particles of [`REAL_STRUCTURE`] with their records once computed.
    valid: Vec<(&'static [f64], Option<Vec<f64>>)>,
    null_info: RecordInfo,
}

impl Workload {
    /// The generator of stream `seed`; compiles the real model.
    pub fn new(seed: u64) -> Result<Self, String> {
        let model = Model::compile(REAL_STRUCTURE, Task::hrc(), TASK).map_err(|e| e.to_string())?;
        let valid: Vec<_> = prfit_testkit::valid::VALID
            .iter()
            .filter(|s| s.structure == REAL_STRUCTURE)
            .flat_map(|s| s.particles.iter().map(|p| (*p, None)))
            .collect();
        if valid.is_empty() {
            return Err(format!("no committed valid particles of {REAL_STRUCTURE}"));
        }
        Ok(Self {
            rng: SplitMix64::new(seed),
            names: Names::new(&model),
            ws: Workspace::new(&model),
            bounds: model.layout().parameters().iter().map(|p| (p.lower, p.upper)).collect(),
            model,
            valid,
            null_info: RecordInfo::new(&["sum_sq", "sum_abs"], &["max_minus_one"]),
        })
    }

    /// Uniform integer in `lo..=hi`.
    pub fn between(&mut self, lo: u64, hi: u64) -> u64 {
        between(&mut self.rng, lo, hi)
    }

    /// `true` with probability `p`.
    fn chance(&mut self, p: f64) -> bool {
        self.rng.next_f64() < p
    }

    /// Connects a new client (one reported request of kind [`Kind::Connect`]).
    pub fn connect(
        &mut self,
        service: &str,
        deadline: Duration,
        rec: &mut dyn Recorder,
    ) -> Result<Client, Outcome> {
        request(rec, Kind::Connect, || {
            let client = Client::builder()
                .service(service)
                .deadline(deadline)
                .connect_timeout(CONNECT_TIMEOUT)
                .connect()
                .map_err(|e| Outcome::Lost(e.to_string()))?;
            Ok((client, 0))
        })
    }

    /// Loads the three models of the mix, one reported request each, checking every reply.
    pub fn load(&mut self, client: &mut Client, rec: &mut dyn Recorder) -> Result<Models, Outcome> {
        let null_id = model_id_of(&format!("null:{NULL_DIM}"));
        let null = load_checked(client, rec, &format!("null:{NULL_DIM}"), Map::new(), |h| {
            expect(h.model_id == null_id && h.dim == NULL_DIM, "null model")?;
            expect(h.record == self.null_info, "null record layout")
        })?;
        let slow_options = Map::from_iter([("sleep_us".to_owned(), json!(SLOW_SLEEP_US))]);
        let slow = load_checked(client, rec, &format!("null:{NULL_DIM}"), slow_options, |h| {
            expect(h.model_id == model_id_of(&h.description) && h.model_id != null_id, "slow null model id")?;
            expect(h.dim == NULL_DIM && h.record == self.null_info, "slow null model layout")
        })?;
        let (id, dim, width) = (self.model.id(), self.model.dimension(), self.model.record().width());
        let real = load_checked(client, rec, REAL_STRUCTURE, Map::new(), |h| {
            expect(h.model_id == id && h.dim == dim && h.record.width as usize == width, "real model")
        })?;
        Ok(Models { null, slow, real })
    }

    /// Sends one random request of the mix and checks its response.
    pub fn step(&mut self, client: &mut Client, models: &Models, rec: &mut dyn Recorder) -> Outcome {
        let pick = self.rng.next_f64();
        let result = if pick < 0.40 {
            self.null_batch(client, models, rec)
        } else if pick < 0.70 {
            self.real_batch(client, models, rec)
        } else if pick < 0.80 {
            self.detail(client, models, rec)
        } else {
            request(rec, Kind::Ping, || {
                let reply = client.ping().map_err(classify)?;
                expect(reply.protocol_version == PROTOCOL_VERSION, "ping reply")?;
                Ok(((), 0))
            })
        };
        result.err().unwrap_or(Outcome::Ok)
    }

    fn null_batch(
        &mut self,
        client: &mut Client,
        models: &Models,
        rec: &mut dyn Recorder,
    ) -> Result<(), Outcome> {
        let n = self.between(1, MAX_NULL_BATCH) as usize;
        let (kind, id) = if self.chance(0.1) { (Kind::Slow, models.slow) } else { (Kind::Null, models.null) };
        let x: Vec<f64> = (0..n * NULL_DIM).map(|_| self.rng.uniform(-1.0, 1.0)).collect();
        let width = self.null_info.width as usize;
        let mut want = vec![0.0; n * width];
        for (row, out) in x.chunks_exact(NULL_DIM).zip(want.chunks_exact_mut(width)) {
            out.copy_from_slice(&NullModel::record(row));
        }
        batch(client, rec, kind, id, &x, n, &want)
    }

    fn real_batch(
        &mut self,
        client: &mut Client,
        models: &Models,
        rec: &mut dyn Recorder,
    ) -> Result<(), Outcome> {
        let n_random = self.between(1, MAX_REAL_RANDOM) as usize;
        let n_valid = if self.chance(0.25) { self.between(1, 2) as usize } else { 0 };
        let n = n_random + n_valid;
        let (d, width) = (self.model.dimension(), self.model.record().width());
        // Row i is valid particle `which[i]` or random; valid rows go to random positions.
        let mut which: Vec<Option<usize>> = vec![None; n_random];
        for _ in 0..n_valid {
            let pos = self.between(0, which.len() as u64) as usize;
            let v = self.between(0, self.valid.len() as u64 - 1) as usize;
            which.insert(pos, Some(v));
        }
        let mut x = Vec::with_capacity(n * d);
        let mut want = vec![0.0; n * width];
        for (slot, out) in which.iter().zip(want.chunks_exact_mut(width)) {
            match slot {
                Some(v) => {
                    x.extend_from_slice(self.valid[*v].0);
                    out.copy_from_slice(self.valid_record(*v));
                }
                None => {
                    let row = self.random_particle();
                    evaluate_record(&self.model, &row, &mut self.ws, out);
                    x.extend_from_slice(&row);
                }
            }
        }
        batch(client, rec, Kind::Real, models.real, &x, n, &want)
    }

    fn detail(
        &mut self,
        client: &mut Client,
        models: &Models,
        rec: &mut dyn Recorder,
    ) -> Result<(), Outcome> {
        let (id, row, want) = if self.chance(0.5) {
            let row: Vec<f64> = (0..NULL_DIM).map(|_| self.rng.uniform(-1.0, 1.0)).collect();
            let record = NullModel::record(&row);
            let mut want = record_json(&self.null_info, &record);
            if let Value::Object(m) = &mut want {
                m.insert("detail".to_owned(), Value::Null);
            }
            (models.null, row, want)
        } else {
            // Valid particles have a full per-sample detail, but cost ~0.1 s on either side.
            let row = if self.chance(0.1) {
                let v = self.between(0, self.valid.len() as u64 - 1) as usize;
                self.valid[v].0.to_vec()
            } else {
                self.random_particle()
            };
            let (evaluation, detail) = evaluate_detail(&self.model, &row, &mut self.ws);
            let object = ParticleJson {
                names: &self.names,
                evaluation: &evaluation,
                eval_us: 0.0,
                detail: Some(&detail),
            };
            (models.real, row, object.to_value())
        };
        let want = without_eval_us(want);
        request(rec, Kind::Detail, || {
            let got = without_eval_us(client.evaluate_detail(id, &row).map_err(classify)?);
            expect(got == want, "evaluate_detail object differs from the in-process one")?;
            Ok(((), 1))
        })
    }

    /// A particle uniform within the parameter bounds of the real model.
    fn random_particle(&mut self) -> Vec<f64> {
        self.bounds.iter().map(|&(lo, hi)| self.rng.uniform(lo, hi)).collect()
    }

    /// In-process record of committed valid particle `v` (computed once).
    fn valid_record(&mut self, v: usize) -> &[f64] {
        let (model, ws) = (&self.model, &mut self.ws);
        let (particle, record) = &mut self.valid[v];
        record.get_or_insert_with(|| {
            let mut out = vec![0.0; model.record().width()];
            evaluate_record(model, particle, ws, &mut out);
            out
        })
    }
}

/// Uniform integer in `lo..=hi` from `rng` (`lo ≤ hi`).
pub fn between(rng: &mut SplitMix64, lo: u64, hi: u64) -> u64 {
    lo + rng.next_u64() % (hi - lo + 1)
}

/// The batch of `n` particles `x` on `model_id` as one reported request of `kind`; its records
/// must equal `want` (`n` records).
fn batch(
    client: &mut Client,
    rec: &mut dyn Recorder,
    kind: Kind,
    model_id: u64,
    x: &[f64],
    n: usize,
    want: &[f64],
) -> Result<(), Outcome> {
    request(rec, kind, || {
        let got = client.evaluate(model_id, x, n).map_err(classify)?;
        compare_records(&got.records, want, want.len() / n)?;
        Ok(((), n))
    })
}

/// `load_model` of `structure` with `options` as one reported request; `check` validates the reply.
fn load_checked(
    client: &mut Client,
    rec: &mut dyn Recorder,
    structure: &str,
    options: Map<String, Value>,
    check: impl FnOnce(&ModelHandle) -> Result<(), Outcome>,
) -> Result<u64, Outcome> {
    request(rec, Kind::Load, || {
        let handle = client.load_model(structure, TASK, options).map_err(classify)?;
        check(&handle)?;
        Ok((handle.model_id, 0))
    })
}

/// `Err(Mismatch(what))` unless `ok`.
fn expect(ok: bool, what: &str) -> Result<(), Outcome> {
    if ok { Ok(()) } else { Err(Outcome::Mismatch(format!("unexpected {what}"))) }
}

/// Compares records bit for bit except `eval_us`; the mismatch names the differing records.
fn compare_records(got: &[f64], want: &[f64], width: usize) -> Result<(), Outcome> {
    if got.len() != want.len() {
        return Err(Outcome::Mismatch(format!("{} values, expected {}", got.len(), want.len())));
    }
    let differs = |(g, w): &(&[f64], &[f64])| {
        (0..width).any(|k| k != RecordLayout::EVAL_US && g[k].to_bits() != w[k].to_bits())
    };
    let pairs: Vec<_> = got.chunks_exact(width).zip(want.chunks_exact(width)).collect();
    let bad: Vec<usize> = (0..pairs.len()).filter(|&i| differs(&pairs[i])).collect();
    match bad.first() {
        None => Ok(()),
        Some(&i) => Err(Outcome::Mismatch(format!(
            "{} of {} records differ, first: record {i} fval {} (expected {})",
            bad.len(),
            pairs.len(),
            pairs[i].0[0],
            pairs[i].1[0]
        ))),
    }
}

/// A JSON particle object without its `eval_us`, with numbers as a JSON round trip gives them.
fn without_eval_us(v: Value) -> Value {
    let mut v: Value =
        serde_json::to_string(&v).ok().and_then(|s| serde_json::from_str(&s).ok()).unwrap_or(v);
    if let Value::Object(m) = &mut v {
        m.remove("eval_us");
    }
    v
}
