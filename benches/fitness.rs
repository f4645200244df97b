//! Criterion benches of the per-particle fitness cost on the built-in HRC task (docs/model.md §10.3):
//!
//! * `abort/<structure>/<stage>`: seeded uniform random particles within the layout bounds of
//!   `6-RUS:G6P4` and `6-RRRS:G6P4`, classified once by the stage at which they end; each bench
//!   cycles through up to [`PER_STAGE`] particles of one frequent stage (budget: a reference-point
//!   IK failure ≤ 50 µs);
//! * `valid/<structure>`: the first committed valid particle of each leg chain
//!   (`prfit_testkit::valid`), a full evaluation;
//! * `valid_reference_points/<structure>`: the same particle with a configuration-jump limit of
//!   1e-12 rad, so every mode stops at the first trajectory step: the reference-point part;
//! * printed once in the setup: the cost per trajectory sample and assembly mode of each valid
//!   particle, (full − reference-point part) / (`N_t` × modes that entered the trajectory group),
//!   and the full time over the same count (budget ≤ 20 µs).
//!
//! One thread, one reused [`Workspace`] per model, as a worker of the batch evaluator runs it.

use std::collections::BTreeMap;
use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use prfit_core::evaluation::{Model, Stage, Workspace, evaluate};
use prfit_core::math::SplitMix64;
use prfit_core::task::Task;
use prfit_core::task::hrc::hrc_definition;
use prfit_testkit::valid::{VALID, ValidSet};

/// Structures of the abort-stage benches.
const RANDOM_STRUCTURES: [&str; 2] = ["6-RUS:G6P4", "6-RRRS:G6P4"];
/// Uniform particles drawn per structure for the classification.
const N_RANDOM: usize = 400;
/// Stages with fewer hits than this are not benched.
const MIN_HITS: usize = 3;
/// Particles per stage that a bench cycles through.
const PER_STAGE: usize = 8;
/// Repetitions of the setup timing of a valid particle (median).
const TIMING_RUNS: usize = 7;

fn hrc_model(structure: &str) -> Model {
    Model::compile(structure, Task::hrc(), "hrc").expect("admitted structure")
}

/// The HRC task with a configuration-jump limit of 1e-12 rad: every mode that reaches the
/// trajectory stops at its first step (`traj_configuration_jump`).
fn reference_points_model(structure: &str) -> Model {
    let mut def = hrc_definition();
    def.limits.configuration_jump = 1e-12;
    let task = Task::new(def).expect("consistent task");
    Model::compile(structure, task, "hrc, configuration_jump = 1e-12").expect("admitted structure")
}

/// Median wall time of [`TIMING_RUNS`] evaluations of `p` (µs).
fn median_us(model: &Model, p: &[f64], ws: &mut Workspace) -> f64 {
    let mut times: Vec<f64> = (0..TIMING_RUNS)
        .map(|_| {
            let t = Instant::now();
            black_box(evaluate(model, black_box(p), ws));
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[TIMING_RUNS / 2]
}

/// Seeded uniform particles of `model` grouped by their stage, at most [`PER_STAGE`] each, with
/// the number of hits per stage.
fn classify(model: &Model, seed: u64) -> BTreeMap<Stage, (usize, Vec<Vec<f64>>)> {
    let mut rng = SplitMix64::new(seed);
    let mut ws = Workspace::new(model);
    let mut by_stage: BTreeMap<Stage, (usize, Vec<Vec<f64>>)> = BTreeMap::new();
    for _ in 0..N_RANDOM {
        let p: Vec<f64> = model.layout().parameters().iter().map(|i| rng.uniform(i.lower, i.upper)).collect();
        let stage = evaluate(model, &p, &mut ws).stage;
        let (hits, kept) = by_stage.entry(stage).or_default();
        *hits += 1;
        if kept.len() < PER_STAGE {
            kept.push(p);
        }
    }
    by_stage
}

fn abort_stages(c: &mut Criterion) {
    for (k, structure) in RANDOM_STRUCTURES.into_iter().enumerate() {
        let model = hrc_model(structure);
        let by_stage = classify(&model, 2024 + k as u64);
        let histogram: Vec<String> =
            by_stage.iter().map(|(s, (hits, _))| format!("{} {hits}", s.name())).collect();
        println!("{structure}: {N_RANDOM} uniform particles: {}", histogram.join(", "));
        let mut ws = Workspace::new(&model);
        let mut group = c.benchmark_group(format!("abort/{structure}"));
        for (stage, (hits, particles)) in &by_stage {
            if *hits < MIN_HITS {
                continue;
            }
            let mut next = 0;
            group.bench_function(stage.name(), |b| {
                b.iter(|| {
                    next = (next + 1) % particles.len();
                    evaluate(&model, black_box(&particles[next]), &mut ws).fval
                })
            });
        }
        group.finish();
    }
}

/// The first valid set of every leg chain.
fn one_per_chain() -> Vec<&'static ValidSet> {
    let mut sets: Vec<&ValidSet> = Vec::new();
    for set in VALID {
        if sets.last().is_none_or(|s| s.chain() != set.chain()) {
            sets.push(set);
        }
    }
    sets
}

/// Modes of the last evaluation with `ws`, and how many of them entered the trajectory group
/// (stage code ≤ 22: a trajectory, post-trajectory or valid outcome).
fn modes_on_trajectory(ws: &Workspace) -> (usize, usize) {
    let entered = |s: Stage| s.code() <= Stage::TrajIkFailed.code();
    ws.mode_stages().fold((0, 0), |(n, e), (_, s)| (n + 1, e + usize::from(entered(s))))
}

fn valid_particles(c: &mut Criterion) {
    for set in one_per_chain() {
        let (model, reference) = (hrc_model(set.structure), reference_points_model(set.structure));
        let (mut ws, mut ws_ref) = (Workspace::new(&model), Workspace::new(&reference));
        let p = set.particles[0];
        let e = evaluate(&model, p, &mut ws);
        assert_eq!(e.stage, Stage::Valid, "{}: committed valid particle", set.structure);
        let (modes, entered) = modes_on_trajectory(&ws);
        let stopped = evaluate(&reference, p, &mut ws_ref).stage;
        assert_eq!(stopped, Stage::TrajConfigurationJump, "{}: stops at the first step", set.structure);
        let n_samples = model.task().trajectory().map_or(0, |t| t.len());
        let (full, reference_part) = (median_us(&model, p, &mut ws), median_us(&reference, p, &mut ws_ref));
        let per_mode_sample = |t: f64| t / (n_samples * entered.max(1)) as f64;
        println!(
            "{}: valid particle {full:.0} µs, reference points {reference_part:.0} µs; {modes} modes, \
             {entered} entered the trajectory ({n_samples} samples): {:.2} µs per sample per mode \
             ({:.2} µs with the reference-point part)",
            set.structure,
            per_mode_sample(full - reference_part),
            per_mode_sample(full),
        );
        let mut group = c.benchmark_group("valid");
        group.bench_function(set.structure, |b| b.iter(|| evaluate(&model, black_box(p), &mut ws).fval));
        group.finish();
        let mut group = c.benchmark_group("valid_reference_points");
        group.bench_function(set.structure, |b| {
            b.iter(|| evaluate(&reference, black_box(p), &mut ws_ref).fval)
        });
        group.finish();
    }
}

criterion_group!(benches, abort_stages, valid_particles);
criterion_main!(benches);
