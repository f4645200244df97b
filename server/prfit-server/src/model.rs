//! Model seam of the server: the [`ServedModel`] trait object per loaded model, the [`ModelFactory`]
//! hook that compiles models from `load_model` requests, and the deterministic `null:<d>` dummy
//! (docs/model.md §9.3).
//!
//! # Plugging in the fitness model
//!
//! The server never names a concrete model. `prfit-server`'s `main` passes a
//! `ModelFactory` to [`crate::server::run`]: [`crate::CoreFactory`] (the `prfit-core` fitness
//! models, `crate::core_model`). [`NullFactory`] alone accepts only
//! `null:<d>` and answers every other structure with [`LoadError::UnknownStructure`]. A
//! factory
//!
//! 1. canonicalizes the request in [`ModelFactory::describe`] (resolved structure name, task text
//!    or `"hrc"`, options in sorted key order), cheaply and deterministically: the model id is
//!    FNV-1a-64 of that string, so the server can answer a repeated `load_model` from its cache
//!    without compiling again, and ids stay stable across restarts;
//! 2. compiles the model in [`ModelFactory::load`] and returns it as `Arc<dyn ServedModel>`;
//!    per-thread scratch workspaces (docs/model.md §10.2) live inside the model, e.g. in a
//!    [`PerThread`] indexed by the rayon worker;
//! 3. delegates `null:` structures to [`NullFactory`] so transport benchmarks keep working.
//!
//! Factories need not check whether the dummy is enabled: [`crate::state::ServerState`] refuses
//! `null:` requests and hides `null:<d>` from `list_structures` unless `null_model` is on
//! (`--null-model`, schema/README.md §5).

use std::sync::{Arc, Mutex, PoisonError, TryLockError};
use std::time::{Duration, Instant};

use prfit_schema::RecordLayout;
use prfit_schema::control::{LoadModel, RecordInfo, record_json};
use serde_json::{Value, json};

use crate::group_times::GroupTimes;

/// Why a model could not be described or compiled (reported as `model_error` to the client).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LoadError {
    /// The structure name is not accepted by the factory.
    #[error("unknown structure or model {0:?}")]
    UnknownStructure(String),
    /// The task is not `"hrc"` and not a valid task file.
    #[error("invalid task: {0}")]
    InvalidTask(String),
    /// The options object has unknown or ill-typed entries.
    #[error("invalid options: {0}")]
    InvalidOptions(String),
    /// Compilation failed (e.g. structure rejected at admission, docs/model.md §1.6).
    #[error("model compilation failed: {0}")]
    Compile(String),
    /// `null:<d>` was requested from a server without `null_model` (schema/README.md §5).
    #[error(
        "the null:<d> transport dummy is disabled on this server; start prfit-server with \
         --null-model (or null_model = true in its configuration) to enable it"
    )]
    NullModelDisabled,
}

/// One compiled model as the server serves it: a pure, deterministic map from a normalized
/// parameter row to a result record (docs/model.md §5.6, §9.3). Shared by all worker threads of the
/// evaluation pool.
pub trait ServedModel: Send + Sync {
    /// Canonical model description (the model id is its FNV-1a-64).
    fn description(&self) -> &str;

    /// Number of parameters per particle.
    fn dimension(&self) -> usize;

    /// Record layout with entry names; `record_info().width` is the length of `out` in
    /// [`ServedModel::evaluate`].
    fn record_info(&self) -> &RecordInfo;

    /// Layout object as printed by `prfit layout --json` (docs/interfaces.md §3).
    fn layout_json(&self) -> &Value;

    /// Evaluates one particle. `row.len() == dimension()` and every entry is finite (the server
    /// handles non-finite input as `invalid_input` before calling); `out.len() ==
    /// record_info().width`. Must not allocate per call, must not panic on any finite input,
    /// and must be bitwise deterministic. `out[RecordLayout::EVAL_US]` is overwritten by the server.
    fn evaluate(&self, row: &[f64], out: &mut [f64]);

