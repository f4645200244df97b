//! The synthesis run (docs/model.md §5.8): one MOPSO swarm per structure on the built-in `hrc` task,
//! advanced in rounds so that every structure has done the same number of iterations when the
//! run stops (time limit, interrupt). A round evaluates the positions of every swarm as one batch
//! of several models ([`BatchEvaluator::evaluate_parts`]), each particle's cost predicted by the
//! `eval_us` of the particle at its index in the swarm's previous batch (a particle moves by at
//! most 5 % of each range per iteration), so that the expensive particles start first and the
//! round's tail is short; then each swarm takes its own records in the order of its positions,
//! swarm after swarm as before. The records do not depend on the batch (docs/model.md §5.6), so
//! the run is the one that evaluates swarm after swarm, bit for bit.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use prfit_client::prfit_schema::RecordLayout;
use prfit_client::{BatchEvaluator, EvaluatorError};
use prfit_core::evaluation::batch::BatchPart;
use prfit_core::evaluation::{Evaluation, Model, ModelError};
use prfit_core::math::{Fnv1a64, SplitMix64};
use prfit_core::robot::LegChain;
use prfit_core::robot::catalog::Catalog;
use prfit_core::task::{Direction, Task};

use crate::checkpoint::{Checkpoint, CheckpointError, RunState, StructureState};
use crate::data::{
    ConstraintMeta, ObjectiveMeta, ParameterMeta, Particle, StructureRun, SynthResult, SynthSettings,
};
use crate::mopso::{Mopso, MopsoError, MopsoSettings};

/// Structures of the default run: two coupling variants per leg chain, sized so that the
/// default run finishes within 10 minutes on two cores (docs/interfaces.md §5).
pub const DEFAULT_STRUCTURES: [&str; 10] = [
    "6-RUS:G6P4",
    "6-RUS:G8P4",
    "6-RRRS:G6P4",
    "6-RRRS:G8P4",
    "6-RURU:G3P3",
    "6-RURU:G5P5",
    "6-RUUR:G8P2",
    "6-RUUR:G6P2",
    "6-RRUU:G3P3",
    "6-RRUU:G8P4",
];
/// Swarm size of the default run.
pub const DEFAULT_PARTICLES: usize = 80;
/// Iterations of the default run.
pub const DEFAULT_ITERATIONS: u32 = 80;
/// Wall-time limit of the default run (s): it ends within 10 minutes even on a slow machine.
pub const DEFAULT_TIME_LIMIT_S: f64 = 540.0;
/// Swarm size with `--full` (the paper's scale, docs/model.md §5.8).
pub const FULL_PARTICLES: usize = 100;
/// Iterations with `--full`.
pub const FULL_ITERATIONS: u32 = 50;

/// Why a run could not be carried out.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A structure name or leg chain is unknown or inadmissible.
    #[error("structure {name}: {source}")]
    Model {
        /// The name given.
        name: String,
        /// Why it cannot be compiled.
        source: ModelError,
    },
    /// A `--structures` entry is neither a structure nor a leg chain.
    #[error("{0}")]
    Structures(String),
    /// An objective name is unknown or not reported by the task.
    #[error("unknown objective {name:?} (available: {available})")]
    Objective {
        /// The name given.
        name: String,
        /// The reported objectives.
        available: String,
    },
    /// Invalid settings (no structures, zero particles, ...).
    #[error("{0}")]
    Settings(String),
    /// The evaluator failed.
    #[error(transparent)]
    Evaluator(#[from] EvaluatorError),
    /// The optimizer rejected its input.
    #[error("MOPSO: {0}")]
    Mopso(#[from] MopsoError),
    /// The checkpoint could not be read or written.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// The checkpoint belongs to a run with other settings.
    #[error(
        "{dir} holds the checkpoint of a run with other settings ({detail}); rerun with those settings \
         to resume it, or remove the folder to start afresh"
    )]
    CheckpointMismatch {
        /// The checkpoint folder.
        dir: String,
        /// Which setting differs.
        detail: String,
    },
    /// A result record is malformed (a server of another version).
    #[error("malformed result record of {0}")]
    Record(String),
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Every swarm did all its iterations.
    Completed,
    /// `--time-limit` ended the run after the iteration in progress.
    TimeLimit,
    /// The stop flag (SIGINT) ended the run after the iteration in progress; the checkpoint
    /// allows resuming it.
    Interrupted,
}

