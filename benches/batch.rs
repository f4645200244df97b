//! Criterion benches of batch throughput on the built-in HRC task (docs/model.md §10.3: from 1 to
//! 2 threads ≥ 1.8×):
//!
//! * `batch/<structure>/threads=<t>`: one batch like a swarm of `prfit synth` — [`N_UNIFORM`]
//!   seeded uniform particles in the bounds (most end at a reference-point stage) with the
//!   committed valid particles of the structure spread among them — evaluated by
//!   `evaluate_batch_in` on a pool of `t` threads;
//! * printed once: the throughput ratio of 2 to 1 threads (medians of [`TIMING_RUNS`] batches).

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use prfit_core::evaluation::{Model, evaluate_batch_in};
use prfit_core::math::SplitMix64;
use prfit_core::task::Task;
use prfit_testkit::valid::VALID;
use rayon::ThreadPool;

/// Structures benched (one batch each).
const STRUCTURES: [&str; 2] = ["6-RUS:G6P4", "6-RRRS:G6P4"];
/// Uniform particles per batch besides the valid ones.
const N_UNIFORM: usize = 60;
/// Batches per thread count for the printed ratio (median).
const TIMING_RUNS: usize = 3;

fn pool(threads: usize) -> ThreadPool {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool")
}

/// The batch of `model` (module docs): uniform particles, the valid ones at evenly spaced rows.
fn swarm_batch(model: &Model, structure: &str) -> Vec<f64> {
    let bounds: Vec<(f64, f64)> = model.layout().parameters().iter().map(|p| (p.lower, p.upper)).collect();
    let mut rng = SplitMix64::derive(0xba7c, &[structure.len() as u64]);
    let mut rows: Vec<Vec<f64>> =
        (0..N_UNIFORM).map(|_| bounds.iter().map(|&(lo, hi)| rng.uniform(lo, hi)).collect()).collect();
    let valid = VALID.iter().find(|v| v.structure == structure).expect("valid particles of the structure");
    let step = (N_UNIFORM / valid.particles.len().max(1)).max(1);
    for (k, p) in valid.particles.iter().enumerate() {
        rows.insert((k * step + step / 2).min(rows.len()), p.to_vec());
    }
    rows.concat()
}

/// Median wall time (s) of [`TIMING_RUNS`] evaluations of the batch `x` on `pool`.
fn median_s(pool: &ThreadPool, model: &Model, x: &[f64], out: &mut [f64]) -> f64 {
    let mut times: Vec<f64> = (0..TIMING_RUNS)
        .map(|_| {
            let t = Instant::now();
            evaluate_batch_in(pool, model, x, out).expect("batch");
            t.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[TIMING_RUNS / 2]
}

fn batch(c: &mut Criterion) {
    let pools = [(1, pool(1)), (2, pool(2))];
    for structure in STRUCTURES {
        let model = Model::compile(structure, Task::hrc(), "hrc").expect("admitted structure");
        let x = swarm_batch(&model, structure);
        let n = x.len() / model.dimension();
        let mut out = vec![0.0; n * model.record().width()];
        let one = median_s(&pools[0].1, &model, &x, &mut out);
        let two = median_s(&pools[1].1, &model, &x, &mut out);
        println!(
            "batch/{structure}: {n} particles, 1 thread {:.1} ms, 2 threads {:.1} ms: throughput × {:.2}",
            one * 1e3,
            two * 1e3,
            one / two
        );
        let mut group = c.benchmark_group(format!("batch/{structure}"));
        group.sample_size(10).throughput(Throughput::Elements(n as u64));
        for (threads, pool) in &pools {
            group.bench_function(format!("threads={threads}"), |b| {
                b.iter(|| evaluate_batch_in(pool, &model, black_box(&x), &mut out).expect("batch"))
            });
        }
        group.finish();
    }
}

criterion_group!(benches, batch);
criterion_main!(benches);
