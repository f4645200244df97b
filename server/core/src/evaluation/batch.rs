//! Batch evaluation: many particles of one or several models across the threads of a rayon pool
//! (docs/model.md §5.6, §9.1, §10.2 rules 1 and 5).
//!
//! Particles are independent work items (their costs differ by four orders of magnitude between
//! an input abort and a valid particle), so a batch is a list scheduled one particle at a time:
//! every worker takes the next particle of the list from a shared cursor until the list is empty,
//! so no worker idles while another still holds unstarted particles. The list is ordered by the
//! caller's predicted cost, most expensive first ([`BatchPart::cost`]), which keeps the tail
//! short. Every worker allocates one [`Workspace`] per model it meets and reuses it for all its
//! particles of that model; the pipeline resets it per particle, so records are bitwise identical
//! whatever the thread count, batch composition or order; only `eval_us` (the wall time of the
//! particle) varies. No pool is configured here: the batch runs in the caller's current pool
//! (`pool.install(..)`), or use [`evaluate_batch_in`].

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};
use std::time::Instant;

use rayon::ThreadPool;
use rayon::prelude::*;

use super::model::Model;
use super::pipeline::evaluate;
use super::result::Evaluation;
use super::workspace::Workspace;

/// Buffer lengths that do not describe a batch of the model (a caller bug or a malformed
/// request; the particles' values are never the cause).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum BatchError {
    /// The parameter buffer is not `n × dimension` values.
    #[error("parameter buffer holds {len} values, not a multiple of the model dimension {dimension}")]
    Params {
        /// Values given.
        len: usize,
        /// Model dimension `d`.
        dimension: usize,
    },
    /// The record buffer is not `n × record width` values.
    #[error("record buffer holds {len} values; {n_particles} particles need {expected}")]
    Records {
        /// Values given.
        len: usize,
        /// Particles in the parameter buffer.
        n_particles: usize,
        /// `n_particles × width`.
        expected: usize,
    },
    /// The cost hints are neither empty nor one per particle.
    #[error("{len} cost hints for {n_particles} particles")]
    Costs {
        /// Hints given.
        len: usize,
        /// Particles in the parameter buffer.
        n_particles: usize,
    },
}

/// Number of particles of a batch with `params_len` parameter values and `out_len` record values
/// for `model`, or why the lengths do not fit (`n × d` and `n × width`, docs/model.md §9.3).
pub fn batch_len(model: &Model, params_len: usize, out_len: usize) -> Result<usize, BatchError> {
    let d = model.dimension();
    if d == 0 || !params_len.is_multiple_of(d) {
        return Err(BatchError::Params { len: params_len, dimension: d });
    }
    let n = params_len / d;
    let expected = n * model.record().width();
    if out_len != expected {
        return Err(BatchError::Records { len: out_len, n_particles: n, expected });
    }
    Ok(n)
}

/// The particles of one model in a batch of several models ([`evaluate_parts`]).
#[derive(Debug)]
pub struct BatchPart<'a> {
    /// The model of the particles.
    pub model: &'a Model,
    /// `n × d` normalized parameter vectors, row-major.
    pub params: &'a [f64],
    /// `n × width` records, row-major (docs/model.md §9.3), written by the batch.
    pub out: &'a mut [f64],
    /// Predicted cost per particle in any unit shared by the parts of a batch (e.g. the
    /// `eval_us` of a nearby particle), or empty for none (cost 0). Only the order in which the
    /// particles start depends on it, never a record.
    pub cost: &'a [f64],
}

impl<'a> BatchPart<'a> {
    /// The part of `params` → `out` of `model` without cost hints.
    pub fn new(model: &'a Model, params: &'a [f64], out: &'a mut [f64]) -> Self {
        BatchPart { model, params, out, cost: &[] }
    }

    /// Number of particles, or why the buffers do not describe a batch of the model.
    pub fn n_particles(&self) -> Result<usize, BatchError> {
        let n = batch_len(self.model, self.params.len(), self.out.len())?;
        if !self.cost.is_empty() && self.cost.len() != n {
            return Err(BatchError::Costs { len: self.cost.len(), n_particles: n });
        }
        Ok(n)
    }
}

/// Evaluates one particle `p` with the scratch `ws` and writes its flat record (docs/model.md §9.3)
/// into `out` (length [`super::RecordLayout::width`]), with `eval_us` = wall time of
/// [`evaluate`] in µs. Returns the evaluation.
///
/// # Panics
/// If `out` does not have the record width (a caller bug, never particle data).
pub fn evaluate_record(model: &Model, p: &[f64], ws: &mut Workspace, out: &mut [f64]) -> Evaluation {
    let start = Instant::now();
    let e = evaluate(model, p, ws);
    let eval_us = start.elapsed().as_secs_f64() * 1e6;
    e.write_record(model.record(), eval_us, out);
    e
}