    /// Record of a row with a non-finite entry (`row.len() == dimension()`): stage
    /// `invalid_input`. The default is [`prfit_schema::fill_invalid_input_record`]; a model whose
    /// own invalid-input record differs (e.g. reports more values) overrides it, so that server
    /// and in-process records agree bit for bit. Same rules as [`ServedModel::evaluate`].
    fn evaluate_invalid_input(&self, row: &[f64], out: &mut [f64]) {
        let _ = row;
        prfit_schema::fill_invalid_input_record(self.record_info().layout(), out);
    }

    /// The time per stage group of the particles evaluated since the last call (docs/model.md
    /// §5.1), leaving zeros behind; called by the serving thread between chunks. The default
    /// (a model without stage groups, like `null:<d>`) measures nothing.
    fn take_group_times(&self) -> GroupTimes {
        GroupTimes::default()
    }

    /// One particle with per-sample detail (`evaluate_detail`, docs/interfaces.md §3 `--detail`).
    /// The default returns the record as JSON with `"detail": null`.
    fn evaluate_detail(&self, row: &[f64]) -> Value {
        let info = self.record_info();
        let mut out = vec![f64::NAN; info.width as usize];
        let t = Instant::now();
        if row.len() != self.dimension() || !row.iter().all(|v| v.is_finite()) {
            prfit_schema::fill_invalid_input_record(info.layout(), &mut out);
        } else {
            self.evaluate(row, &mut out);
        }
        out[RecordLayout::EVAL_US] = t.elapsed().as_secs_f64() * 1e6;
        let mut v = record_json(info, &out);
        if let Value::Object(m) = &mut v {
            m.insert("detail".to_owned(), Value::Null);
        }
        v
    }
}

/// Context handed to a factory when it compiles a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FactoryContext {
    /// Worker threads of the evaluation pool (size of per-thread workspace tables).
    pub threads: usize,
    /// Memory budget of the model (bytes, `max_model_bytes`): its per-thread workspaces and
    /// itself.
    pub max_model_bytes: u64,
}

/// Compiles models for `load_model` (the hook for the real fitness model, see the module docs).
pub trait ModelFactory: Send + Sync {
    /// Structure names or patterns this factory accepts (`list_structures`).
    fn structures(&self) -> Vec<String>;

    /// Canonical description of the model `request` asks for (cheap, deterministic, no
    /// compilation); errors here are the same as [`ModelFactory::load`] would return.
    fn describe(&self, request: &LoadModel) -> Result<String, LoadError>;

    /// Compiles the model; `description` is the value [`ModelFactory::describe`] returned.
    fn load(
        &self,
        request: &LoadModel,
        description: &str,
        ctx: &FactoryContext,
    ) -> Result<Arc<dyn ServedModel>, LoadError>;
}

/// Per-thread scratch storage for an [`ServedModel`]: one lazily created `W` per rayon worker of
/// the evaluation pool, reused across particles and batches (no allocation after warm-up).
#[derive(Debug)]
pub struct PerThread<W> {
    slots: Box<[Mutex<Option<W>>]>,
}

impl<W: Send> PerThread<W> {
    /// Table for a pool of `threads` workers.
    pub fn new(threads: usize) -> Self {
        Self { slots: (0..threads.max(1)).map(|_| Mutex::new(None)).collect() }
    }

    /// Runs `f` on the calling worker's scratch, creating it with `init` on first use. A thread
    /// outside the pool (the serving thread evaluating a small chunk itself while the pool is
    /// idle, `crate::scheduler::runs_inline`) borrows the first worker's scratch if it is free;
    /// otherwise, and with more workers than slots, a temporary one is used.
    pub fn with<R>(&self, init: impl FnOnce() -> W, f: impl FnOnce(&mut W) -> R) -> R {
        let guard = match rayon::current_thread_index() {
            Some(i) => self.slots.get(i).map(|slot| slot.lock().unwrap_or_else(PoisonError::into_inner)),
            None => match self.slots[0].try_lock() {
                Ok(guard) => Some(guard),
                Err(TryLockError::Poisoned(e)) => Some(e.into_inner()),
                Err(TryLockError::WouldBlock) => None,
            },
        };
        match guard {
            Some(mut guard) => f(guard.get_or_insert_with(init)),
            None => f(&mut init()),
        }
    }

