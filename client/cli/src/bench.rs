//! `prfit bench`: round-trip latency and throughput of batch evaluation, through a running
//! `prfit-server` (docs/model.md §9) or in-process (docs/model.md §10.3).
//!
//! For every (structure, batch size) one batch of particles is drawn uniformly in the layout
//! bounds by [`SplitMix64`] from `--seed` (restarted per case, so a smaller batch is a prefix of a
//! larger one and the cases do not depend on each other) and evaluated `--warmup` times
//! unmeasured, then `--repeat` times (or for `--duration` seconds) measured. A round trip is one
//! batch of the [`BatchEvaluator`]: `Client::evaluate_into` against the server (loan, send,
//! wake-up, compute, response, copy out), or `evaluate_batch_in` on the in-process pool. Real
//! structures are compiled here; a server's model is loaded before measuring and checked against
//! the local one. The summary has nearest-rank percentiles of the
//! round-trip times, the throughput `batch / mean round trip`, and the share of the round trips
//! the server spent computing (`compute_ns` of the response headers; 1 in-process).

use std::collections::BTreeMap;
use std::io::{self, Write};
use std::num::NonZeroUsize;
use std::time::{Duration, Instant};

use prfit_client::prfit_schema::control::{ModelStats, StatsReply};
use prfit_client::{BatchEvaluator, ClientError, EvaluatorError, ModelHandle};
use prfit_core::evaluation::Model;
use prfit_core::math::SplitMix64;
use serde::Serialize;

use crate::error::CliError;
use crate::evaluator;
use crate::lists::parse_positive;
use crate::model::{BUILTIN_TASK, ModelArgs};

