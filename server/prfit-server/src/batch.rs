//! Validation and parallel evaluation of one eval batch (SPEC.md §9.1, §9.3), independent of the
//! transport so it can be tested and reused in-process.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use prfit_schema::{
    BatchStatus, EvalRequestHeader, FVAL_INVALID_INPUT, PROTOCOL_VERSION, RecordLayout, STAGE_NUMERIC_ERROR,
    fill_invalid_input_record,
};
use rayon::prelude::*;

use crate::model::Evaluator;
use crate::registry::ModelRegistry;

/// Current wall clock in ns since the UNIX epoch (0 if the clock is before 1970).
pub fn unix_now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

/// Target compute time of one automatic chunk (`chunk_particles = 0`): long enough that the
/// per-chunk overhead (one dispatch to the pool, some µs) is negligible, short enough that a small
/// batch of another client waits at most this long per queued client.
pub const AUTO_CHUNK_TARGET: Duration = Duration::from_millis(5);

/// Particles per automatic chunk while a model's cost is still unknown (times the pool size).
const PROBE_PARTICLES_PER_THREAD: usize = 4;

/// A request that passed [`validate_request`].
pub struct ValidRequest {
    /// The model to evaluate with.
    pub model: Arc<dyn Evaluator>,
    /// Time left until `deadline_unix_ns` at validation (`None`: no deadline). The server adds it
    /// to the monotonic receipt time once; realtime is compared only at this one point.
    pub time_left: Option<Duration>,
}

/// Checks a request before any indexing (SPEC.md §9.3): protocol version, reserved flags,
/// `n_particles·n_params == payload_len`, batch limit, known model, model dimension, deadline
/// (against the realtime clock `now_unix_ns`). Returns the model and the time left until the
/// deadline on success, else the status of the error response.
pub fn validate_request(
    header: &EvalRequestHeader,
    payload_len: usize,
    max_batch_particles: usize,
    registry: &mut ModelRegistry,
    now_unix_ns: u64,
) -> Result<ValidRequest, BatchStatus> {
    if header.protocol_version != PROTOCOL_VERSION {
        return Err(BatchStatus::ProtocolMismatch);
    }
    if header.flags != 0 {
        return Err(BatchStatus::Malformed);
    }
    let n = header.n_particles as usize;
    match n.checked_mul(header.n_params as usize) {
        Some(len) if len == payload_len => {}
        _ => return Err(BatchStatus::Malformed),
    }
    if n > max_batch_particles {
        return Err(BatchStatus::OversizedBatch);
    }
    let model = registry.get(header.model_id).ok_or(BatchStatus::UnknownModel)?;
    if model.dimension() != header.n_params as usize {
        return Err(BatchStatus::DimensionMismatch);
    }
    let time_left = match header.deadline_unix_ns {
        0 => None,
        d if now_unix_ns > d => return Err(BatchStatus::DeadlineExpired),
        d => Some(Duration::from_nanos(d - now_unix_ns)),
    };
    Ok(ValidRequest { model, time_left })
}

/// Particles in the next chunk of a batch with `remaining` particles left: `configured`
/// (`chunk_particles`) if nonzero, else about [`AUTO_CHUNK_TARGET`] at the measured `cost_ns` per
/// particle (a small probe of 4 particles per thread while unknown), rounded up to a multiple of
/// `threads`. Always in `1..=remaining` (for `remaining ≥ 1`).
pub fn chunk_len(configured: usize, threads: usize, cost_ns: Option<f64>, remaining: usize) -> usize {
    let threads = threads.max(1);
    let n = if configured > 0 {
        configured
    } else {
        let auto = match cost_ns {
            Some(ns) if ns > 0.0 => (AUTO_CHUNK_TARGET.as_nanos() as f64 / ns).min(u32::MAX as f64) as usize,
            Some(_) => usize::MAX,
            None => PROBE_PARTICLES_PER_THREAD * threads,
        };
        auto.max(1).div_ceil(threads).saturating_mul(threads)
    };
    n.clamp(1, remaining.max(1))
}