    /// Calls `f` on every scratch created so far that no worker is using right now: a scratch in
    /// use by a particle of another chunk still in the pool is skipped (it is seen by a later
    /// call), so the serving thread never waits for a particle to finish.
    pub fn for_each(&self, mut f: impl FnMut(&mut W)) {
        for slot in &self.slots {
            let mut guard = match slot.try_lock() {
                Ok(guard) => guard,
                Err(TryLockError::Poisoned(e)) => e.into_inner(),
                Err(TryLockError::WouldBlock) => continue,
            };
            if let Some(w) = guard.as_mut() {
                f(w);
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// null:<d>
// ---------------------------------------------------------------------------------------------

/// Largest dimension accepted for `null:<d>`.
pub const NULL_MAX_DIM: usize = 4096;

/// Largest `sleep_us` option of `null:<d>` in µs per particle (1 s): enough to test deadlines,
/// cancellation and dead servers, small enough that one particle cannot hold a worker for long.
pub const NULL_MAX_SLEEP_US: u64 = 1_000_000;

/// Record width of `null:<d>`: the 4 fixed entries, 2 objectives, 2 physical values, 1
/// constraint (schema/README.md §5).
pub const NULL_RECORD_WIDTH: usize = 9;

/// Structure-name prefix of the transport dummy.
const NULL_PREFIX: &str = "null:";

/// Deterministic transport dummy `null:<d>` (docs/model.md §9.3).
///
/// For a row `x` of length `d`: `fval = Σ xᵢ²`, stage `valid` (0), assembly mode 0,
/// objectives `sum_sq = Σ xᵢ²` and `sum_abs = Σ |xᵢ|` (normalized) with the physical values
/// `√Σ xᵢ²` and `max |xᵢ|`, one constraint `max_minus_one = max xᵢ − 1`.
/// Sums run in index order (bitwise reproducible). Option `sleep_us` (integer µs,
/// ≤ [`NULL_MAX_SLEEP_US`]) makes each particle busy-wait that long, to test deadlines and
/// cancellation. Servers serve it only with `null_model` (`--null-model`).
#[derive(Debug, Clone)]
pub struct NullModel {
    description: String,
    dim: usize,
    sleep: Duration,
    record: RecordInfo,
    layout: Value,
}

impl NullModel {
    /// Record names of the dummy objectives.
    pub const OBJECTIVES: [&'static str; 2] = ["sum_sq", "sum_abs"];
    /// Record names of the dummy constraints.
    pub const CONSTRAINTS: [&'static str; 1] = ["max_minus_one"];

    /// The dummy of dimension `dim` (1 ..= [`NULL_MAX_DIM`]) with per-particle delay `sleep_us`.
    pub fn new(dim: usize, sleep_us: u64) -> Result<Self, LoadError> {
        if dim == 0 || dim > NULL_MAX_DIM {
            return Err(LoadError::UnknownStructure(format!(
                "null:{dim} (dimension must be 1..={NULL_MAX_DIM})"
            )));
        }
        let description =
            if sleep_us == 0 { format!("null:{dim}") } else { format!("null:{dim};sleep_us={sleep_us}") };
        let parameters: Vec<Value> = (0..dim)
            .map(|i| json!({"name": format!("x{i}"), "lower": -1.0, "upper": 1.0, "unit": "", "meaning": "dummy"}))
            .collect();
        let layout = json!({
            "structure": format!("null:{dim}"),
            "catalog_name": Value::Null,
            "parameters": parameters,
            "objectives": [
                {"name": "sum_sq", "direction": "min", "unit": ""},
                {"name": "sum_abs", "direction": "min", "unit": ""},
            ],
            "constraints": [{"name": "max_minus_one", "hard": false, "limit": 0.0, "unit": ""}],
        });
        Ok(Self {
            description,
            dim,
            sleep: Duration::from_micros(sleep_us),
            record: RecordInfo::new(&Self::OBJECTIVES, &Self::CONSTRAINTS),
            layout,
        })
    }

    /// Whether `structure` names the dummy (starts with `null:` after trimming), the same test
    /// the factories use to route a request to [`NullFactory`].
    pub fn is_null_structure(structure: &str) -> bool {
        structure.trim().starts_with(NULL_PREFIX)
    }

    /// The record of `row` (any length, class docs), `eval_us` = 0: `[fval, stage, mode, eval_us,
    /// sum_sq, sum_abs, √sum_sq, max |xᵢ|, max xᵢ − 1]`. The reference clients and tests compare
    /// server records against.
    pub fn record(row: &[f64]) -> [f64; NULL_RECORD_WIDTH] {
        let (mut sum_sq, mut sum_abs, mut max_abs, mut max) = (0.0_f64, 0.0_f64, 0.0_f64, f64::NEG_INFINITY);
        for &x in row {
            sum_sq += x * x;
            sum_abs += x.abs();
            max_abs = max_abs.max(x.abs());
            max = max.max(x);
        }
        let mut out = [0.0; NULL_RECORD_WIDTH];
        out[RecordLayout::FVAL] = sum_sq;
        out[RecordLayout::STAGE_CODE] = 0.0;
        out[RecordLayout::ASSEMBLY_MODE] = 0.0;
        out[RecordLayout::EVAL_US] = 0.0;
        out[4..].copy_from_slice(&[sum_sq, sum_abs, sum_sq.sqrt(), max_abs, max - 1.0]);
        out
    }

    /// Parses `null:<d>` (`None` if `structure` does not start with `null:`).
    pub fn parse_dim(structure: &str) -> Option<Result<usize, LoadError>> {
        let rest = structure.trim().strip_prefix(NULL_PREFIX)?;
        Some(rest.parse::<usize>().map_err(|_| LoadError::UnknownStructure(structure.to_owned())))
    }
}

impl ServedModel for NullModel {
    fn description(&self) -> &str {
        &self.description
    }

    fn dimension(&self) -> usize {
        self.dim
    }

    fn record_info(&self) -> &RecordInfo {
        &self.record
    }

    fn layout_json(&self) -> &Value {
        &self.layout
    }

    fn evaluate(&self, row: &[f64], out: &mut [f64]) {
        if !self.sleep.is_zero() {
            let t = Instant::now();
            while t.elapsed() < self.sleep {
                std::hint::spin_loop();
            }
        }
        out.copy_from_slice(&Self::record(row));
    }
}

/// Factory that accepts only `null:<d>` (options: `sleep_us`); every other structure is
/// [`LoadError::UnknownStructure`]. The task is ignored by the dummy.
#[derive(Debug, Clone, Copy, Default)]
pub struct NullFactory;

impl NullFactory {
    fn parse(request: &LoadModel) -> Result<(usize, u64), LoadError> {
        let dim = NullModel::parse_dim(&request.structure)
            .unwrap_or_else(|| Err(LoadError::UnknownStructure(request.structure.clone())))?;
        let mut sleep_us = 0;
        for (k, v) in &request.options {
            match (k.as_str(), v.as_u64()) {
                ("sleep_us", Some(us)) if us <= NULL_MAX_SLEEP_US => sleep_us = us,
                _ => return Err(LoadError::InvalidOptions(format!("null model: {k} = {v}"))),
            }
        }
        Ok((dim, sleep_us))
    }
}

impl ModelFactory for NullFactory {
    fn structures(&self) -> Vec<String> {
        vec!["null:<d>".to_owned()]
    }

    fn describe(&self, request: &LoadModel) -> Result<String, LoadError> {
        let (dim, sleep_us) = Self::parse(request)?;
        Ok(NullModel::new(dim, sleep_us)?.description)
    }

    fn load(
        &self,
        request: &LoadModel,
        _description: &str,
        _ctx: &FactoryContext,
    ) -> Result<Arc<dyn ServedModel>, LoadError> {
        let (dim, sleep_us) = Self::parse(request)?;
        Ok(Arc::new(NullModel::new(dim, sleep_us)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn null_model_values() {
        let m = NullModel::new(3, 0).unwrap();
        let mut out = [f64::NAN; 9];
        m.evaluate(&[1.0, -2.0, 0.5], &mut out);
        assert_eq!(out[0], 5.25);
        assert_eq!(&out[1..4], &[0.0, 0.0, 0.0]);
        assert_eq!(&out[4..], &[5.25, 3.5, 5.25_f64.sqrt(), 2.0, 0.0]);
        assert_eq!(m.record_info().width as usize, NULL_RECORD_WIDTH);
        assert_eq!(NullModel::record(&[1.0, -2.0, 0.5]).map(f64::to_bits), out.map(f64::to_bits));
        assert_eq!(m.layout_json()["parameters"].as_array().unwrap().len(), 3);
    }

    #[test]
    fn null_factory_parses_and_rejects() {
        let f = NullFactory;
        assert_eq!(f.describe(&LoadModel::new("null:17")).unwrap(), "null:17");
        let mut req = LoadModel::new("null:2");
        req.options.insert("sleep_us".into(), json!(10));
        assert_eq!(f.describe(&req).unwrap(), "null:2;sleep_us=10");
        assert!(matches!(f.describe(&LoadModel::new("6-RUS:G6P4")), Err(LoadError::UnknownStructure(_))));
        assert!(f.describe(&LoadModel::new("null:0")).is_err());
        assert!(f.describe(&LoadModel::new("null:x")).is_err());
        req.options.insert("sleep_us".into(), json!(NULL_MAX_SLEEP_US));
        assert!(f.describe(&req).is_ok());
        req.options.insert("sleep_us".into(), json!(NULL_MAX_SLEEP_US + 1));
        assert!(matches!(f.describe(&req), Err(LoadError::InvalidOptions(_))));
        req.options.insert("sleep_us".into(), json!(10));
        req.options.insert("bogus".into(), json!(1));
        assert!(matches!(f.describe(&req), Err(LoadError::InvalidOptions(_))));
        let m = f
            .load(
                &LoadModel::new("null:4"),
                "null:4",
                &FactoryContext { threads: 1, max_model_bytes: u64::MAX },
            )
            .unwrap();
        assert_eq!(m.dimension(), 4);
    }

    #[test]
    fn detail_json_maps_nan_to_null() {
        let m = NullModel::new(2, 0).unwrap();
        let v = m.evaluate_detail(&[0.5, f64::NAN]);
        assert_eq!(v["stage"], "invalid_input");
        assert_eq!(v["fval"], 1e14);
        assert_eq!(v["assembly_mode"], Value::Null);
        assert_eq!(v["physical"]["sum_sq"], Value::Null);
        let v = m.evaluate_detail(&[0.5, 1.0]);
        assert_eq!(v["stage"], "valid");
        assert_eq!(v["objectives"]["sum_sq"], 1.25);
        assert_eq!(v["constraints"]["max_minus_one"], 0.0);
    }

    #[test]
    fn per_thread_reuses_workspace_inside_pool() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let table = PerThread::<Vec<u32>>::new(1);
        pool.install(|| {
            for _ in 0..3 {
                table.with(Vec::new, |w| w.push(1));
            }
        });
        let kept: usize = pool.install(|| table.with(Vec::new, |w| w.len()));
        assert_eq!(kept, 3, "workspace of the worker was not kept");
        // Outside the pool the worker's scratch is borrowed while it is free …
        assert_eq!(table.with(Vec::new, |w| w.len()), 3);
        // … and a temporary is used while it is held.
        let held =
            |_: &mut Vec<u32>| std::thread::scope(|s| s.spawn(|| table.with(Vec::new, |w| w.len())).join());
        assert_eq!(table.with(Vec::new, held).unwrap(), 0);
        let mut total = 0;
        table.for_each(|w| total += w.len());
        assert_eq!(total, 3);
        // A scratch in use is skipped by `for_each` instead of waited for.
        let skipped = |_: &mut Vec<u32>| {
            std::thread::scope(|s| {
                s.spawn(|| {
                    let mut seen = 0;
                    table.for_each(|_| seen += 1);
                    seen
                })
                .join()
            })
        };
        assert_eq!(table.with(Vec::new, skipped).unwrap(), 0);
    }
}