/// Progress callbacks of [`run`] (the CLI draws progress bars with them).
pub trait Observer {
    /// The run starts (or resumes) with these structures; `result` holds resumed particles.
    fn begin(&mut self, _result: &SynthResult) {}
    /// Structure `k` completed iteration `run.iterations` (0 = the initial swarm).
    fn iteration(&mut self, _k: usize, _run: &StructureRun) {}
}

/// An observer that ignores everything.
#[derive(Debug, Default)]
pub struct Silent;

impl Observer for Silent {}

/// Resolves `--structures` (comma-separated short or catalog names, or leg chains meaning all
/// their admitted coupling variants), `--full` (every admitted catalog variant) or the default
/// list. Names are returned in canonical short form where unique, else as catalog names.
pub fn resolve_structures(list: Option<&str>, full: bool) -> Result<Vec<String>, RunError> {
    let catalog = Catalog::builtin();
    // Every admitted variant that compiles (the numeric rank check drops some, docs/model.md §1.6).
    let chain_variants = |chain: LegChain| -> Vec<String> {
        catalog
            .admitted(chain)
            .map(|e| {
                let short = e.structure.short_name();
                match catalog.resolve(&short) {
                    Ok(first) if first.name == e.name => short,
                    _ => e.name.clone(),
                }
            })
            .filter(|name| Model::compile(name, Task::hrc(), "hrc").is_ok())
            .collect()
    };
    let mut names: Vec<String> = Vec::new();
    match list {
        Some(list) => {
            for item in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
                if let Ok(chain) = item.parse::<LegChain>() {
                    names.extend(chain_variants(chain));
                } else {
                    let (entry, structure) = catalog.resolve_structure(item).map_err(|e| {
                        RunError::Model { name: item.to_owned(), source: ModelError::Structure(e) }
                    })?;
                    let short = structure.short_name();
                    let same = catalog.resolve(&short).is_ok_and(|first| first.name == entry.name);
                    names.push(if same { short } else { entry.name.clone() });
                }
            }
            if names.is_empty() {
                return Err(RunError::Structures(format!("no structures in {list:?}")));
            }
        }
        None if full => names.extend(LegChain::ALL.into_iter().flat_map(chain_variants)),
        None => names.extend(DEFAULT_STRUCTURES.iter().map(|s| s.to_string())),
    }
    let mut unique = Vec::with_capacity(names.len());
    for n in names {
        if !unique.contains(&n) {
            unique.push(n);
        }
    }
    Ok(unique)
}

/// A structure of the run: its compiled model, its swarm and what it evaluated.
struct Member {
    model: Model,
    swarm: Mopso,
    run: StructureRun,
    /// Records of the swarm's last batch (`n × width`).
    records: Vec<f64>,
    /// Predicted cost of each position of the next batch: the `eval_us` of the last batch's
    /// particle at the same index (empty before the first batch).
    cost: Vec<f64>,
}