/// Evaluates one particle into `out` (one record): non-finite input → `invalid_input`
/// (code 45, fval 1e14, [`Evaluator::evaluate_invalid_input`]), a panicking model → `numeric_error` (code 46, fval 1e14); sets `eval_us`.
pub fn evaluate_particle(model: &dyn Evaluator, row: &[f64], out: &mut [f64]) {
    let layout = model.record_info().layout();
    let t = Instant::now();
    if row.iter().all(|v| v.is_finite()) {
        if catch_unwind(AssertUnwindSafe(|| model.evaluate(row, out))).is_err() {
            fill_invalid_input_record(layout, out);
            out[RecordLayout::FVAL] = FVAL_INVALID_INPUT;
            out[RecordLayout::STAGE_CODE] = f64::from(STAGE_NUMERIC_ERROR);
        }
    } else if catch_unwind(AssertUnwindSafe(|| model.evaluate_invalid_input(row, out))).is_err() {
        fill_invalid_input_record(layout, out);
    }
    out[RecordLayout::EVAL_US] = t.elapsed().as_secs_f64() * 1e6;
}

/// Evaluates a batch on `pool` (SPEC.md §9.1): `input` is `n × dimension` row-major, `out` is
/// `n × record_width`; each worker fills disjoint records. Lengths must have been validated.
pub fn evaluate_batch(pool: &rayon::ThreadPool, model: &dyn Evaluator, input: &[f64], out: &mut [f64]) {
    let (d, w) = (model.dimension(), model.record_info().width as usize);
    if d == 0 || w == 0 {
        return;
    }
    pool.install(|| {
        input
            .par_chunks_exact(d)
            .zip(out.par_chunks_exact_mut(w))
            .for_each(|(row, rec)| evaluate_particle(model, row, rec));
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::NullModel;
    use prfit_schema::{Record, model_id_of};

    fn registry() -> (ModelRegistry, u64) {
        let mut r = ModelRegistry::new(4);
        let id = model_id_of("null:3");
        r.insert(id, Arc::new(NullModel::new(3, 0).unwrap()));
        (r, id)
    }

    #[test]
    fn validation_statuses() {
        let (mut r, id) = registry();
        let ok = EvalRequestHeader::new(1, id, 2, 3, 0);
        assert_eq!(validate_request(&ok, 6, 10, &mut r, 0).ok().map(|v| v.time_left), Some(None));
        let zero = EvalRequestHeader { n_particles: 0, ..ok };
        assert!(validate_request(&zero, 0, 10, &mut r, 0).is_ok(), "zero particles are a valid batch");
        let later = EvalRequestHeader { deadline_unix_ns: 1_000_100, ..ok };
        assert_eq!(
            validate_request(&later, 6, 10, &mut r, 1_000).ok().and_then(|v| v.time_left),
            Some(Duration::from_nanos(999_100))
        );
        let v = |h: EvalRequestHeader, len: usize, r: &mut ModelRegistry| {
            validate_request(&h, len, 10, r, 100).err()
        };
        assert_eq!(
            v(EvalRequestHeader { protocol_version: 9, ..ok }, 6, &mut r),
            Some(BatchStatus::ProtocolMismatch)
        );
        assert_eq!(v(EvalRequestHeader { flags: 1, ..ok }, 6, &mut r), Some(BatchStatus::Malformed));
        assert_eq!(v(ok, 5, &mut r), Some(BatchStatus::Malformed));
        let huge = EvalRequestHeader { n_particles: u32::MAX, n_params: u32::MAX, ..ok };
        assert_eq!(v(huge, 6, &mut r), Some(BatchStatus::Malformed));
        assert_eq!(
            v(EvalRequestHeader { n_particles: 11, n_params: 3, ..ok }, 33, &mut r),
            Some(BatchStatus::OversizedBatch)
        );
        assert_eq!(
            v(EvalRequestHeader { model_id: id ^ 1, ..ok }, 6, &mut r),
            Some(BatchStatus::UnknownModel)
        );
        assert_eq!(
            v(EvalRequestHeader { n_params: 2, n_particles: 3, ..ok }, 6, &mut r),
            Some(BatchStatus::DimensionMismatch)
        );
        assert_eq!(
            v(EvalRequestHeader { deadline_unix_ns: 99, ..ok }, 6, &mut r),
            Some(BatchStatus::DeadlineExpired)
        );
        assert_eq!(v(EvalRequestHeader { deadline_unix_ns: 100, ..ok }, 6, &mut r), None);
    }

    #[test]
    fn chunk_lengths() {
        assert_eq!(chunk_len(7, 2, None, 100), 7);
        assert_eq!(chunk_len(7, 2, None, 3), 3);
        assert_eq!(chunk_len(0, 2, None, 100), 8, "probe: 4 per thread");
        assert_eq!(chunk_len(0, 2, Some(1e6), 100), 6, "5 ms at 1 ms/particle, multiple of 2 threads");
        assert_eq!(chunk_len(0, 4, Some(1e9), 100), 4, "at least one particle per thread");
        assert_eq!(chunk_len(0, 2, Some(50.0), 64), 64);
        assert_eq!(chunk_len(0, 2, Some(0.0), 64), 64);
        assert_eq!(chunk_len(0, 2, Some(50.0), 0), 1);
    }

    #[test]
    fn chunked_evaluation_is_bit_identical() {
        let m = NullModel::new(5, 0).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let input: Vec<f64> = (0..23 * 5).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut whole = vec![0.0; 23 * 9];
        evaluate_batch(&pool, &m, &input, &mut whole);
        for chunk in [1, 2, 5, 22] {
            let mut out = vec![0.0; 23 * 9];
            let mut done = 0;
            while done < 23 {
                let k = chunk_len(chunk, 2, None, 23 - done);
                evaluate_batch(
                    &pool,
                    &m,
                    &input[done * 5..(done + k) * 5],
                    &mut out[done * 9..(done + k) * 9],
                );
                done += k;
            }
            for (a, b) in whole.chunks_exact(9).zip(out.chunks_exact(9)) {
                for k in (0..9).filter(|&k| k != RecordLayout::EVAL_US) {
                    assert_eq!(a[k].to_bits(), b[k].to_bits(), "chunk {chunk}");
                }
            }
        }
    }

    #[test]
    fn batch_matches_serial_and_flags_non_finite_rows() {
        let m = NullModel::new(3, 0).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let input = [0.1, 0.2, 0.3, f64::NAN, 0.0, 0.0, 1.0, -1.0, f64::INFINITY, -0.5, 0.25, 0.125];
        let mut out = vec![0.0; 4 * 9];
        evaluate_batch(&pool, &m, &input, &mut out);
        let layout = m.record_info().layout();
        for i in 0..4 {
            let r = layout.record(&out, i).unwrap();
            let row = &input[3 * i..3 * i + 3];
            if row.iter().all(|v| v.is_finite()) {
                let mut serial = [0.0; 9];
                m.evaluate(row, &mut serial);
                for k in (0..9).filter(|&k| k != RecordLayout::EVAL_US) {
                    assert_eq!(r.values()[k].to_bits(), serial[k].to_bits());
                }
                assert_eq!(r.stage(), Some("valid"));
            } else {
                assert_eq!(r.stage(), Some("invalid_input"));
                assert_eq!(r.fval(), 1e14);
            }
            assert!(r.eval_us() >= 0.0);
        }
        let _ = Record::new(layout, &out[..9]).unwrap();
    }

    struct Panicky(NullModel);
    impl Evaluator for Panicky {
        fn description(&self) -> &str {
            "panicky"
        }
        fn dimension(&self) -> usize {
            self.0.dimension()
        }
        fn record_info(&self) -> &prfit_schema::control::RecordInfo {
            self.0.record_info()
        }
        fn layout_json(&self) -> &serde_json::Value {
            self.0.layout_json()
        }
        fn evaluate(&self, row: &[f64], _out: &mut [f64]) {
            if row[0] > 0.5 {
                panic!("model bug");
            }
        }
    }

    #[test]
    fn panicking_model_yields_numeric_error_record() {
        let m = Panicky(NullModel::new(1, 0).unwrap());
        let mut out = [0.0; 9];
        let hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {}));
        evaluate_particle(&m, &[1.0], &mut out);
        std::panic::set_hook(hook);
        let r = Record::new(m.record_info().layout(), &out).unwrap();
        assert_eq!(r.stage(), Some("numeric_error"));
        assert_eq!(r.fval(), 1e14);
    }
}
