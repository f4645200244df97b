//! Criterion benches of the fitness pipeline by the stage at which a particle ends (docs/model.md §5.1,
//! §10.3), on the built-in HRC task with `6-RUS:G6P4`, one thread and one reused [`Workspace`]:
//!
//! * `stage/<stage>`: seeded particles near the committed valid ones (`prfit_testkit::valid`; each
//!   parameter moved uniformly by up to [`PERTURBATION`] of its range), classified once by their
//!   stage; each bench cycles through up to [`PER_STAGE`] particles of one stage. Unlike the
//!   uniform particles of the `fitness` bench, many of these are valid or end at the late
//!   reference-point checks (self-collision, installation space);
//! * `design_optimization`: a valid particle under a material-stress limit below the stress of
//!   its default section, so that every mode runs the §7 design search;
//! * printed once in the setup: how many of the particles end at each stage.

use std::collections::BTreeMap;
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use prfit_core::evaluation::{Model, Stage, Workspace, evaluate};
use prfit_core::math::SplitMix64;
use prfit_core::task::hrc::hrc_definition;
use prfit_core::task::{Limit, Task};
use prfit_testkit::valid::VALID;

/// Structure of the benches.
const STRUCTURE: &str = "6-RUS:G6P4";
/// Particles drawn for the classification.
const N_PARTICLES: usize = 600;
/// Largest move of a parameter, relative to its range.
const PERTURBATION: f64 = 0.05;
/// Particles per stage that a bench cycles through.
const PER_STAGE: usize = 8;
/// Material-stress limit of the design bench, below the default section's stress.
const DESIGN_STRESS_LIMIT: f64 = 0.05;

/// The committed valid particles of [`STRUCTURE`].
fn valid_particles() -> &'static [&'static [f64]] {
    VALID.iter().find(|s| s.structure == STRUCTURE).expect("committed valid particles").particles
}

/// A committed valid particle, chosen and moved at random within the layout bounds.
fn near_valid(model: &Model, rng: &mut SplitMix64) -> Vec<f64> {
    let valid = valid_particles();
    let base = valid[(rng.next_u64() % valid.len() as u64) as usize];
    let params = model.layout().parameters();
    params
        .iter()
        .zip(base)
        .map(|(info, &x)| {
            let step = PERTURBATION * (info.upper - info.lower);
            (x + rng.uniform(-step, step)).clamp(info.lower, info.upper)
        })
        .collect()
}

fn bench_stages(c: &mut Criterion) {
    let model = Model::compile(STRUCTURE, Task::hrc(), "hrc").expect("admitted structure");
    let mut ws = Workspace::new(&model);
    let mut rng = SplitMix64::new(7);
    let mut by_stage: BTreeMap<Stage, Vec<Vec<f64>>> = BTreeMap::new();
    for _ in 0..N_PARTICLES {
        let p = near_valid(&model, &mut rng);
        by_stage.entry(evaluate(&model, &p, &mut ws).stage).or_default().push(p);
    }
    for (stage, particles) in &by_stage {
        println!("{STRUCTURE} near valid particles: {:>28} {:>4}", stage.name(), particles.len());
    }
    let mut group = c.benchmark_group("stage");
    for (stage, particles) in &by_stage {
        let particles = &particles[..particles.len().min(PER_STAGE)];
        let mut k = 0;
        group.bench_function(stage.name(), |b| {
            b.iter(|| {
                k = (k + 1) % particles.len();
                black_box(evaluate(&model, black_box(&particles[k]), &mut ws))
            })
        });
    }
    group.finish();
}

fn bench_design_optimization(c: &mut Criterion) {
    let mut def = hrc_definition();
    def.limits.material_stress = Limit::hard(DESIGN_STRESS_LIMIT);
    let task = Task::new(def).expect("consistent task");
    let model = Model::compile(STRUCTURE, task, "hrc, material_stress = 0.05").expect("admitted structure");
    let mut ws = Workspace::new(&model);
    let p = valid_particles()[0];
    let e = evaluate(&model, p, &mut ws);
    assert!(
        matches!(e.stage, Stage::Valid | Stage::DesignYieldStrength | Stage::DesignSelfCollision),
        "the design search decides: {}",
        e.stage
    );
    c.bench_function("design_optimization", |b| {
        b.iter(|| black_box(evaluate(&model, black_box(p), &mut ws)))
    });
}

criterion_group!(benches, bench_stages, bench_design_optimization);
criterion_main!(benches);