/// Keys of the `--json` output (shown in `--help`).
const JSON_HELP: &str = "\
JSON output (--json): one object
  mode              \"server\" or \"in-process\"
  service           service name of the server (null in-process)
  threads           evaluation threads: the server's pool, or the in-process pool
  task              --task as given (\"hrc\" or the task file)
  seed              --seed
  results           one object per (structure, batch size), structures outer, in command-line order:
    structure         as given
    dim               parameters per particle
    batch             particles per round trip
    warmup            unmeasured round trips before the measurement
    round_trips       measured round trips
    p50_us, p90_us, p99_us, max_us, mean_us
                      round-trip latency in microseconds (nearest-rank percentiles)
    throughput_per_s  particles per second: batch / mean round trip
    compute_share     server compute time (compute_ns of the responses) / round-trip time,
                      summed over the measured round trips (0..1; exactly 1 in-process)
    wall_s            summed measured round-trip time, seconds
  server_stages     with --stats only: the particles the server finished during the run (including
                    other clients' ones) per final stage, in code order:
    stage, code       stage name and code (docs/model.md §5.2)
    count             particles
    mean_us           mean evaluation time per particle, microseconds
  server_groups     with --stats only: per model that evaluated particles during the run (including
                    other clients' ones), in the order they were last used:
    structure, model_id
                      structure name and model id
    particles         particles evaluated
    mean_us           mean evaluation time per particle, microseconds
    groups            the stage groups the particles reached, in pipeline order (docs/model.md
                      §5.1; none for null:<d>):
      group             parameter_checks, reference_points, trajectory, post or design_search
      count             particles that reached the group
      mean_us           mean time in the group per particle that reached it, microseconds
      share             the group's part of the model's evaluation time (0..1)

Exit status:
  0  success
  1  no server, a server or IPC failure, or output could not be written
  2  usage or input error (bad flag, unknown structure, null:<d> without --server, unreadable
     task file, batch larger than the server accepts)";

/// Structure benchmarked when `--structure` is not given: the transport dummy on a server.
const DEFAULT_SERVER_STRUCTURE: &str = "null:17";
/// Structure benchmarked when `--structure` is not given, in-process.
const DEFAULT_LOCAL_STRUCTURE: &str = "6-RUS:G6P4";

/// Arguments of `prfit bench`.
#[derive(Debug, clap::Args)]
#[command(after_help = JSON_HELP)]
pub struct BenchArgs {
    /// Benchmark a running `prfit-server` over shared memory.
    #[arg(long, conflicts_with_all = ["in_process", "threads"])]
    server: bool,

    /// Evaluate in this process (the default).
    #[arg(long)]
    in_process: bool,

    /// Service name of the server (default: `$PRFIT_SERVICE`, else `prfit`).
    #[arg(long, value_name = "NAME", requires = "server")]
    service: Option<String>,

    /// Structures, comma-separated, e.g. `null:17,6-RUS:G6P4`; `null:<d>` (the transport dummy
    /// of the server) only with `--server` [default: null:17 with --server, else 6-RUS:G6P4].
    #[arg(long, value_name = "LIST", value_delimiter = ',')]
    structure: Vec<String>,

    /// Task of the real structures: `hrc` or a task file (TOML, docs/model.md §4.5).
    #[arg(long, value_name = "FILE|hrc", default_value = BUILTIN_TASK)]
    task: String,

    /// Batch sizes (particles per round trip), comma-separated.
    #[arg(long, value_name = "LIST", value_delimiter = ',', default_value = "64", value_parser = parse_positive)]
    batch: Vec<NonZeroUsize>,

    /// Seed of the particle generator.
    #[arg(long, value_name = "SEED", default_value_t = 1)]
    seed: u64,

    /// Measured round trips per case [default: 1000 for null:<d>, 20 for real structures].
    #[arg(long, value_name = "N", conflicts_with = "duration", value_parser = parse_positive)]
    repeat: Option<NonZeroUsize>,

    /// Measure each case for this many seconds (at least one round trip) instead of `--repeat`.
    #[arg(long, value_name = "SECONDS", value_parser = parse_seconds)]
    duration: Option<Duration>,

    /// Unmeasured round trips per case before measuring [default: 100 for null:<d>, 2 for real
    /// structures].
    #[arg(long, value_name = "N")]
    warmup: Option<usize>,

    /// Worker threads of the in-process evaluation (default: all cores; more than the available
    /// cores are not started).
    #[arg(long, value_name = "N", value_parser = parse_positive)]
    threads: Option<NonZeroUsize>,

    /// Print one JSON object (keys below) instead of the table.
    #[arg(long)]
    json: bool,

    /// After the run, print the server's statistics of the run (control command `stats`):
    /// particles and mean evaluation time per final stage, and per model the mean time per stage
    /// group (parameter checks, reference points, trajectory, post, design search).
    #[arg(long, requires = "server")]
    stats: bool,
}

/// clap value parser of `--duration`: positive finite seconds.
fn parse_seconds(s: &str) -> Result<Duration, String> {
    let secs: f64 = s.trim().parse().map_err(|_| format!("`{s}` is not a number of seconds"))?;
    if !(secs > 0.0) {
        return Err(format!("`{s}` is not a positive number of seconds"));
    }
    Duration::try_from_secs_f64(secs).map_err(|e| format!("`{s}`: {e}"))
}

/// Whether `structure` names the server's transport dummy `null:<d>` (docs/model.md §9.3).
fn is_null(structure: &str) -> bool {
    structure.trim().starts_with("null:")
}

/// When a case stops measuring.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Stop {
    /// After this many round trips.
    Count(usize),
    /// Once this much time has passed (at least one round trip).
    Time(Duration),
}

/// Warm-up count and stop rule of one structure.
fn plan(args: &BenchArgs, structure: &str) -> (usize, Stop) {
    let (warmup, repeat) = if is_null(structure) { (100, 1000) } else { (2, 20) };
    let stop = match (args.duration, args.repeat) {
        (Some(d), _) => Stop::Time(d),
        (None, Some(n)) => Stop::Count(n.get()),
        (None, None) => Stop::Count(repeat),
    };
    (args.warmup.unwrap_or(warmup), stop)
}

/// Summary of the measured round trips of one case.
#[derive(Clone, Debug, PartialEq, Serialize)]
struct Summary {
    round_trips: usize,
    p50_us: f64,
    p90_us: f64,
    p99_us: f64,
    max_us: f64,
    mean_us: f64,
    throughput_per_s: f64,
    compute_share: f64,
    wall_s: f64,
}

/// Nearest-rank percentile `p` (0 < p ≤ 100) of ascending `sorted` samples: the smallest sample
/// with at least `p` % of the samples at or below it. `None` for no samples.
fn percentile(sorted: &[u64], p: f64) -> Option<u64> {
    let n = sorted.len();
    // `as` saturates (NaN → 0); the rank is then clamped to 1..=n.
    let rank = ((p / 100.0 * n as f64).ceil() as usize).clamp(1, n.max(1));
    sorted.get(rank - 1).copied()
}

/// Summarizes round-trip times `latency_ns` (reordered in place) of batches of `batch` particles,
/// with `compute_ns` the summed compute time within them. `None` for no round trips.
fn summarize(latency_ns: &mut [u64], compute_ns: u128, batch: usize) -> Option<Summary> {
    latency_ns.sort_unstable();
    let us = |p: f64| percentile(latency_ns, p).map(|ns| ns as f64 * 1e-3);
    let total_ns: u128 = latency_ns.iter().map(|&ns| u128::from(ns)).sum();
    let n = latency_ns.len();
    let mean_us = total_ns as f64 * 1e-3 / n as f64;
    Some(Summary {
        round_trips: n,
        p50_us: us(50.0)?,
        p90_us: us(90.0)?,
        p99_us: us(99.0)?,
        max_us: us(100.0)?,
        mean_us,
        throughput_per_s: batch as f64 / (mean_us * 1e-6),
        compute_share: if total_ns == 0 { 1.0 } else { compute_ns as f64 / total_ns as f64 },
        wall_s: total_ns as f64 * 1e-9,
    })
}

/// Runs `warmup` unmeasured and then measured calls of `round_trip` (which returns the compute
/// time within the call in ns, `None` = all of it; counted at most as the round trip) and
/// summarizes the measured ones.
fn measure(
    warmup: usize,
    stop: Stop,
    batch: usize,
    mut round_trip: impl FnMut() -> Result<Option<u64>, CliError>,
) -> Result<Summary, CliError> {
    let mut warmup_ns = 0u128;
    for _ in 0..warmup {
        let t = Instant::now();
        round_trip()?;
        warmup_ns += t.elapsed().as_nanos();
    }
    let capacity = match stop {
        Stop::Count(n) => n,
        // Estimated from the warm-up, so the sample buffer rarely grows while measuring.
        Stop::Time(d) if warmup_ns > 0 => {
            let per_call = (warmup_ns / warmup as u128).max(1);
            usize::try_from(d.as_nanos() / per_call * 5 / 4 + 16).unwrap_or(1 << 20).min(1 << 24)
        }
        Stop::Time(_) => 1 << 12,
    };
    let mut latency_ns = Vec::with_capacity(capacity.max(1));
    let mut compute_ns = 0u128;
    let start = Instant::now();
    loop {
        let t = Instant::now();
        let compute = round_trip()?;
        let ns = u64::try_from(t.elapsed().as_nanos()).unwrap_or(u64::MAX);
        latency_ns.push(ns);
        compute_ns += u128::from(compute.unwrap_or(ns).min(ns));
        let done = match stop {
            Stop::Count(n) => latency_ns.len() >= n,
            Stop::Time(d) => start.elapsed() >= d,
        };
        if done {
            break;
        }
    }
    summarize(&mut latency_ns, compute_ns, batch)
        .ok_or_else(|| CliError::System("no round trip was measured".to_owned()))
}

/// One batch of `n` particles drawn uniformly in `bounds` (`[lower, upper]` per parameter),
/// row-major, from a fresh [`SplitMix64`] stream of `seed`.
fn particles(bounds: &[(f64, f64)], n: usize, seed: u64) -> Vec<f64> {
    let mut rng = SplitMix64::new(seed);
    let mut x = Vec::with_capacity(n * bounds.len());
    for _ in 0..n {
        x.extend(bounds.iter().map(|&(lo, hi)| rng.uniform(lo, hi)));
    }
    x
}

/// One measured case: structure, batch size and the summary of its round trips.
#[derive(Debug, Serialize)]
struct CaseResult {
    structure: String,
    dim: usize,
    batch: usize,
    warmup: usize,
    #[serde(flatten)]
    summary: Summary,
}

/// Particles and mean evaluation time of one final stage during the run.
#[derive(Debug, PartialEq, Serialize)]
struct StageRow {
    stage: String,
    code: u32,
    count: u64,
    mean_us: f64,
}

/// Particles and mean time of one stage group of a model during the run.
#[derive(Debug, PartialEq, Serialize)]
struct GroupRow {
    group: String,
    count: u64,
    mean_us: f64,
    share: f64,
}

/// The stage groups of one model during the run.
#[derive(Debug, PartialEq, Serialize)]
struct ModelGroups {
    structure: String,
    model_id: String,
    particles: u64,
    mean_us: f64,
    groups: Vec<GroupRow>,
}

/// The whole report (`--json`).
#[derive(Debug, Serialize)]
struct Report {
    mode: &'static str,
    service: Option<String>,
    threads: usize,
    task: String,
    seed: u64,
    results: Vec<CaseResult>,
    #[serde(skip_serializing_if = "Option::is_none")]
    server_stages: Option<Vec<StageRow>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    server_groups: Option<Vec<ModelGroups>>,
}

/// Runs `prfit bench`.
pub fn run(args: &BenchArgs) -> Result<(), CliError> {
    let report = run_cases(args)?;
    let mut out = io::stdout().lock();
    if args.json {
        serde_json::to_writer(&mut out, &report).map_err(io::Error::from)?;
        writeln!(out)?;
    } else {
        write_report(&mut out, &report)?;
    }
    out.flush()?;
    Ok(())
}

/// The structures to benchmark (`--structure` or the mode's default), blanks dropped.
fn structures(args: &BenchArgs, default: &str) -> Vec<String> {
    let given: Vec<String> =
        args.structure.iter().map(|s| s.trim().to_owned()).filter(|s| !s.is_empty()).collect();
    if given.is_empty() { vec![default.to_owned()] } else { given }
}

/// What the particles of one structure are evaluated on.
enum Target<'a> {
    /// A model compiled here: evaluated in-process or by the server (checked against it).
    Model(&'a Model),
    /// The server's transport dummy `null:<d>` (docs/model.md §9.3), known only by its handle.
    Dummy(ModelHandle),
}

/// Parameters per particle, their `(lower, upper)` bounds and the record width of a [`Target`].
struct Shape {
    dim: usize,
    bounds: Vec<(f64, f64)>,
    width: usize,
}

impl Target<'_> {
    /// The shape of the particles and records of `structure`.
    fn shape(&self, structure: &str) -> Result<Shape, CliError> {
        Ok(match self {
            Target::Model(model) => Shape {
                dim: model.dimension(),
                bounds: model.layout().parameters().iter().map(|p| (p.lower, p.upper)).collect(),
                width: model.record().width(),
            },
            Target::Dummy(handle) => {
                let bounds = layout_bounds(&handle.layout, handle.dim).ok_or_else(|| {
                    CliError::System(format!("prfit-server: malformed layout of {structure}"))
                })?;
                Shape { dim: handle.dim, bounds, width: handle.record.width as usize }
            }
        })
    }
}

/// The input error of `null:<d>` without a server.
fn dummy_needs_server(structure: &str) -> CliError {
    CliError::Input(format!(
        "`{structure}` is the transport dummy of prfit-server: benchmark it with --server"
    ))
}

/// A failed server request about `structure`: a refused `load_model` is an input error.
fn load_error(structure: &str, e: EvaluatorError) -> CliError {
    match e {
        EvaluatorError::Server(ClientError::Command(body)) => {
            CliError::Input(format!("{structure}: {}", body.message))
        }
        e => evaluator::system(e),
    }
}

/// Benchmarks every (structure, batch size): in-process on `--threads` threads, or round trips
/// through a running server with `--server`. Real structures are compiled here (and, on a
/// server, loaded before measuring and checked against the server's model).
fn run_cases(args: &BenchArgs) -> Result<Report, CliError> {
    let default = if args.server { DEFAULT_SERVER_STRUCTURE } else { DEFAULT_LOCAL_STRUCTURE };
    let structures = structures(args, default);
    if !args.server
        && let Some(s) = structures.iter().find(|s| is_null(s))
    {
        return Err(dummy_needs_server(s));
    }
    // The task source `load_model` takes: `hrc` or the task file's text.
    let mut task_source = BUILTIN_TASK.to_owned();
    let mut models = Vec::with_capacity(structures.len());
    for s in &structures {
        models.push(if is_null(s) {
            None
        } else {
            let (model, source) =
                ModelArgs { structure: s.clone(), task: args.task.clone() }.compile_with_source()?;
            task_source = source;
            Some(model)
        });
    }
    let mut evaluator =
        evaluator::evaluator(args.server, args.service.as_deref(), args.threads, &task_source)?;
    let mut before = None;
    if let Some(server) = evaluator.as_server() {
        if let Some(b) = args.batch.iter().find(|b| b.get() > server.max_batch_particles()) {
            return Err(CliError::Input(format!(
                "batch size {b} exceeds the server's max_batch_particles {}",
                server.max_batch_particles()
            )));
        }
        if args.stats {
            before = Some(server.client().stats(false).map_err(server_error)?);
        }
    }

    let mut results = Vec::new();
    for (structure, model) in structures.iter().zip(&models) {
        let target = match (model, evaluator.as_server()) {
            (Some(model), Some(server)) => {
                server.load(model).map_err(|e| load_error(structure, e))?;
                Target::Model(model)
            }
            (Some(model), None) => Target::Model(model),
            (None, Some(server)) => Target::Dummy(
                server
                    .client()
                    .load_model(structure, BUILTIN_TASK, Default::default())
                    .map_err(|e| load_error(structure, e.into()))?,
            ),
            (None, None) => return Err(dummy_needs_server(structure)),
        };
        let Shape { dim, bounds, width } = target.shape(structure)?;
        let (warmup, stop) = plan(args, structure);
        for batch in args.batch.iter().map(|b| b.get()) {
            let x = particles(&bounds, batch, args.seed);
            let mut out = vec![f64::NAN; batch * width];
            let summary =
                measure(warmup, stop, batch, || round_trip(evaluator.as_mut(), &target, &x, &mut out))?;
            results.push(CaseResult { structure: structure.clone(), dim, batch, warmup, summary });
        }
    }

    let (server_stages, server_groups) = match (before, evaluator.as_server()) {
        (Some(before), Some(server)) => {
            let after = server.client().stats(false).map_err(server_error)?;
            (Some(stage_rows(&before, &after)), Some(group_rows(&before, &after)))
        }
        _ => (None, None),
    };
    Ok(Report {
        mode: evaluator.kind(),
        service: evaluator.as_server().map(|s| s.service().to_owned()),
        threads: evaluator.threads(),
        task: args.task.clone(),
        seed: args.seed,
        results,
        server_stages,
        server_groups,
    })
}

/// One round trip of the batch `x` of `target` into `out`; returns the server's compute time
/// (ns), `None` in-process.
fn round_trip(
    evaluator: &mut dyn BatchEvaluator,
    target: &Target,
    x: &[f64],
    out: &mut [f64],
) -> Result<Option<u64>, CliError> {
    match target {
        Target::Model(model) => Ok(evaluator.evaluate(model, x, out).map_err(evaluator::system)?.compute_ns),
        Target::Dummy(handle) => {
            let server = evaluator.as_server().ok_or_else(|| dummy_needs_server(&handle.description))?;
            let n = x.len() / handle.dim.max(1);
            let info = server.client().evaluate_into(handle.model_id, x, n, out).map_err(server_error)?;
            Ok(Some(info.compute_ns))
        }
    }
}

/// A failed server request (exit status 1).
fn server_error(e: ClientError) -> CliError {
    evaluator::system(e.into())
}

/// `(lower, upper)` of the `dim` parameters of a `prfit layout --json` object.
fn layout_bounds(layout: &serde_json::Value, dim: usize) -> Option<Vec<(f64, f64)>> {
    let params = layout.get("parameters")?.as_array()?;
    let bounds = params
        .iter()
        .map(|p| Some((p.get("lower")?.as_f64()?, p.get("upper")?.as_f64()?)))
        .collect::<Option<Vec<_>>>()?;
    (bounds.len() == dim).then_some(bounds)
}

/// Per-stage particles and mean evaluation time between two `stats` replies (code order; stages
/// without new particles are left out). Counters reset in between count from zero.
fn stage_rows(before: &StatsReply, after: &StatsReply) -> Vec<StageRow> {
    let reset = after.uptime_s < before.uptime_s;
    let mut old: BTreeMap<u32, (u64, f64)> = BTreeMap::new();
    if !reset {
        old.extend(before.stages.iter().map(|s| (s.code, (s.count, s.total_us))));
    }
    after
        .stages
        .iter()
        .filter_map(|s| {
            let (count0, us0) = old.get(&s.code).copied().unwrap_or((0, 0.0));
            let count = s.count.checked_sub(count0).filter(|&c| c > 0)?;
            let mean_us = (s.total_us - us0) / count as f64;
            Some(StageRow { stage: s.stage.clone(), code: s.code, count, mean_us })
        })
        .collect()
}

/// Per model, particles and mean time per stage group between two `stats` replies (models without
/// new particles are left out; least recently used first, so a run's structures come in their
/// order). Counters reset in between count from zero.
fn group_rows(before: &StatsReply, after: &StatsReply) -> Vec<ModelGroups> {
    let reset = after.uptime_s < before.uptime_s;
    let old = |m: &ModelStats| before.models.iter().find(|b| !reset && b.model_id == m.model_id).cloned();
    after
        .models
        .iter()
        .rev()
        .filter_map(|m| {
            let was = old(m);
            let particles =
                m.particles.checked_sub(was.as_ref().map_or(0, |b| b.particles)).filter(|&n| n > 0)?;
            let total_us = m.total_us - was.as_ref().map_or(0.0, |b| b.total_us);
            let groups = m
                .groups
                .iter()
                .filter_map(|g| {
                    let g0 = was.as_ref().and_then(|b| b.groups.iter().find(|h| h.group == g.group));
                    let count = g.count.checked_sub(g0.map_or(0, |h| h.count)).filter(|&c| c > 0)?;
                    let us = g.total_us - g0.map_or(0.0, |h| h.total_us);
                    let share = if total_us > 0.0 { us / total_us } else { 0.0 };
                    Some(GroupRow { group: g.group.clone(), count, mean_us: us / count as f64, share })
                })
                .collect();
            Some(ModelGroups {
                structure: m.structure.clone(),
                model_id: m.model_id.clone(),
                particles,
                mean_us: total_us / particles as f64,
                groups,
            })
        })
        .collect()
}

/// Microseconds with one decimal below 10⁵, else whole.
fn us_text(us: f64) -> String {
    if us < 1e5 { format!("{us:.1}") } else { format!("{us:.0}") }
}

/// The readable report: heading, one row per case, then the stage table with `--stats`.
fn write_report(out: &mut impl Write, r: &Report) -> io::Result<()> {
    let threads = if r.threads == 1 { "1 thread".to_owned() } else { format!("{} threads", r.threads) };
    match &r.service {
        Some(service) => writeln!(out, "prfit-server `{service}` ({threads})")?,
        None => writeln!(out, "in-process ({threads})")?,
    }
    writeln!(out, "task {}, seed {}; round-trip latency in µs", r.task, r.seed)?;
    let w = r.results.iter().map(|c| c.structure.chars().count()).chain([9]).max().unwrap_or(9);
    writeln!(
        out,
        "\n{:<w$}  {:>6}  {:>7}  {:>9}  {:>9}  {:>9}  {:>9}  {:>9}  {:>12}  {:>8}",
        "structure", "batch", "trips", "p50", "p90", "p99", "max", "mean", "particles/s", "compute"
    )?;
    for c in &r.results {
        let s = &c.summary;
        writeln!(
            out,
            "{:<w$}  {:>6}  {:>7}  {:>9}  {:>9}  {:>9}  {:>9}  {:>9}  {:>12.0}  {:>6.1} %",
            c.structure,
            c.batch,
            s.round_trips,
            us_text(s.p50_us),
            us_text(s.p90_us),
            us_text(s.p99_us),
            us_text(s.max_us),
            us_text(s.mean_us),
            s.throughput_per_s,
            s.compute_share * 100.0
        )?;
    }
    if let Some(stages) = &r.server_stages {
        writeln!(out, "\nserver stages during the run (all clients of the server)")?;
        let w = stages.iter().map(|s| s.stage.len()).chain([5]).max().unwrap_or(5);
        writeln!(out, "{:<w$}  {:>4}  {:>10}  {:>12}", "stage", "code", "particles", "mean µs")?;
        for s in stages {
            writeln!(out, "{:<w$}  {:>4}  {:>10}  {:>12}", s.stage, s.code, s.count, us_text(s.mean_us))?;
        }
    }
    if let Some(models) = &r.server_groups {
        writeln!(out, "\nserver time per stage group during the run (all clients of the server)")?;
        let ws = models.iter().map(|m| m.structure.chars().count()).chain([9]).max().unwrap_or(9);
        let wg = "parameter_checks".len();
        let row = |out: &mut dyn Write, structure: &str, group: &str, count: u64, us: f64, share: f64| {
            let share = format!("{:.1} %", share * 100.0);
            writeln!(out, "{structure:<ws$}  {group:<wg$}  {count:>10}  {:>12}  {share:>8}", us_text(us))
        };
        writeln!(
            out,
            "{:<ws$}  {:<wg$}  {:>10}  {:>12}  {:>8}",
            "structure", "group", "particles", "mean µs", "share"
        )?;
        for m in models {
            row(out, &m.structure, "all", m.particles, m.mean_us, 1.0)?;
            for g in &m.groups {
                row(out, "", &g.group, g.count, g.mean_us, g.share)?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use prfit_client::prfit_schema::control::{GroupStats, StageStats};

    #[test]
    fn nearest_rank_percentiles() {
        let sorted: Vec<u64> = (1..=100).collect();
        let p = |q| percentile(&sorted, q).unwrap();
        assert_eq!((p(50.0), p(90.0), p(99.0), p(100.0)), (50, 90, 99, 100));
        assert_eq!((p(0.5), p(1.0), p(1.01)), (1, 1, 2));
        let ten: Vec<u64> = (1..=10).map(|k| 10 * k).collect();
        assert_eq!(percentile(&ten, 50.0), Some(50));
        assert_eq!(percentile(&ten, 99.0), Some(100));
        assert_eq!(percentile(&[7], 50.0), Some(7));
        assert_eq!(percentile(&[], 50.0), None);
    }

    #[test]
    fn summary_of_round_trips() {
        // 1..=100 µs in shuffled order, 1 µs of compute in each.
        let mut ns: Vec<u64> = (1..=100).map(|k| (k * 37 % 101) * 1000).collect();
        let s = summarize(&mut ns, 100 * 1000, 64).unwrap();
        assert_eq!(s.round_trips, 100);
        assert_eq!((s.p50_us, s.p90_us, s.p99_us, s.max_us), (50.0, 90.0, 99.0, 100.0));
        assert!((s.mean_us - 50.5).abs() < 1e-12);
        assert!((s.throughput_per_s - 64.0 / 50.5e-6).abs() < 1e-6);
        assert!((s.compute_share - 100.0 / 5050.0).abs() < 1e-15);
        assert!((s.wall_s - 5050e-6).abs() < 1e-15);
        assert!(summarize(&mut [], 0, 64).is_none());
        let one = summarize(&mut [2000], 2000, 1).unwrap();
        assert_eq!((one.p50_us, one.max_us, one.compute_share, one.throughput_per_s), (2.0, 2.0, 1.0, 5e5));
    }

    #[test]
    fn measure_counts_and_charges_compute() {
        let mut calls = 0;
        let s = measure(3, Stop::Count(5), 2, || {
            calls += 1;
            Ok(Some(0))
        })
        .unwrap();
        assert_eq!((calls, s.round_trips, s.compute_share), (8, 5, 0.0));
        let s = measure(0, Stop::Time(Duration::from_millis(5)), 1, || Ok(None)).unwrap();
        assert!(s.round_trips >= 1 && s.compute_share == 1.0);
        assert!(s.p50_us <= s.p90_us && s.p90_us <= s.p99_us && s.p99_us <= s.max_us);
        let e = measure(1, Stop::Count(1), 1, || Err(CliError::System("x".into())));
        assert!(matches!(e, Err(CliError::System(_))));
    }

    #[test]
    fn particles_are_seeded_prefixes_inside_the_bounds() {
        let bounds = [(-1.0, 1.0), (2.0, 2.5), (0.0, 0.0)];
        let a = particles(&bounds, 5, 7);
        let b = particles(&bounds, 2, 7);
        assert_eq!(a.len(), 15);
        assert_eq!(a[..6], b[..]);
        assert_ne!(particles(&bounds, 2, 8), b);
        for row in a.chunks_exact(3) {
            for (v, (lo, hi)) in row.iter().zip(bounds) {
                assert!(*v >= lo && *v <= hi, "{v} outside [{lo}, {hi}]");
            }
        }
    }

    #[test]
    fn seconds_and_bounds_parse_strictly() {
        assert_eq!(parse_seconds("0.25").unwrap(), Duration::from_millis(250));
        for bad in ["0", "-1", "nan", "inf", "x"] {
            assert!(parse_seconds(bad).is_err(), "{bad}");
        }
        let layout =
            serde_json::json!({"parameters": [{"lower": -1.0, "upper": 1.0}, {"lower": 0, "upper": 2}]});
        assert_eq!(layout_bounds(&layout, 2), Some(vec![(-1.0, 1.0), (0.0, 2.0)]));
        assert_eq!(layout_bounds(&layout, 3), None);
        assert_eq!(layout_bounds(&serde_json::json!({"parameters": [{"lower": 1}]}), 1), None);
    }

    fn stats(uptime_s: f64, stages: &[(u32, &str, u64, f64)]) -> StatsReply {
        StatsReply {
            uptime_s,
            batches: 0,
            particles: 0,
            compute_s: 0.0,
            control_requests: 0,
            models_loaded: 0,
            batch_status: vec![],
            stages: stages
                .iter()
                .map(|&(code, stage, count, total_us)| StageStats {
                    code,
                    stage: stage.to_owned(),
                    count,
                    total_us,
                })
                .collect(),
            models: vec![],
        }
    }

    /// A `stats` model entry: (group, count, total_us) per group.
    fn model(id: &str, particles: u64, total_us: f64, groups: &[(&str, u64, f64)]) -> ModelStats {
        ModelStats {
            model_id: id.to_owned(),
            structure: format!("s{id}"),
            particles,
            total_us,
            groups: groups
                .iter()
                .map(|&(group, count, total_us)| GroupStats { group: group.to_owned(), count, total_us })
                .collect(),
        }
    }

    #[test]
    fn group_rows_are_the_difference_of_two_snapshots() {
        let mut before = stats(1.0, &[]);
        before.models =
            vec![model("a", 10, 100.0, &[("parameter_checks", 10, 10.0), ("trajectory", 2, 80.0)])];
        let mut after = stats(2.0, &[]);
        after.models = vec![
            model("b", 4, 8.0, &[]),
            model(
                "a",
                14,
                200.0,
                &[("parameter_checks", 14, 14.0), ("reference_points", 3, 30.0), ("trajectory", 4, 140.0)],
            ),
            model("c", 1, 1.0, &[]),
        ];
        before.models.push(model("c", 1, 1.0, &[]));
        let rows = group_rows(&before, &after);
        // Least recently used first; `c` has no new particles.
        assert_eq!(rows.iter().map(|m| m.model_id.as_str()).collect::<Vec<_>>(), ["a", "b"]);
        let a = &rows[0];
        assert_eq!((a.structure.as_str(), a.particles, a.mean_us), ("sa", 4, 25.0));
        let groups: Vec<(&str, u64, f64, f64)> =
            a.groups.iter().map(|g| (g.group.as_str(), g.count, g.mean_us, g.share)).collect();
        assert_eq!(
            groups,
            [
                ("parameter_checks", 4, 1.0, 0.04),
                ("reference_points", 3, 10.0, 0.3),
                ("trajectory", 2, 30.0, 0.6)
            ]
        );
        assert!(rows[1].groups.is_empty());
        // A reset in between: the second snapshot counts alone.
        let rows = group_rows(&after, &StatsReply { uptime_s: 0.5, ..before.clone() });
        assert_eq!((rows.len(), rows[0].model_id.as_str(), rows[0].particles), (2, "c", 1));
    }

    #[test]
    fn stage_rows_are_the_difference_of_two_snapshots() {
        let before = stats(1.0, &[(0, "valid", 10, 100.0), (45, "invalid_input", 3, 3.0)]);
        let after = stats(
            2.0,
            &[(0, "valid", 14, 140.0), (32, "ref_ik_failed", 2, 50.0), (45, "invalid_input", 3, 3.0)],
        );
        let rows = stage_rows(&before, &after);
        let expect = [("valid", 0, 4, 10.0), ("ref_ik_failed", 32, 2, 25.0)];
        assert_eq!(rows.len(), expect.len());
        for (r, (stage, code, count, mean_us)) in rows.iter().zip(expect) {
            assert_eq!((r.stage.as_str(), r.code, r.count), (stage, code, count));
            assert!((r.mean_us - mean_us).abs() < 1e-12);
        }
        // Counters reset in between (uptime went back): the second snapshot counts alone.
        let rows = stage_rows(&after, &stats(0.5, &[(0, "valid", 2, 4.0)]));
        assert_eq!((rows.len(), rows[0].count, rows[0].mean_us), (1, 2, 2.0));
    }

    #[test]
    fn readable_report_aligns_columns() {
        let summary = summarize(&mut [1000, 2000, 3000], 600, 64).unwrap();
        let case = |structure: &str, batch| CaseResult {
            structure: structure.to_owned(),
            dim: 17,
            batch,
            warmup: 1,
            summary: summary.clone(),
        };
        let report = Report {
            mode: "server",
            service: Some("prfit".into()),
            threads: 2,
            task: "hrc".into(),
            seed: 1,
            results: vec![case("null:17", 64), case("6-RUS:G6P4:mirror", 1024)],
            server_stages: Some(vec![StageRow { stage: "valid".into(), code: 0, count: 3, mean_us: 0.3 }]),
            server_groups: Some(vec![ModelGroups {
                structure: "6-RUS:G6P4".into(),
                model_id: "00000000000000ab".into(),
                particles: 3,
                mean_us: 2.0,
                groups: vec![GroupRow { group: "trajectory".into(), count: 1, mean_us: 4.5, share: 0.75 }],
            }]),
        };
        let mut out = Vec::new();
        write_report(&mut out, &report).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert!(lines[0].contains("`prfit` (2 threads)"), "{text}");
        let (header, rows) = (lines[3], &lines[4..6]);
        let width = |s: &str| s.chars().count();
        assert!(rows.iter().all(|r| width(r) == width(header)), "{text}");
        assert!(rows[0].starts_with("null:17 ") && rows[0].ends_with(" 10.0 %"), "{text}");
        assert!(rows[1].contains("     2.0  ") && rows[1].contains(" 1024 "), "{text}");
        assert!(text.contains("valid     0           3           0.3"), "{text}");
        assert!(text.contains("6-RUS:G6P4  all                        3           2.0   100.0 %"), "{text}");
        assert!(text.contains("            trajectory                 1           4.5    75.0 %"), "{text}");
        let json: serde_json::Value = serde_json::to_value(&report).unwrap();
        assert_eq!(json["results"][1]["batch"], 1024);
        assert_eq!(json["results"][0]["p50_us"], 2.0);
        assert_eq!(json["server_stages"][0]["mean_us"], 0.3);
        assert_eq!(json["server_groups"][0]["groups"][0]["share"], 0.75);
    }
}
