//! Eval-request front door (docs/model.md §9.3): `prfit_server::protocol::validate_request` on an
//! arbitrary `EvalRequestHeader`, payload length, batch limit and clock, then — for an accepted
//! request — `run_batch` of an arbitrary `f64` payload on the models the registry holds
//! (`null:<d>` dummies and compiled `prfit-core` fitness models).
//!
//! Invariants: never panics (a model panic aborts here, whereas the server would mask it as a
//! `numeric_error` record); an accepted request satisfies every checked rule; every record has the
//! model's width, a known stage code and a finite `eval_us ≥ 0`; a row with a non-finite entry is
//! `invalid_input` with fval 1e14; the parallel batch equals the serial `run_particle`
//! record for record, bit for bit except `eval_us`.
#![no_main]

use std::sync::{Mutex, OnceLock};

use arbitrary::Arbitrary;
use libfuzzer_sys::fuzz_target;
use prfit_schema::control::LoadModel;
use prfit_schema::{
    EvalRequestHeader, FVAL_INVALID_INPUT, PROTOCOL_VERSION, Record, RecordLayout, model_id_of,
};
use prfit_server::batch::{run_batch, run_particle};
use prfit_server::protocol::{ValidRequest, validate_request};
use prfit_server::registry::ModelRegistry;
use prfit_server::{CoreFactory, FactoryContext, ModelFactory, ServedModel};

/// Models in the registry: transport dummies, then fitness models (HRC task).
const STRUCTURES: [&str; 5] = ["null:1", "null:3", "null:17", "6-RUS:G6P4", "6-RRRS:G6P4"];
/// Largest batch limit for a dummy model.
const MAX_NULL_PARTICLES: usize = 64;
/// Largest batch limit for a fitness model (one in-bounds particle costs ~0.1 s instrumented).
const MAX_CORE_PARTICLES: usize = 2;
/// Worker threads of the evaluation pool (more than one, so batches really split).
const THREADS: usize = 2;

struct Fixture {
    pool: rayon::ThreadPool,
    registry: ModelRegistry,
    ids: Vec<u64>,
}

fn fixture() -> &'static Mutex<Fixture> {
    static FIXTURE: OnceLock<Mutex<Fixture>> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(THREADS).build().expect("pool");
        let mut registry = ModelRegistry::new(STRUCTURES.len());
        let ctx = FactoryContext { threads: THREADS, max_model_bytes: u64::MAX };
        let ids = STRUCTURES
            .iter()
            .map(|s| {
                let request = LoadModel::new(*s);
                let description = CoreFactory.describe(&request).expect("describe");
                let model = CoreFactory.load(&request, &description, &ctx).expect("load");
                let id = model_id_of(&description);
                registry.insert(id, model);
                id
            })
            .collect();
        Mutex::new(Fixture { pool, registry, ids })
    })
}

/// How the payload length relates to the header.
#[derive(Arbitrary, Debug)]
enum PayloadLen {
    /// `n_particles · n_params` (saturating).
    Exact,
    /// Any length.
    Raw(u32),
}

#[derive(Arbitrary, Debug)]
struct Input {
    /// `PROTOCOL_VERSION` unless set (then the raw value).
    protocol_version: Option<u32>,
    flags: u32,
    batch_id: u64,
    /// Index into the loaded models; out of range → `raw_model_id`.
    model: u8,
    raw_model_id: u64,
    n_particles: u32,
    /// The model dimension unless set.
    n_params: Option<u32>,
    payload_len: PayloadLen,
    max_batch_particles: u8,
    deadline_unix_ns: u64,
    now_unix_ns: u64,
    /// Map finite values into the model's parameter bounds (reaches the fitness pipeline).
    fit_to_bounds: bool,
    /// Payload values, repeated cyclically (zeros if empty).
    values: Vec<f64>,
}

/// `lower + (upper − lower)·frac(|v|)` for a finite `v`; non-finite values stay.
fn fit(v: f64, lower: f64, upper: f64) -> f64 {
    if v.is_finite() { lower + (upper - lower) * v.abs().fract() } else { v }
}