/// Evaluates the particles `params` (`n × d` normalized vectors, row-major) in the **current**
/// rayon pool and writes their records into `out` (`n × width`, row-major, docs/model.md §9.3).
/// Returns `n`.
///
/// Invalid particles (NaN, ±∞, bound excursions) get `invalid_input` records; they never fail
/// the batch. Records do not depend on the pool size or the batch order (docs/model.md §5.6).
pub fn evaluate_batch(model: &Model, params: &[f64], out: &mut [f64]) -> Result<usize, BatchError> {
    evaluate_parts(&mut [BatchPart::new(model, params, out)])
}

/// Evaluates the particles of every part (one model each) in the **current** rayon pool as one
/// batch and writes each part's records into its `out`. Returns the number of particles.
///
/// The particles start in the order of decreasing [`BatchPart::cost`] (ties in part and row
/// order), one at a time, each on the next free worker; records do not depend on the order, the
/// composition of the batch or the pool size (docs/model.md §5.6). Nothing is evaluated if a
/// part's buffers do not fit its model.
pub fn evaluate_parts(parts: &mut [BatchPart<'_>]) -> Result<usize, BatchError> {
    let order = start_order(parts)?;
    if order.is_empty() {
        return Ok(0);
    }
    let inputs: Vec<(&Model, &[f64])> = parts.iter().map(|p| (p.model, p.params)).collect();
    // One lock per record: each is taken by exactly one worker, so none is ever contended.
    let records: Vec<Vec<Mutex<&mut [f64]>>> = parts
        .iter_mut()
        .map(|p| p.out.chunks_exact_mut(p.model.record().width()).map(Mutex::new).collect())
        .collect();
    let next = AtomicUsize::new(0);
    let workers = rayon::current_num_threads().clamp(1, order.len());
    (0..workers).into_par_iter().with_max_len(1).for_each(|_| {
        let mut scratch: Vec<Option<Workspace>> = inputs.iter().map(|_| None).collect();
        while let Some(&(j, i)) = order.get(next.fetch_add(1, Ordering::Relaxed)) {
            let (model, params) = inputs[j];
            let d = model.dimension();
            let ws = scratch[j].get_or_insert_with(|| Workspace::new(model));
            let mut record = records[j][i].lock().unwrap_or_else(PoisonError::into_inner);
            evaluate_record(model, &params[i * d..(i + 1) * d], ws, &mut record);
        }
    });
    Ok(order.len())
}

/// `(part, row)` of every particle of `parts` in the order of decreasing cost hint, equal costs
/// in part and row order (a stable sort), or why a part's buffers do not fit its model.
pub fn start_order(parts: &[BatchPart<'_>]) -> Result<Vec<(usize, usize)>, BatchError> {
    let lens = parts.iter().map(BatchPart::n_particles).collect::<Result<Vec<_>, _>>()?;
    let mut order: Vec<(usize, usize)> =
        lens.iter().enumerate().flat_map(|(j, &n)| (0..n).map(move |i| (j, i))).collect();
    let cost = |&(j, i): &(usize, usize)| parts[j].cost.get(i).copied().unwrap_or(0.0);
    order.sort_by(|a, b| cost(b).total_cmp(&cost(a)));
    Ok(order)
}

/// [`evaluate_batch`] on the threads of `pool`.
pub fn evaluate_batch_in(
    pool: &ThreadPool,
    model: &Model,
    params: &[f64],
    out: &mut [f64],
) -> Result<usize, BatchError> {
    pool.install(|| evaluate_batch(model, params, out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluation::model::RECORD_HEAD;
    use crate::evaluation::stage::{Penalty, Stage};
    use crate::evaluation::testing::VALID;
    use crate::math::SplitMix64;
    use crate::robot::LegChain;
    use crate::robot::catalog::Catalog;
    use crate::robot::params::BOUND_TOLERANCE;
    use crate::task::Task;

    /// Index of `eval_us` in a record.
    const EVAL_US: usize = 3;

    fn model(name: &str) -> Model {
        Model::compile(name, Task::hrc(), "hrc").expect("admitted structure")
    }

    fn pool(threads: usize) -> ThreadPool {
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool")
    }

    /// Records as bit patterns with `eval_us` zeroed (the only non-deterministic field).
    fn bits(records: &[f64], width: usize) -> Vec<Vec<u64>> {
        records
            .chunks_exact(width)
            .map(|r| r.iter().enumerate().map(|(k, v)| if k == EVAL_US { 0 } else { v.to_bits() }).collect())
            .collect()
    }

    /// Particle kinds of the random streams below.
    #[derive(Clone, Copy, Debug, PartialEq)]
    enum Kind {
        /// Uniform in the bounds.
        Inside,
        /// Uniform in the bounds widened by a quarter of the range on each side.
        Around,
        /// Bounds, and excursions just inside / just beyond the clamping tolerance.
        Edge,
        /// Inside, with one entry NaN or ±∞.
        NonFinite,
    }

    /// One random vector of `kind` for `model`.
    fn sample(model: &Model, kind: Kind, rng: &mut SplitMix64) -> Vec<f64> {
        let params = model.layout().parameters();
        let mut p: Vec<f64> = params
            .iter()
            .map(|info| {
                let (lo, hi) = (info.lower, info.upper);
                let range = hi - lo;
                match kind {
                    Kind::Inside | Kind::NonFinite => rng.uniform(lo, hi),
                    Kind::Around => rng.uniform(lo - 0.25 * range, hi + 0.25 * range),
                    Kind::Edge => {
                        let step = [0.0, 0.1, -0.1, 2.0, -2.0][(rng.next_u64() % 5) as usize];
                        let edge = if rng.next_f64() < 0.5 { lo } else { hi };
                        let outward = if edge == lo { -1.0 } else { 1.0 };
                        edge + outward * step * BOUND_TOLERANCE * range
                    }
                }
            })
            .collect();
        if kind == Kind::NonFinite {
            let k = (rng.next_u64() % p.len() as u64) as usize;
            p[k] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][(rng.next_u64() % 3) as usize];
        }
        p
    }

    /// Whether `p` must be rejected as `invalid_input` (docs/model.md §1.7), decided independently of
    /// the layout code: a non-finite entry or an excursion beyond `1e-9·(ub − lb)`.
    fn must_be_invalid(model: &Model, p: &[f64]) -> bool {
        model.layout().parameters().iter().zip(p).any(|(info, &v)| {
            let tol = BOUND_TOLERANCE * (info.upper - info.lower);
            !v.is_finite() || v < info.lower - tol || v > info.upper + tol
        })
    }

    /// A mixed batch of `n` particles: mostly inside the bounds, some invalid.
    fn mixed_batch(model: &Model, n: usize, seed: u64) -> Vec<f64> {
        let mut rng = SplitMix64::new(seed);
        let kinds = [Kind::Inside, Kind::Inside, Kind::Inside, Kind::Around, Kind::Edge, Kind::NonFinite];
        (0..n).flat_map(|i| sample(model, kinds[i % kinds.len()], &mut rng)).collect()
    }

    #[test]
    fn shuffled_batches_on_one_and_two_threads_are_bitwise_identical() {
        let m = model("6-RUS:G6P4");
        let (d, w) = (m.dimension(), m.record().width());
        let n = 48;
        let mut params = mixed_batch(&m, n, 0x5eed);
        // A valid particle runs every stage of the pipeline.
        params[..d].copy_from_slice(&VALID[0]);

        let mut serial = vec![0.0; n * w];
        let mut ws = Workspace::new(&m);
        for (p, r) in params.chunks_exact(d).zip(serial.chunks_exact_mut(w)) {
            evaluate_record(&m, p, &mut ws, r);
        }

        let mut one = vec![f64::NAN; n * w];
        assert_eq!(evaluate_batch_in(&pool(1), &m, &params, &mut one), Ok(n));

        // Reverse-interleaved permutation: particle order[i] goes to position i.
        let order: Vec<usize> = (0..n).map(|i| if i % 2 == 0 { n - 1 - i / 2 } else { i / 2 }).collect();
        let shuffled: Vec<f64> = order.iter().flat_map(|&i| params[i * d..(i + 1) * d].to_vec()).collect();
        let mut two = vec![f64::NAN; n * w];
        assert_eq!(evaluate_batch_in(&pool(2), &m, &shuffled, &mut two), Ok(n));
        let mut unshuffled = vec![f64::NAN; n * w];
        for (pos, &i) in order.iter().enumerate() {
            unshuffled[i * w..(i + 1) * w].copy_from_slice(&two[pos * w..(pos + 1) * w]);
        }

        let (valid, _) = Evaluation::read_record(m.record(), &serial[..w]).unwrap();
        assert_eq!(valid.stage, Stage::Valid, "the batch holds one complete evaluation");
        let reference = bits(&serial, w);
        assert_eq!(bits(&one, w), reference);
        assert_eq!(bits(&unshuffled, w), reference);
        // The same particle evaluated twice inside one batch (workspace reuse) gives one record.
        let twice = [&params[..d], &params[..d]].concat();
        let mut rec = vec![0.0; 2 * w];
        evaluate_batch_in(&pool(2), &m, &twice, &mut rec).unwrap();
        assert_eq!(bits(&rec[..w], w), bits(&rec[w..], w));
        assert_eq!(bits(&rec[..w], w)[0], reference[0]);
        for r in one.chunks_exact(w).chain(two.chunks_exact(w)) {
            assert!(r[EVAL_US].is_finite() && r[EVAL_US] >= 0.0, "eval_us {}", r[EVAL_US]);
        }
    }

    /// Two models in one batch, with cost hints that interleave them, give the records of two
    /// separate batches on one and on two threads.
    #[test]
    fn parts_of_two_models_give_the_records_of_separate_batches() {
        let (a, b) = (model("6-RUS:G6P4"), model("6-RRRS:G6P4"));
        let (wa, wb) = (a.record().width(), b.record().width());
        let (na, nb) = (14, 9);
        let mut xa = mixed_batch(&a, na, 21);
        xa[..a.dimension()].copy_from_slice(&VALID[0]);
        let xb = mixed_batch(&b, nb, 22);
        let mut expected_a = vec![f64::NAN; na * wa];
        let mut expected_b = vec![f64::NAN; nb * wb];
        evaluate_batch_in(&pool(1), &a, &xa, &mut expected_a).unwrap();
        evaluate_batch_in(&pool(1), &b, &xb, &mut expected_b).unwrap();
        let cost_a: Vec<f64> = (0..na).map(|i| (i % 5) as f64).collect();
        let cost_b: Vec<f64> = (0..nb).map(|i| (i % 3) as f64 + 0.5).collect();
        for threads in [1, 2] {
            let mut out_a = vec![f64::NAN; na * wa];
            let mut out_b = vec![f64::NAN; nb * wb];
            let n = pool(threads).install(|| {
                evaluate_parts(&mut [
                    BatchPart { cost: &cost_a, ..BatchPart::new(&a, &xa, &mut out_a) },
                    BatchPart { cost: &cost_b, ..BatchPart::new(&b, &xb, &mut out_b) },
                ])
            });
            assert_eq!(n, Ok(na + nb));
            assert_eq!(bits(&out_a, wa), bits(&expected_a, wa), "{threads} threads");
            assert_eq!(bits(&out_b, wb), bits(&expected_b, wb), "{threads} threads");
        }
    }

    #[test]
    fn particles_start_most_expensive_first() {
        let m = model("6-RUS:G6P4");
        let (d, w) = (m.dimension(), m.record().width());
        let (x, mut out) = (vec![0.5; 4 * d], vec![0.0; 4 * w]);
        let (y, mut out_y) = (vec![0.5; 3 * d], vec![0.0; 3 * w]);
        let cost = [1.0, 7.0, f64::NAN, 7.0];
        let parts = [
            BatchPart { cost: &cost, ..BatchPart::new(&m, &x, &mut out) },
            BatchPart::new(&m, &y, &mut out_y),
        ];
        // NaN sorts above every number (`total_cmp`); equal costs keep part and row order.
        let expected = vec![(0, 2), (0, 1), (0, 3), (0, 0), (1, 0), (1, 1), (1, 2)];
        assert_eq!(start_order(&parts), Ok(expected));
    }

    #[test]
    fn parts_with_bad_lengths_evaluate_nothing() {
        let m = model("6-RUS:G6P4");
        let (d, w) = (m.dimension(), m.record().width());
        let x = vec![0.5; 2 * d];
        let (mut good, mut bad) = (vec![0.0; 2 * w], vec![0.0; 2 * w]);
        let err = evaluate_parts(&mut [
            BatchPart::new(&m, &x, &mut good),
            BatchPart { cost: &[1.0], ..BatchPart::new(&m, &x, &mut bad) },
        ]);
        assert_eq!(err, Err(BatchError::Costs { len: 1, n_particles: 2 }));
        let err = evaluate_parts(&mut [BatchPart::new(&m, &x[1..], &mut good)]);
        assert_eq!(err, Err(BatchError::Params { len: 2 * d - 1, dimension: d }));
        assert!(good.iter().chain(&bad).all(|&v| v == 0.0), "nothing written on error");
        assert_eq!(evaluate_parts(&mut []), Ok(0));
    }

    #[test]
    fn records_match_the_evaluations() {
        let m = model("6-RUS:G6P4");
        let w = m.record().width();
        let params = mixed_batch(&m, 12, 7);
        let mut out = vec![0.0; 12 * w];
        evaluate_batch(&m, &params, &mut out).unwrap();
        let mut ws = Workspace::new(&m);
        for (p, r) in params.chunks_exact(m.dimension()).zip(out.chunks_exact(w)) {
            let (read, _) = Evaluation::read_record(m.record(), r).expect("well-formed record");
            let direct = evaluate(&m, p, &mut ws);
            assert_eq!(read.stage, direct.stage);
            assert_eq!(read.fval.to_bits(), direct.fval.to_bits());
        }
    }

    #[test]
    fn bad_buffer_lengths_are_errors_not_panics() {
        let m = model("6-RUS:G6P4");
        let (d, w) = (m.dimension(), m.record().width());
        let mut out = vec![0.0; 2 * w];
        assert_eq!(
            evaluate_batch(&m, &vec![0.5; 2 * d - 1], &mut out),
            Err(BatchError::Params { len: 2 * d - 1, dimension: d })
        );
        assert_eq!(
            evaluate_batch(&m, &vec![0.5; 3 * d], &mut out),
            Err(BatchError::Records { len: 2 * w, n_particles: 3, expected: 3 * w })
        );
        assert_eq!(evaluate_batch(&m, &[], &mut []), Ok(0));
        assert!(out.iter().all(|&v| v == 0.0), "nothing written on error");
    }

    /// Robustness: 10 000 seeded vectors per leg chain, inside and around the bounds, with NaN and
    /// ±∞ sprinkled in, never panic; every record is well formed; exactly the vectors that violate
    /// docs/model.md §1.7 are `invalid_input` with fval 1e14.
    #[test]
    fn random_vectors_never_panic() {
        const N: usize = 10_000;
        // Per mille of uniform in-bounds vectors: they run the pipeline up to the reference
        // points (≈ 15 ms each in a debug build), the others mostly stop at the input stage.
        const INSIDE_PER_MILLE: u64 = 10;
        let catalog = Catalog::builtin();
        let invalid = Penalty::invalid_input().value();
        for chain in LegChain::ALL {
            // The admitted variant with the most parameters of the chain (largest n_G + n_P).
            let name = catalog
                .admitted(chain)
                .filter(|e| e.admission() == Ok(crate::robot::catalog::Admission::Admitted))
                .max_by_key(|e| (e.structure.base.number() == 8, e.structure.platform.number() >= 4))
                .map(|e| e.name.clone())
                .expect("admitted variant");
            let m = model(&name);
            let (d, w) = (m.dimension(), m.record().width());
            let mut rng = SplitMix64::derive(0xb47c, &[chain as u64]);
            let params: Vec<f64> = (0..N)
                .flat_map(|_| {
                    let r = rng.next_u64() % 1000;
                    let kind = match r {
                        _ if r < INSIDE_PER_MILLE => Kind::Inside,
                        _ if r < INSIDE_PER_MILLE + 100 => Kind::Edge,
                        _ if r < INSIDE_PER_MILLE + 300 => Kind::NonFinite,
                        _ => Kind::Around,
                    };
                    sample(&m, kind, &mut rng)
                })
                .collect();
            let mut out = vec![0.0; N * w];
            assert_eq!(evaluate_batch(&m, &params, &mut out), Ok(N));
            let mut n_invalid = 0;
            for (p, r) in params.chunks_exact(d).zip(out.chunks_exact(w)) {
                let (e, eval_us) = Evaluation::read_record(m.record(), r).expect("well-formed record");
                assert!(eval_us.is_finite() && eval_us >= 0.0);
                assert!(e.fval.is_finite() && e.fval >= 0.0, "{name}: fval {} for {p:?}", e.fval);
                assert!(e.stage.band().contains(e.fval), "{name}: {} outside {:?}", e.fval, e.stage);
                if must_be_invalid(&m, p) {
                    n_invalid += 1;
                    assert_eq!(e.stage, Stage::InvalidInput, "{name}: {p:?}");
                    assert_eq!(e.fval, invalid);
                    assert!(
                        r[RECORD_HEAD.len()..][..m.record().n_objectives()].iter().all(|&v| v == invalid)
                    );
                } else {
                    assert_ne!(e.stage, Stage::InvalidInput, "{name}: in-bounds vector rejected: {p:?}");
                }
            }
            assert!(n_invalid > N / 2 && n_invalid < N, "{name}: {n_invalid} invalid of {N}");
        }
    }
}
