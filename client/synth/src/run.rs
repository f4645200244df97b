//! The synthesis run (docs/model.md §5.8): one MOPSO swarm per structure on one task
//! ([`SynthTask`]: the built-in `hrc` task or a task file, docs/model.md §4.4, §4.5), advanced in
//! rounds so that every structure has done the same number of iterations when the run stops
//! (time limit, interrupt). A round evaluates the positions of every swarm as one batch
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
use crate::mopso::{Init, Mopso, MopsoError, MopsoSettings, Violation};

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
/// Samples per particle of `--init feasible` (docs/model.md §5.8): the initial batch has
/// `INIT_OVERSAMPLE × particles` positions and takes the budget of that many rounds.
pub const INIT_OVERSAMPLE: usize = 4;
/// The value of an unreached constraint (G = NaN, docs/model.md §5.4) in a particle's total
/// violation, and the cap of one reached G: violated, as the `unreached` default of the Python
/// adapters (docs/model.md §9.5).
pub const UNREACHED_G: f64 = 1e6;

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
    /// An objective name is not in the task's objective list (docs/model.md §5.8).
    #[error("objective {name:?} is not one of the task's objectives ({available})")]
    Objective {
        /// The name given.
        name: String,
        /// The task's objectives.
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
    /// The checkpoint belongs to a run with other settings ([`checkpoint_difference`]).
    #[error(
        "{dir} holds the checkpoint of a run with other settings ({detail}); rerun with those settings \
         to resume it, or discard it to start afresh"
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

/// The task of a run (`--task FILE|hrc`, docs/interfaces.md §5): every structure is compiled for
/// it, and its objective list is the default of `--objectives`.
#[derive(Clone, Debug)]
pub struct SynthTask {
    task: Task,
    source: String,
    label: String,
}

impl SynthTask {
    /// The built-in HRC task (`--task hrc`, docs/model.md §4.4).
    pub fn hrc() -> Self {
        SynthTask::new(Task::hrc(), "hrc".to_owned(), "hrc".to_owned())
    }

    /// `task` with its canonical source — `hrc` for the built-in task, else the task file's text
    /// (what `load_model` of `prfit-server` takes and the model id hashes, docs/model.md §9.3) —
    /// and the label it was given by (`hrc` or the file's path).
    pub fn new(task: Task, source: String, label: String) -> Self {
        SynthTask { task, source, label }
    }

    /// The task of a canonical `source` (as [`SynthTask::source`] gives it: `hrc`, or the text
    /// of a task file, docs/model.md §4.5) under `label`; the parse error otherwise.
    pub fn from_source(source: String, label: String) -> Result<Self, String> {
        if source == "hrc" {
            return Ok(SynthTask { label, ..SynthTask::hrc() });
        }
        let task = prfit_core::input::parse_task_file(&source).map_err(|e| e.to_string())?;
        Ok(SynthTask::new(task, source, label))
    }

    /// Its canonical source.
    pub fn source(&self) -> &str {
        &self.source
    }

    /// Its label (`hrc` or the task file's path).
    pub fn label(&self) -> &str {
        &self.label
    }

    /// Its identity, [`SynthSettings::task_id`]: FNV-1a-64 of the source as 16 lower-case hex
    /// digits (the hash the model id of docs/model.md §9.3 applies to structure name and source).
    /// Files of equal text have equal ids wherever they are.
    pub fn id(&self) -> String {
        format!("{:016x}", Fnv1a64::hash(self.source.as_bytes()))
    }

    /// The task's objective list (the default of `--objectives`, docs/model.md §5.8).
    pub fn objectives(&self) -> Vec<String> {
        self.task.objectives().list.iter().map(|o| o.name().to_owned()).collect()
    }

    /// Compiles structure `name` for the task.
    pub fn compile(&self, name: &str) -> Result<Model, ModelError> {
        Model::compile(name, self.task.clone(), &self.source)
    }
}

/// Resolves `--structures` (comma-separated short or catalog names, or leg chains meaning all
/// their admitted coupling variants), `--full` (every admitted catalog variant) or the default
/// list. Names are returned in canonical short form where unique, else as catalog names.
pub fn resolve_structures(list: Option<&str>, full: bool, task: &SynthTask) -> Result<Vec<String>, RunError> {
    let catalog = Catalog::builtin();
    // Every admitted variant that compiles for the task (the numeric rank check drops some,
    // docs/model.md §1.6).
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
            .filter(|name| task.compile(name).is_ok())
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

/// A run ready to start: its settings checked and every structure compiled for its task with its
/// swarm set up, so that every input error shows before an evaluator is attached or started.
pub struct Prepared {
    settings: SynthSettings,
    members: Vec<Member>,
}

impl Prepared {
    /// The compiled models, in [`SynthSettings::structures`] order.
    pub fn models(&self) -> impl Iterator<Item = &Model> {
        self.members.iter().map(|m| &m.model)
    }
}

/// Checks `settings` and compiles every structure for `task` ([`SynthSettings::task_id`] must be
/// `task`'s): no structures, no particles, an unknown or inadmissible structure, and an objective
/// outside the task's list or given twice are errors.
pub fn prepare(settings: &SynthSettings, task: &SynthTask) -> Result<Prepared, RunError> {
    if settings.structures.is_empty() {
        return Err(RunError::Settings("no structures to optimize".to_owned()));
    }
    if settings.particles == 0 {
        return Err(RunError::Settings("--particles must be at least 1".to_owned()));
    }
    if settings.task_id != task.id() {
        let detail = format!("task id {} of the settings is not that of {}", settings.task_id, task.label());
        return Err(RunError::Settings(detail));
    }
    let members =
        settings.structures.iter().map(|name| member(settings, task, name)).collect::<Result<Vec<_>, _>>()?;
    Ok(Prepared { settings: settings.clone(), members })
}

/// The first setting in which the run in `checkpoint` differs from `settings` (as
/// [`RunError::CheckpointMismatch`] reports it); `None` if there is no checkpoint or it can be
/// resumed with `settings`. Reads `run.json` only.
pub fn checkpoint_difference(
    settings: &SynthSettings,
    checkpoint: &Checkpoint,
) -> Result<Option<String>, RunError> {
    if !checkpoint.exists() {
        return Ok(None);
    }
    Ok(settings_difference(&checkpoint.load_run()?.settings, settings))
}

/// Runs (or resumes, if `checkpoint` holds a run with the same settings) the prepared synthesis.
/// The stop flag and the time limit end it after the iteration in progress.
pub fn run(
    prepared: Prepared,
    evaluator: &mut dyn BatchEvaluator,
    checkpoint: &Checkpoint,
    stop: &AtomicBool,
    observer: &mut dyn Observer,
) -> Result<(SynthResult, Outcome), RunError> {
    let started = Instant::now();
    let Prepared { settings, mut members } = prepared;
    let settings = &settings;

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
                m.run.eval_cpu_s = r.state.eval_cpu_s;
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
    let moves = moves(settings);
    'rounds: for round in 0..=moves {
        let batch = evaluate_round(evaluator, &mut members, round)?;
        for (k, m) in members.iter_mut().enumerate() {
            if m.swarm.iteration() > round {
                continue;
            }
            let t0 = Instant::now();
            let new = particles(&m.model, m.swarm.positions(), &m.records, round)?;
            let fitness: Vec<f64> = new.iter().flat_map(|p| fitness(p, &m.run.selected)).collect();
            let violations: Vec<Violation> = new.iter().map(|p| violation(p, &m.run.constraints)).collect();
            m.swarm.tell_constrained(&fitness, &violations)?;
            m.cost.clear();
            // An oversampled initial batch has more rows than the swarm: no prediction then.
            if new.len() == m.swarm.batch_len() {
                m.cost.extend(
                    m.records.chunks_exact(m.model.record().width()).map(|r| r[RecordLayout::EVAL_US]),
                );
            }
            let eval_us: f64 =
                m.records.chunks_exact(m.model.record().width()).map(|r| r[RecordLayout::EVAL_US]).sum();
            m.run.wall_s += batch.share(eval_us) + t0.elapsed().as_secs_f64();
            m.run.eval_cpu_s += eval_us * 1e-6;
            m.run.iterations = round;
            let state = StructureState {
                swarm: m.swarm.clone(),
                particle_count: m.run.particles.len() + new.len(),
                wall_s: m.run.wall_s,
                eval_cpu_s: m.run.eval_cpu_s,
            };
            checkpoint.save_structure(k, &new, &state)?;
            let from = m.run.particles.len();
            m.run.particles.extend(new);
            m.run.extend_pareto(from);
            observer.iteration(k, &m.run);
        }
        let elapsed = started.elapsed().as_secs_f64();
        if round < moves {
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
            let n = m.swarm.batch_len();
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

/// Samples per particle of the initial batch: 1 for `--init uniform`, [`INIT_OVERSAMPLE`] for
/// `--init feasible` (at most the whole budget, `iterations + 1`).
fn oversample(settings: &SynthSettings) -> usize {
    match settings.init {
        Init::Uniform => 1,
        Init::Feasible => INIT_OVERSAMPLE.min(settings.iterations as usize + 1),
    }
}

/// Moves of every swarm after its initial batch: `--iterations` less the extra rounds of
/// evaluations an oversampled initial batch took, so that every structure evaluates
/// `particles × (iterations + 1)` positions whatever `--init` (docs/model.md §5.8).
pub fn moves(settings: &SynthSettings) -> u32 {
    // `oversample ≤ iterations + 1`, so the difference is in 0..=iterations.
    settings.iterations - (oversample(settings) as u32 - 1)
}

/// Compiles `name` for `task` and sets up its swarm, seeded by the run seed and the structure
/// name (docs/model.md §5.8).
fn member(settings: &SynthSettings, task: &SynthTask, name: &str) -> Result<Member, RunError> {
    let model = task.compile(name).map_err(|source| RunError::Model { name: name.to_owned(), source })?;
    let run = structure_run(&model, name, &settings.objectives)?;
    let (lower, upper): (Vec<f64>, Vec<f64>) = run.parameters.iter().map(|p| (p.lower, p.upper)).unzip();
    let seed = SplitMix64::derive(settings.seed, &[Fnv1a64::hash(name.as_bytes())]).state();
    let mopso = MopsoSettings {
        particles: settings.particles,
        iterations: moves(settings),
        init: settings.init,
        oversample: oversample(settings),
        dominance: settings.dominance,
        guidance: settings.guidance,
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
    // The task's list is offered; the record also reports f1..f6 outside it (docs/model.md §5.3).
    let offered: Vec<&str> = model.task().objectives().list.iter().map(|o| o.name()).collect();
    let mut selected = Vec::with_capacity(objectives.len());
    for name in objectives {
        let k = objective_meta
            .iter()
            .position(|o| &o.name == name)
            .filter(|_| offered.contains(&name.as_str()))
            .ok_or_else(|| RunError::Objective { name: name.clone(), available: offered.join(", ") })?;
        if selected.contains(&k) {
            return Err(RunError::Settings(format!("objective {name:?} is listed twice")));
        }
        selected.push(k);
    }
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
        eval_cpu_s: 0.0,
    })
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

/// The constrained-domination key of a particle (docs/model.md §5.8): total violation 0 if it is
/// valid, else the sum over the hard constraints (the hierarchy value among them, so the sum is
/// positive) of `max(0, G)`, each term capped at [`UNREACHED_G`] and an unreached G counting
/// [`UNREACHED_G`]; the penalty is `fval` (`f64::MAX` if not finite).
fn violation(p: &Particle, constraints: &[ConstraintMeta]) -> Violation {
    let penalty = if p.fval.is_finite() { p.fval.max(0.0) } else { f64::MAX };
    if p.is_valid() {
        return Violation { total: 0.0, penalty };
    }
    let term = |g: f64| if g.is_nan() { UNREACHED_G } else { g.clamp(0.0, UNREACHED_G) };
    let total: f64 =
        constraints.iter().zip(&p.constraints).filter(|(c, _)| c.hard).map(|(_, &g)| term(g)).sum();
    Violation { total: total.max(f64::MIN_POSITIVE), penalty }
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
/// evaluator may change between parts; the task is compared by its identity, so a task file may
/// move but not change); also what `prfit synth merge` compares between shards
/// ([`crate::shard::merge`]).
pub(crate) fn settings_difference(saved: &SynthSettings, now: &SynthSettings) -> Option<String> {
    let differs = |what: &str, a: String, b: String| (a != b).then(|| format!("{what}: {a} vs {b}"));
    differs("structures", saved.structures.join(","), now.structures.join(","))
        .or_else(|| differs("particles", saved.particles.to_string(), now.particles.to_string()))
        .or_else(|| differs("iterations", saved.iterations.to_string(), now.iterations.to_string()))
        .or_else(|| differs("seed", saved.seed.to_string(), now.seed.to_string()))
        .or_else(|| differs("objectives", saved.objectives.join(","), now.objectives.join(",")))
        .or_else(|| {
            (saved.task_id != now.task_id).then(|| {
                format!("task: {} (id {}) vs {} (id {})", saved.task, saved.task_id, now.task, now.task_id)
            })
        })
        .or_else(|| differs("init", saved.init.to_string(), now.init.to_string()))
        .or_else(|| differs("dominance", saved.dominance.to_string(), now.dominance.to_string()))
        .or_else(|| differs("guidance", saved.guidance.to_string(), now.guidance.to_string()))
        .or_else(|| differs("shard", shard_label(saved), shard_label(now)))
}

/// `K/N` of a shard's settings, `none` for a whole run.
fn shard_label(settings: &SynthSettings) -> String {
    settings.shard.as_ref().map_or_else(|| "none".to_owned(), |s| format!("{}/{}", s.index, s.count))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mopso::{Dominance, Guidance};
    use prfit_client::{Evaluated, InProcess};
    use prfit_core::evaluation::Stage;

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
            objectives: SynthTask::hrc().objectives(),
            task: "hrc".to_owned(),
            task_id: SynthTask::hrc().id(),
            evaluator: "in-process".to_owned(),
            init: Init::Uniform,
            dominance: Dominance::Penalty,
            guidance: Guidance::Reference,
            shard: None,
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

    fn run_with(settings: &SynthSettings, evaluator: &mut dyn BatchEvaluator) -> SynthResult {
        let dir = tempfile::tempdir().expect("temporary folder");
        let checkpoint = Checkpoint::new(dir.path());
        let prepared = prepare(settings, &SynthTask::hrc()).expect("prepare");
        let (result, outcome) =
            run(prepared, evaluator, &checkpoint, &AtomicBool::new(false), &mut Silent).expect("run");
        assert_eq!(outcome, Outcome::Completed);
        result
    }

    #[test]
    fn one_batch_per_round_is_the_run_of_one_batch_per_swarm() {
        let swarm_by_swarm = run_with(&settings(), &mut SwarmBySwarm(InProcess::with_threads(1).unwrap()));
        let one_batch = run_with(&settings(), &mut InProcess::with_threads(2).unwrap());
        assert_eq!(found(&one_batch), found(&swarm_by_swarm));
        let settings = settings();
        for r in &one_batch.structures {
            assert_eq!(r.particles.len(), settings.particles * (settings.iterations as usize + 1));
            assert!(r.wall_s > 0.0, "{}: wall time charged", r.name);
            assert!(r.eval_cpu_s > 0.0, "{}: evaluation CPU time summed", r.name);
        }
    }

    /// `HRC_TASK_TOML` optimizing f1 and f3 only.
    fn two_objective_task() -> SynthTask {
        let text = prfit_core::task::hrc::HRC_TASK_TOML
            .replace(r#"list = ["f1", "f2", "f3", "f4", "f5", "f6"]"#, r#"list = ["f1", "f3"]"#);
        let task = prfit_core::input::parse_task_file(&text).expect("task file");
        SynthTask::new(task, text, "two.toml".to_owned())
    }

    #[test]
    fn the_task_offers_its_objectives_and_compiles_the_models() {
        let task = two_objective_task();
        assert_eq!(task.objectives(), ["f1", "f3"]);
        assert_ne!(task.id(), SynthTask::hrc().id());
        assert_eq!(SynthTask::hrc().id(), format!("{:016x}", Fnv1a64::hash(b"hrc")));
        let settings = SynthSettings {
            objectives: task.objectives(),
            task: task.label().to_owned(),
            task_id: task.id(),
            ..settings()
        };
        let prepared = prepare(&settings, &task).expect("prepare");
        for (model, name) in prepared.models().zip(&settings.structures) {
            let id =
                prfit_core::evaluation::Model::compile(name, task.task.clone(), task.source()).unwrap().id();
            assert_eq!(model.id(), id, "{name} is compiled for the task file");
        }
        let with = |objectives: &[&str]| SynthSettings {
            objectives: objectives.iter().map(|s| s.to_string()).collect(),
            ..settings.clone()
        };
        // f2 is reported in the record but not in the task's list.
        let e = prepare(&with(&["f1", "f2"]), &task).err().expect("f2 refused");
        assert!(
            matches!(&e, RunError::Objective { name, available } if name == "f2" && available == "f1, f3"),
            "{e}"
        );
        let e = prepare(&with(&["f3", "f3"]), &task).err().expect("twice refused");
        assert!(e.to_string().contains("twice"), "{e}");
        // The settings must name the task they are prepared with.
        let e = prepare(&settings, &SynthTask::hrc()).err().expect("other task refused");
        assert!(matches!(e, RunError::Settings(_)), "{e}");
    }

    #[test]
    fn a_checkpoint_is_resumed_only_with_the_same_task() {
        let task = two_objective_task();
        let saved = SynthSettings { task: task.label().to_owned(), task_id: task.id(), ..settings() };
        // The same file elsewhere: the same task.
        let moved = SynthSettings { task: "elsewhere/two.toml".to_owned(), ..saved.clone() };
        assert_eq!(settings_difference(&saved, &moved), None);
        let detail = settings_difference(&saved, &settings()).expect("another task");
        assert_eq!(
            detail,
            format!("task: two.toml (id {}) vs hrc (id {})", task.id(), SynthTask::hrc().id())
        );

        let dir = tempfile::tempdir().expect("temporary folder");
        let checkpoint = Checkpoint::new(dir.path());
        assert_eq!(checkpoint_difference(&saved, &checkpoint).unwrap(), None, "no checkpoint");
        checkpoint.start(&RunState::new(&saved)).unwrap();
        assert_eq!(checkpoint_difference(&moved, &checkpoint).unwrap(), None);
        assert_eq!(checkpoint_difference(&settings(), &checkpoint).unwrap(), Some(detail));
    }

    #[test]
    fn feasible_init_spends_the_same_budget_and_repeats_bit_for_bit() {
        let s = SynthSettings {
            init: Init::Feasible,
            dominance: Dominance::Constrained,
            iterations: 5,
            ..settings()
        };
        let a = run_with(&s, &mut InProcess::with_threads(2).unwrap());
        let b = run_with(&s, &mut SwarmBySwarm(InProcess::with_threads(1).unwrap()));
        assert_eq!(found(&a), found(&b), "same seed, same result");
        assert_eq!(moves(&s), 5 - (INIT_OVERSAMPLE as u32 - 1));
        for r in &a.structures {
            assert_eq!(r.particles.len(), s.particles * (s.iterations as usize + 1), "{}: budget", r.name);
            let initial = r.particles.iter().filter(|p| p.iteration == 0).count();
            assert_eq!(initial, INIT_OVERSAMPLE * s.particles, "{}: the whole sample is recorded", r.name);
            assert_eq!(r.iterations, moves(&s));
        }
        let other =
            run_with(&SynthSettings { seed: 6, ..s.clone() }, &mut InProcess::with_threads(2).unwrap());
        assert_ne!(found(&a), found(&other));
        // A budget smaller than the oversampling is all sample.
        let tiny = SynthSettings { iterations: 1, ..s };
        assert_eq!(moves(&tiny), 0);
        let r = run_with(&tiny, &mut InProcess::with_threads(2).unwrap());
        assert!(r.structures.iter().all(|r| r.particles.len() == 2 * tiny.particles && r.iterations == 0));
    }

    #[test]
    fn the_violation_sums_hard_constraints_and_counts_unreached_ones() {
        let meta =
            |name: &str, hard| ConstraintMeta { name: name.into(), hard, limit: None, unit: "1".into() };
        let constraints = [
            meta("condition", true),
            meta("detection_torque", false),
            meta("joint_range", true),
            meta("hierarchy", true),
        ];
        let particle = |stage: Stage, fval: f64, g: [f64; 4]| Particle {
            iteration: 0,
            params: vec![0.0],
            fval,
            stage,
            assembly_mode: None,
            elbow_signs: None,
            norm: vec![fval],
            phys: vec![f64::NAN],
            constraints: g.to_vec(),
            link_section: [f64::NAN; 2],
        };
        let invalid = Stage::from_code(10).expect("condition stage");
        // Soft constraints do not count, satisfied ones add nothing, NaN counts as violated.
        let p = particle(invalid, 7e6, [2.5, 9.0, f64::NAN, 1.0 + 7e3f64.log10()]);
        let v = violation(&p, &constraints);
        assert_eq!(v.total, 2.5 + UNREACHED_G + 1.0 + 7e3f64.log10());
        assert_eq!(v.penalty, 7e6);
        let q = particle(invalid, 6e6, [0.5, 9.0, -0.2, 1.0 + 6e3f64.log10()]);
        assert!(violation(&q, &constraints).total < v.total);
        // A valid particle is feasible even with a soft violation.
        let valid = particle(Stage::Valid, 420.0, [-0.5, 3.0, -0.1, -1.0]);
        assert_eq!(violation(&valid, &constraints), Violation { total: 0.0, penalty: 420.0 });
    }

    #[test]
    fn a_structure_is_charged_its_share_of_the_batch() {
        let batch = RoundBatch { wall_s: 2.0, eval_us: 4000.0 };
        assert_eq!(batch.share(1000.0), 0.5);
        assert_eq!(batch.share(4000.0), 2.0);
        assert_eq!(RoundBatch { wall_s: 2.0, eval_us: 0.0 }.share(0.0), 0.0);
    }
}