/// Runs (or resumes, if `checkpoint` holds a run with the same settings) the synthesis. The
/// stop flag and the time limit end it after the iteration in progress.
pub fn run(
    settings: &SynthSettings,
    evaluator: &mut dyn BatchEvaluator,
    checkpoint: &Checkpoint,
    stop: &AtomicBool,
    observer: &mut dyn Observer,
) -> Result<(SynthResult, Outcome), RunError> {
    let started = Instant::now();
    if settings.structures.is_empty() {
        return Err(RunError::Settings("no structures to optimize".to_owned()));
    }
    if settings.particles == 0 {
        return Err(RunError::Settings("--particles must be at least 1".to_owned()));
    }
    let mut members =
        settings.structures.iter().map(|name| member(settings, name)).collect::<Result<Vec<_>, _>>()?;

    let mut previous_wall = 0.0;
    if checkpoint.exists() {
        let (state, structures) = checkpoint.load()?;
        if let Some(detail) = settings_difference(&state.settings, settings) {
            return Err(RunError::CheckpointMismatch { dir: checkpoint.dir().display().to_string(), detail });
        }
        previous_wall = state.wall_s;
        for (k, (m, resumed)) in members.iter_mut().zip(structures).enumerate() {
            if let Some(r) = resumed {
                m.run.iterations = r.state.swarm.iteration().saturating_sub(1);
                m.run.wall_s = r.state.wall_s;
                m.swarm = r.state.swarm;
                checkpoint.rewrite_log(k, &r.particles)?;
                m.run.particles = r.particles;
                m.run.update_pareto();
            }
        }
    } else {
        checkpoint.start(&RunState::new(settings))?;
    }

    let mut result = collect(settings, &members, previous_wall, false);
    observer.begin(&result);
    let mut outcome = Outcome::Completed;
    'rounds: for round in 0..=settings.iterations {
        let batch = evaluate_round(evaluator, &mut members, round)?;
        for (k, m) in members.iter_mut().enumerate() {
            if m.swarm.iteration() > round {
                continue;
            }
            let t0 = Instant::now();
            let new = particles(&m.model, m.swarm.positions(), &m.records, round)?;
            let fitness: Vec<f64> = new.iter().flat_map(|p| fitness(p, &m.run.selected)).collect();
            m.swarm.tell(&fitness)?;
            m.cost.clear();
            m.cost.extend(m.records.chunks_exact(m.model.record().width()).map(|r| r[RecordLayout::EVAL_US]));
            let share = batch.share(m.cost.iter().sum());
            m.run.wall_s += share + t0.elapsed().as_secs_f64();
            m.run.iterations = round;
            let state = StructureState {
                swarm: m.swarm.clone(),
                particle_count: m.run.particles.len() + new.len(),
                wall_s: m.run.wall_s,
            };
            checkpoint.save_structure(k, &new, &state)?;
            let from = m.run.particles.len();
            m.run.particles.extend(new);
            m.run.extend_pareto(from);
            observer.iteration(k, &m.run);
        }
        let elapsed = started.elapsed().as_secs_f64();
        if round < settings.iterations {
            if stop.load(Ordering::Relaxed) {
                outcome = Outcome::Interrupted;
                break 'rounds;
            }
            if settings.time_limit_s.is_some_and(|limit| elapsed >= limit) {
                outcome = Outcome::TimeLimit;
                break 'rounds;
            }
        }
    }
    let wall = previous_wall + started.elapsed().as_secs_f64();
    if outcome == Outcome::Interrupted {
        checkpoint.save_run(&RunState { wall_s: wall, ..RunState::new(settings) })?;
    }
    result = collect(settings, &members, wall, outcome == Outcome::TimeLimit);
    Ok((result, outcome))
}

/// The wall time of a round's batch and the CPU time its particles took.
struct RoundBatch {
    /// Wall time of the batch (s).
    wall_s: f64,
    /// Sum of the `eval_us` of every particle of the batch.
    eval_us: f64,
}

impl RoundBatch {
    /// The part of the batch's wall time (s) charged to a structure whose particles took
    /// `eval_us` in all: its share of the CPU time.
    fn share(&self, eval_us: f64) -> f64 {
        if self.eval_us > 0.0 { self.wall_s * eval_us / self.eval_us } else { 0.0 }
    }
}

/// Evaluates the positions of every swarm of `members` that has not done `round` yet into its
/// `records`, as one batch of several models with the predicted costs.
fn evaluate_round(
    evaluator: &mut dyn BatchEvaluator,
    members: &mut [Member],
    round: u32,
) -> Result<RoundBatch, RunError> {
    let t0 = Instant::now();
    let mut parts: Vec<BatchPart<'_>> = members
        .iter_mut()
        .filter(|m| m.swarm.iteration() <= round)
        .map(|m| {
            let n = m.swarm.n_particles();
            m.records.clear();
            m.records.resize(n * m.model.record().width(), f64::NAN);
            BatchPart { cost: &m.cost, ..BatchPart::new(&m.model, m.swarm.positions(), &mut m.records) }
        })
        .collect();
    evaluator.evaluate_parts(&mut parts)?;
    let wall_s = t0.elapsed().as_secs_f64();
    let eval_us = parts
        .iter()
        .flat_map(|p| p.out.chunks_exact(p.model.record().width()).map(|r| r[RecordLayout::EVAL_US]))
        .sum();
    Ok(RoundBatch { wall_s, eval_us })
}