fn bounds(model: &dyn ServedModel) -> Vec<(f64, f64)> {
    let params = model.layout_json()["parameters"].as_array().expect("layout parameters");
    params.iter().map(|p| (p["lower"].as_f64().unwrap(), p["upper"].as_f64().unwrap())).collect()
}

fuzz_target!(|input: Input| {
    let mut guard = fixture().lock().unwrap_or_else(|e| e.into_inner());
    let fx = &mut *guard;
    let model_id = fx.ids.get(usize::from(input.model)).copied().unwrap_or(input.raw_model_id);
    let dim = fx.registry.get(model_id).map_or(0, |m| m.dimension()) as u32;
    let header = EvalRequestHeader {
        protocol_version: input.protocol_version.unwrap_or(PROTOCOL_VERSION),
        flags: input.flags,
        batch_id: input.batch_id,
        model_id,
        n_particles: input.n_particles,
        n_params: input.n_params.unwrap_or(dim),
        deadline_unix_ns: input.deadline_unix_ns,
    };
    let (n, d) = (header.n_particles as usize, header.n_params as usize);
    let payload_len = match input.payload_len {
        PayloadLen::Exact => n.saturating_mul(d),
        PayloadLen::Raw(len) => len as usize,
    };
    let core = STRUCTURES.get(usize::from(input.model)).is_some_and(|s| !s.starts_with("null:"));
    let cap = if core { MAX_CORE_PARTICLES } else { MAX_NULL_PARTICLES };
    let max_batch = usize::from(input.max_batch_particles) % (cap + 1);

    let Ok(ValidRequest { model, .. }) =
        validate_request(&header, payload_len, max_batch, &mut fx.registry, input.now_unix_ns)
    else {
        return;
    };
    assert_eq!(header.protocol_version, PROTOCOL_VERSION);
    assert_eq!(header.flags, 0);
    assert_eq!(model.dimension(), d);
    assert_eq!(n.checked_mul(d), Some(payload_len));
    assert!(n <= max_batch);
    assert!(header.deadline_unix_ns == 0 || input.now_unix_ns <= header.deadline_unix_ns);

    let bounds = bounds(model.as_ref());
    assert_eq!(bounds.len(), d);
    let payload: Vec<f64> = (0..payload_len)
        .map(|i| {
            let v = if input.values.is_empty() { 0.0 } else { input.values[i % input.values.len()] };
            let (lower, upper) = bounds[i % d];
            if input.fit_to_bounds { fit(v, lower, upper) } else { v }
        })
        .collect();
    let info = model.record_info();
    let layout = info.layout();
    let w = info.width as usize;
    assert_eq!(layout.width(), w);
    let mut records = vec![f64::NAN; n * w];
    run_batch(&fx.pool, model.as_ref(), &payload, &mut records);

    let mut serial = vec![f64::NAN; w];
    for (i, row) in payload.chunks_exact(d).enumerate() {
        let record = layout.record(&records, i).expect("record in range");
        assert_eq!(record.values().len(), w);
        let stage = record.stage().unwrap_or_else(|| panic!("particle {i}: bad stage code {record:?}"));
        assert!(record.eval_us().is_finite() && record.eval_us() >= 0.0, "particle {i}: {record:?}");
        if row.iter().any(|v| !v.is_finite()) {
            assert_eq!(stage, "invalid_input", "particle {i}: {row:?}");
            assert_eq!(record.fval(), FVAL_INVALID_INPUT);
        }
        // On a pool worker, like the batch: the model's per-worker scratch is reused.
        fx.pool.install(|| run_particle(model.as_ref(), row, &mut serial));
        let serial = Record::new(layout, &serial).expect("serial record width");
        for k in (0..w).filter(|&k| k != RecordLayout::EVAL_US) {
            assert_eq!(
                record.values()[k].to_bits(),
                serial.values()[k].to_bits(),
                "particle {i} entry {k}: batch {record:?} serial {serial:?}"
            );
        }
    }
});
