//! Evaluation of the particles of one eval batch (or chunk) on the pool or on the calling thread
//! (docs/model.md §9.1, §9.3), independent of the transport so it can be tested and reused
//! in-process.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use prfit_schema::{FVAL_INVALID_INPUT, RecordLayout, STAGE_NUMERIC_ERROR, fill_invalid_input_record};
use rayon::prelude::*;

use crate::model::ServedModel;

/// Evaluates one particle into `out` (one record): non-finite input → `invalid_input`
/// (code 45, fval 1e14, [`ServedModel::evaluate_invalid_input`]), a panicking model → `numeric_error` (code 46, fval 1e14); sets `eval_us`.
pub fn run_particle(model: &dyn ServedModel, row: &[f64], out: &mut [f64]) {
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

/// Evaluates a batch on `pool` (docs/model.md §9.1): `input` is `n × dimension` row-major, `out` is
/// `n × record_width`; each worker fills disjoint records. Lengths must have been validated.
///
/// Every particle is a job of its own (particle costs differ by up to 10⁴×, docs/model.md §10.2):
/// a worker that finishes early steals the next particle instead of waiting for a sibling's
/// share of the chunk.
pub fn run_batch(pool: &rayon::ThreadPool, model: &dyn ServedModel, input: &[f64], out: &mut [f64]) {
    run_batch_until(pool, model, input, out, None);
}

/// [`run_batch`] that starts no particle once `deadline` has passed (checked before every
/// particle, schema/README.md §6). Returns `None` if every particle was evaluated, else
/// `Some(i)`: particles `0 .. i` were evaluated, particle `i` was not (records from `i` on are
/// to be discarded; workers may have finished some of them).
pub fn run_batch_until(
    pool: &rayon::ThreadPool,
    model: &dyn ServedModel,
    input: &[f64],
    out: &mut [f64],
    deadline: Option<Instant>,
) -> Option<usize> {
    pool.install(|| run_par_until(model, input, out, deadline))
}

/// [`run_batch_until`] in the **current** rayon pool (for a job already running on a worker of
/// the evaluation pool, `crate::scheduler::Chunk::run`); the result is the same.
pub fn run_par_until(
    model: &dyn ServedModel,
    input: &[f64],
    out: &mut [f64],
    deadline: Option<Instant>,
) -> Option<usize> {
    let (d, w) = shape(model)?;
    // The lowest index of a skipped particle; every particle below it was evaluated.
    let first_skipped = AtomicUsize::new(usize::MAX);
    input.par_chunks_exact(d).zip(out.par_chunks_exact_mut(w)).enumerate().with_max_len(1).for_each(
        |(i, (row, rec))| {
            if expired(deadline) {
                first_skipped.fetch_min(i, Ordering::Relaxed);
            } else {
                run_particle(model, row, rec);
            }
        },
    );
    let i = first_skipped.into_inner();
    (i != usize::MAX).then_some(i)
}

/// [`run_batch`] on the calling thread, in order: for chunks too small to be worth the hand-off
/// to the pool (`crate::scheduler::runs_inline`). The records are the same bit for bit (each
/// depends only on its row), but `eval_us`.
pub fn run_inline(model: &dyn ServedModel, input: &[f64], out: &mut [f64]) {
    run_inline_until(model, input, out, None);
}

/// [`run_inline`] that stops before the first particle that would start after `deadline`; the
/// result is that of [`run_batch_until`] (`Some(i)`: particles `0 .. i` evaluated, the rest not).
pub fn run_inline_until(
    model: &dyn ServedModel,
    input: &[f64],
    out: &mut [f64],
    deadline: Option<Instant>,
) -> Option<usize> {
    let (d, w) = shape(model)?;
    for (i, (row, rec)) in input.chunks_exact(d).zip(out.chunks_exact_mut(w)).enumerate() {
        if expired(deadline) {
            return Some(i);
        }
        run_particle(model, row, rec);
    }
    None
}

/// Whether `deadline` has passed (never without one).
fn expired(deadline: Option<Instant>) -> bool {
    deadline.is_some_and(|d| Instant::now() >= d)
}

/// `(dimension, record width)` of `model`, `None` if either is 0 (nothing to evaluate).
fn shape(model: &dyn ServedModel) -> Option<(usize, usize)> {
    let (d, w) = (model.dimension(), model.record_info().width as usize);
    (d > 0 && w > 0).then_some((d, w))
}

/// Summed `eval_us` of the records `out` (`record_width` each), non-finite entries left out.
pub fn eval_us_sum(model: &dyn ServedModel, out: &[f64]) -> f64 {
    let w = (model.record_info().width as usize).max(1);
    out.chunks_exact(w).map(|r| r[RecordLayout::EVAL_US]).filter(|us| us.is_finite()).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::NullModel;
    use crate::scheduler::chunk_len;
    use prfit_schema::Record;

    #[test]
    fn chunked_evaluation_is_bit_identical() {
        let m = NullModel::new(5, 0).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let input: Vec<f64> = (0..23 * 5).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut whole = vec![0.0; 23 * 9];
        run_batch(&pool, &m, &input, &mut whole);
        for chunk in [1, 2, 5, 22] {
            let mut out = vec![0.0; 23 * 9];
            let mut done = 0;
            while done < 23 {
                let k = chunk_len(chunk, 2, None, 23 - done);
                run_batch(&pool, &m, &input[done * 5..(done + k) * 5], &mut out[done * 9..(done + k) * 9]);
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
    fn a_passed_deadline_starts_no_particle() {
        let m = NullModel::new(3, 0).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let input: Vec<f64> = (0..6 * 3).map(|i| i as f64 * 0.1).collect();
        let past = Some(Instant::now());
        let mut out = vec![-7.0; 6 * 9];
        assert_eq!(run_batch_until(&pool, &m, &input, &mut out, past), Some(0));
        assert_eq!(run_inline_until(&m, &input, &mut out, past), Some(0));
        assert!(out.iter().all(|&v| v == -7.0), "nothing evaluated");
        let later = Some(Instant::now() + std::time::Duration::from_secs(3600));
        assert_eq!(run_batch_until(&pool, &m, &input, &mut out, later), None);
        let mut inline = vec![0.0; 6 * 9];
        assert_eq!(run_inline_until(&m, &input, &mut inline, None), None);
        for (a, b) in out.chunks_exact(9).zip(inline.chunks_exact(9)) {
            assert_eq!(a[RecordLayout::FVAL].to_bits(), b[RecordLayout::FVAL].to_bits());
        }
    }

    #[test]
    fn inline_evaluation_is_bit_identical_to_the_pool() {
        let m = NullModel::new(4, 0).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let mut input: Vec<f64> = (0..31 * 4).map(|i| (i as f64 * 0.61).cos()).collect();
        input[9] = f64::NAN;
        let (mut pooled, mut inline) = (vec![0.0; 31 * 9], vec![1.0; 31 * 9]);
        run_batch(&pool, &m, &input, &mut pooled);
        run_inline(&m, &input, &mut inline);
        for (a, b) in pooled.chunks_exact(9).zip(inline.chunks_exact(9)) {
            for k in (0..9).filter(|&k| k != RecordLayout::EVAL_US) {
                assert_eq!(a[k].to_bits(), b[k].to_bits());
            }
            assert!(b[RecordLayout::EVAL_US] >= 0.0);
        }
        // The summed eval_us leaves non-finite entries out.
        let rest: f64 = inline.chunks_exact(9).skip(1).map(|r| r[RecordLayout::EVAL_US]).sum();
        inline[RecordLayout::EVAL_US] = f64::NAN;
        assert_eq!(eval_us_sum(&m, &inline), rest);
    }

    #[test]
    fn batch_matches_serial_and_flags_non_finite_rows() {
        let m = NullModel::new(3, 0).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let input = [0.1, 0.2, 0.3, f64::NAN, 0.0, 0.0, 1.0, -1.0, f64::INFINITY, -0.5, 0.25, 0.125];
        let mut out = vec![0.0; 4 * 9];
        run_batch(&pool, &m, &input, &mut out);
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
    impl ServedModel for Panicky {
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
        run_particle(&m, &[1.0], &mut out);
        std::panic::set_hook(hook);
        let r = Record::new(m.record_info().layout(), &out).unwrap();
        assert_eq!(r.stage(), Some("numeric_error"));
        assert_eq!(r.fval(), 1e14);
    }
}