/// Compiles `name` for the `hrc` task and sets up its swarm, seeded by the run seed and the
/// structure name (docs/model.md §5.8).
fn member(settings: &SynthSettings, name: &str) -> Result<Member, RunError> {
    let model = Model::compile(name, Task::hrc(), "hrc")
        .map_err(|source| RunError::Model { name: name.to_owned(), source })?;
    let run = structure_run(&model, name, &settings.objectives)?;
    let (lower, upper): (Vec<f64>, Vec<f64>) = run.parameters.iter().map(|p| (p.lower, p.upper)).unzip();
    let seed = SplitMix64::derive(settings.seed, &[Fnv1a64::hash(name.as_bytes())]).state();
    let mopso = MopsoSettings {
        particles: settings.particles,
        iterations: settings.iterations,
        ..MopsoSettings::default()
    };
    let swarm = Mopso::new(mopso, &lower, &upper, run.selected.len(), seed)?;
    Ok(Member { model, swarm, run, records: Vec::new(), cost: Vec::new() })
}

/// The metadata of `model` as a run with no particles yet.
pub(crate) fn structure_run(
    model: &Model,
    name: &str,
    objectives: &[String],
) -> Result<StructureRun, RunError> {
    let record = model.record();
    let objective_meta: Vec<ObjectiveMeta> = record
        .objectives
        .iter()
        .map(|o| ObjectiveMeta {
            name: o.name().to_owned(),
            unit: o.unit().to_owned(),
            maximize: o.direction() == Direction::Max,
        })
        .collect();
    let available = || objective_meta.iter().map(|o| o.name.as_str()).collect::<Vec<_>>().join(", ");
    let selected = objectives
        .iter()
        .map(|name| {
            objective_meta
                .iter()
                .position(|o| &o.name == name)
                .ok_or_else(|| RunError::Objective { name: name.clone(), available: available() })
        })
        .collect::<Result<Vec<_>, _>>()?;
    if selected.is_empty() {
        return Err(RunError::Settings("no objectives selected".to_owned()));
    }
    Ok(StructureRun {
        name: name.to_owned(),
        catalog_name: model.catalog_entry().name.clone(),
        chain: format!("6-{}", model.structure().chain.short_name()),
        parameters: model
            .layout()
            .parameters()
            .iter()
            .map(|p| ParameterMeta {
                name: p.name.to_owned(),
                lower: p.lower,
                upper: p.upper,
                unit: p.unit.to_owned(),
            })
            .collect(),
        objectives: objective_meta,
        selected,
        constraints: record
            .constraints
            .iter()
            .map(|c| ConstraintMeta {
                name: c.constraint.name().to_owned(),
                hard: c.hard,
                limit: c.limit.filter(|v| v.is_finite()),
                unit: c.unit.to_owned(),
            })
            .collect(),
        particles: Vec::new(),
        pareto: Vec::new(),
        iterations: 0,
        wall_s: 0.0,
    })
}

/// The task's objective list (the default of `--objectives`).
pub fn task_objectives() -> Vec<String> {
    Task::hrc().objectives().list.iter().map(|o| o.name().to_owned()).collect()
}

/// Decodes the records of one batch into particles of `iteration`.
pub(crate) fn particles(
    model: &Model,
    x: &[f64],
    records: &[f64],
    iteration: u32,
) -> Result<Vec<Particle>, RunError> {
    let (d, w) = (model.dimension(), model.record().width());
    let (n_obj, n_con) = (model.record().n_objectives(), model.record().n_constraints());
    let malformed = || RunError::Record(model.structure().short_name());
    if records.len() != x.len() / d.max(1) * w {
        return Err(malformed());
    }
    x.chunks_exact(d)
        .zip(records.chunks_exact(w))
        .map(|(p, r)| {
            let (e, _eval_us): (Evaluation, f64) =
                Evaluation::read_record(model.record(), r).ok_or_else(malformed)?;
            Ok(Particle {
                iteration,
                params: p.to_vec(),
                fval: e.fval,
                stage: e.stage,
                assembly_mode: e.assembly_mode,
                elbow_signs: e.elbow_signs,
                norm: e.objectives[..n_obj].to_vec(),
                phys: e.physical[..n_obj].to_vec(),
                constraints: e.constraints[..n_con].to_vec(),
                link_section: e.link_section,
            })
        })
        .collect()
}

/// The MOPSO fitness of a particle: its selected normalized objectives, which for invalid
/// particles all equal the penalty (docs/model.md §5.7), so that the swarm is pulled towards validity
/// by the hierarchical constraints exactly as the scalar fitness is.
fn fitness<'a>(p: &'a Particle, selected: &'a [usize]) -> impl Iterator<Item = f64> + 'a {
    selected.iter().map(move |&k| {
        let v = p.norm[k];
        if v.is_finite() {
            v
        } else if p.fval.is_finite() {
            p.fval
        } else {
            f64::MAX
        }
    })
}

/// The result of the members so far.
fn collect(settings: &SynthSettings, members: &[Member], wall_s: f64, time_limited: bool) -> SynthResult {
    let mut result = SynthResult {
        settings: settings.clone(),
        structures: members.iter().map(|m| m.run.clone()).collect(),
        combined_pareto: Vec::new(),
        wall_s,
        time_limited,
    };
    result.update_pareto();
    result
}

/// The first setting in which a checkpoint's run differs from `now` (the time limit and the
/// evaluator may change between parts).
fn settings_difference(saved: &SynthSettings, now: &SynthSettings) -> Option<String> {
    let differs = |what: &str, a: String, b: String| (a != b).then(|| format!("{what}: {a} vs {b}"));
    differs("structures", saved.structures.join(","), now.structures.join(","))
        .or_else(|| differs("particles", saved.particles.to_string(), now.particles.to_string()))
        .or_else(|| differs("iterations", saved.iterations.to_string(), now.iterations.to_string()))
        .or_else(|| differs("seed", saved.seed.to_string(), now.seed.to_string()))
        .or_else(|| differs("objectives", saved.objectives.join(","), now.objectives.join(",")))
        .or_else(|| differs("task", saved.task.clone(), now.task.clone()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use prfit_client::{Evaluated, InProcess};

    /// The in-process evaluator through the trait's default `evaluate_parts`: one batch per swarm,
    /// its particles in row order.
    struct SwarmBySwarm(InProcess);

    impl BatchEvaluator for SwarmBySwarm {
        fn kind(&self) -> &'static str {
            "in-process"
        }

        fn threads(&self) -> usize {
            self.0.threads()
        }

        fn evaluate(
            &mut self,
            model: &Model,
            x: &[f64],
            out: &mut [f64],
        ) -> Result<Evaluated, EvaluatorError> {
            self.0.evaluate(model, x, out)
        }
    }

    fn settings() -> SynthSettings {
        SynthSettings {
            structures: vec!["6-RUS:G6P4".to_owned(), "6-RRRS:G6P4".to_owned()],
            particles: 8,
            iterations: 3,
            time_limit_s: None,
            seed: 5,
            objectives: task_objectives(),
            task: "hrc".to_owned(),
            evaluator: "in-process".to_owned(),
        }
    }

    /// Everything a run found except wall times, exactly (`Debug` prints every `f64` so that it
    /// parses back to the same bits, NaN included).
    fn found(result: &SynthResult) -> Vec<String> {
        result
            .structures
            .iter()
            .map(|r| format!("{:?} {:?} {}", r.particles, r.pareto, r.iterations))
            .chain([format!("{:?}", result.combined_pareto)])
            .collect()
    }

    fn run_with(evaluator: &mut dyn BatchEvaluator) -> SynthResult {
        let dir = tempfile::tempdir().expect("temporary folder");
        let checkpoint = Checkpoint::new(dir.path());
        let (result, outcome) =
            run(&settings(), evaluator, &checkpoint, &AtomicBool::new(false), &mut Silent).expect("run");
        assert_eq!(outcome, Outcome::Completed);
        result
    }

    #[test]
    fn one_batch_per_round_is_the_run_of_one_batch_per_swarm() {
        let swarm_by_swarm = run_with(&mut SwarmBySwarm(InProcess::with_threads(1).unwrap()));
        let one_batch = run_with(&mut InProcess::with_threads(2).unwrap());
        assert_eq!(found(&one_batch), found(&swarm_by_swarm));
        let settings = settings();
        for r in &one_batch.structures {
            assert_eq!(r.particles.len(), settings.particles * (settings.iterations as usize + 1));
            assert!(r.wall_s > 0.0, "{}: wall time charged", r.name);
        }
    }

    #[test]
    fn a_structure_is_charged_its_share_of_the_batch() {
        let batch = RoundBatch { wall_s: 2.0, eval_us: 4000.0 };
        assert_eq!(batch.share(1000.0), 0.5);
        assert_eq!(batch.share(4000.0), 2.0);
        assert_eq!(RoundBatch { wall_s: 2.0, eval_us: 0.0 }.share(0.0), 0.0);
    }
}
