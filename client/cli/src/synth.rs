//! `prfit synth`: the main job (docs/interfaces.md §5, docs/model.md §5.8). Combined structural and
//! dimensional synthesis on one task (`--task`, the built-in `hrc` by default): one MOPSO per
//! structure through a `prfit-server` (attached or started) or in-process, progress on stderr,
//! checkpoint/resume, then the results folder with Pareto sets, diagrams and the report, and the
//! results table on stdout.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::io::{self, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::time::Instant;

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use prfit_client::{BatchEvaluator, EvaluatorError, InProcess, ServerEvaluator};
use prfit_synth::checkpoint::{Checkpoint, CheckpointError};
use prfit_synth::data::{StructureRun, SynthResult, SynthSettings, select_designs};
use prfit_synth::mopso::{Dominance, Guidance, Init};
use prfit_synth::run::{self, Observer, Outcome, SynthTask};
use prfit_synth::shard::{self, SHARD_FILE, ShardSpec};
use prfit_synth::{artifacts, figures};

use crate::error::CliError;
use crate::model::{BUILTIN_TASK, check_memory, load_task};

/// Arguments of `prfit synth`.
#[derive(Debug, clap::Args)]
pub struct SynthArgs {
    #[command(subcommand)]
    command: Option<SynthCommand>,
    /// Results folder (summary.json, pareto.csv, structures/, particles.parquet, figures/,
    /// report.html); an interrupted run in it is resumed, a finished one is refused without
    /// --force.
    #[arg(long, value_name = "DIR", default_value = "results")]
    out: PathBuf,
    /// Comma-separated structures (`6-RUS:G6P4`, catalog names) or leg chains (`6-RUS` = every
    /// admitted coupling variant of it) [default: two coupling variants per leg chain].
    #[arg(long, value_name = "LIST")]
    structures: Option<String>,
    /// Swarm size = repository size per structure [default: 80; 100 with --full].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=100_000))]
    particles: Option<u64>,
    /// MOPSO iterations after the initial swarm [default: 80; 50 with --full].
    #[arg(long, value_name = "N")]
    iterations: Option<u32>,
    /// End the run after the iteration in progress once this wall time has passed
    /// [default: 540 for the default run, so that it ends within 10 minutes; none otherwise].
    #[arg(long, value_name = "SECONDS", value_parser = parse_seconds)]
    time_limit: Option<f64>,
    /// Seed of the swarms' random numbers (with each structure's name).
    #[arg(long, value_name = "N", default_value_t = 1)]
    seed: u64,
    /// Task: `hrc` (the built-in HRC pick-and-place task) or a task file (TOML, docs/model.md
    /// §4.5; a file literally named `hrc` is given as `./hrc`). Every structure is compiled for
    /// it; its identity is kept in the checkpoint and summary.json.
    #[arg(long, value_name = "FILE|hrc", default_value = BUILTIN_TASK)]
    task: String,
    /// Comma-separated objectives to optimize, from the task's objective list [default: the
    /// task's list; f1..f6 for hrc].
    #[arg(long, value_name = "LIST")]
    objectives: Option<String>,
    /// The paper's scale: every admitted catalog variant, 100 particles × 50 iterations.
    #[arg(long)]
    full: bool,
    /// Run the K-th (1-based) of N disjoint parts of the structure list (round robin in list
    /// order) as a run of its own in DIR, for `prfit synth merge` (docs/interfaces.md §5).
    #[arg(long, value_name = "K/N", value_parser = str::parse::<ShardSpec>)]
    shard: Option<ShardSpec>,
    /// Start afresh in DIR: overwrite a finished run and discard a checkpoint (of an interrupted
    /// run, also of other settings) [default: a finished run is refused, a checkpoint of the same
    /// settings resumed].
    #[arg(long)]
    force: bool,
    /// Initial swarm: `uniform` in the bounds (the reference) or `feasible` (the least-penalty
    /// quarter of a scrambled Halton sample of 4 × particles, all evaluated; it takes the budget
    /// of 3 iterations) (docs/model.md §5.8).
    #[arg(
        long,
        value_name = "uniform|feasible",
        default_value_t = Init::Uniform,
        value_parser = str::parse::<Init>
    )]
    init: Init,
    /// How particles are compared for personal bests and the repository: `penalty` (the
    /// reference: Pareto dominance with the penalty in every objective of an invalid particle) or
    /// `constrained` (feasible first, then the smaller total violation of the raw constraints G,
    /// then the penalty) (docs/model.md §5.8).
    #[arg(long, value_name = "penalty|constrained", default_value_t = Dominance::Penalty, value_parser = str::parse::<Dominance>)]
    dominance: Dominance,
    /// How valid designs steer a swarm once it has found some: `feasible` (a particle whose
    /// personal best is invalid takes its valid leader as personal best; particles with a valid
    /// personal best move at most 1 % of each range per iteration), `restart` (`feasible`, and a
    /// swarm without valid designs whose least penalty has not fallen by 1 % in 10 iterations is
    /// re-drawn uniformly) or `reference` (the paper's MOPSO) (docs/model.md §5.8).
    #[arg(long, value_name = "feasible|restart|reference", default_value_t = Guidance::Feasible, value_parser = str::parse::<Guidance>)]
    guidance: Guidance,
    /// Use a running prfit-server only (fail if there is none) [default: attach to a running
    /// server, else start one].
    #[arg(long, conflicts_with = "in_process")]
    server: bool,
    /// Evaluate in this process instead of through prfit-server.
    #[arg(long)]
    in_process: bool,
    /// Service name of the server (default: `$PRFIT_SERVICE`, else `prfit`).
    #[arg(long, value_name = "NAME", conflicts_with = "in_process")]
    service: Option<String>,
    /// No progress output or notices on stderr (the results table still goes to stdout).
    #[arg(long, short)]
    quiet: bool,
}

/// The subcommands of `prfit synth`.
#[derive(Debug, clap::Subcommand)]
enum SynthCommand {
    /// Merge the results folders of the shards of one run (`--shard K/N`, every K of one N) into
    /// the artifacts of the whole run: the same files as the unsharded run (docs/interfaces.md
    /// §5).
    Merge(MergeArgs),
}

/// Arguments of `prfit synth merge`.
#[derive(Debug, clap::Args)]
struct MergeArgs {
    /// Results folder of the merged run; a finished run in it is refused without --force.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Overwrite a finished run in DIR (and discard a checkpoint left in it).
    #[arg(long)]
    force: bool,
    /// The results folders of the finished shards, in any order.
    #[arg(value_name = "SHARD_DIR", required = true)]
    shards: Vec<PathBuf>,
}

fn parse_seconds(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("`{s}` is not a non-negative number of seconds")),
    }
}

/// Runs `prfit synth`. Every input error (task, structures, objectives, the results folder) is
/// reported before an evaluator is attached or started.
pub fn run(args: &SynthArgs) -> Result<(), CliError> {
    if let Some(SynthCommand::Merge(merge_args)) = &args.command {
        return merge(merge_args);
    }
    let started = Instant::now();
    let (task, source) = load_task(&args.task)?;
    let task = SynthTask::new(task, source, args.task.clone());
    let settings = settings(args, &task)?;
    let prepared = run::prepare(&settings, &task).map_err(run_error)?;
    if let Some(model) = prepared.models().next() {
        // The workspace size depends on the task only (docs/model.md §10.2).
        check_memory(model, &args.task)?;
    }
    let checkpoint = Checkpoint::new(&args.out);
    let resuming = prepare_folder(args, &settings, &checkpoint)?;

    let server_pid = Arc::new(AtomicU32::new(0));
    let stop = interrupt_flag(&args.out, Arc::clone(&server_pid))?;
    let mut evaluator = evaluator(args, task.source())?;
    if let Some(pid) = evaluator.0.as_server().and_then(|s| s.spawned_server_pid()) {
        server_pid.store(pid, Ordering::Relaxed);
    }
    // Progress and notices go to stderr best-effort: the results are the folder, so a reader
    // that went away (`prfit synth 2>&1 | head`) does not end the run.
    if !args.quiet {
        let evals = settings.particles * (settings.iterations as usize + 1);
        let shard = settings.shard.as_ref().map_or_else(String::new, |s| {
            format!(" (shard {}/{} of {})", s.index, s.count, s.structures.len())
        });
        let _ = writeln!(
            io::stderr(),
            "prfit synth: {} structures{shard} × {} particles × {} iterations ({} evaluations each), \
             seed {}, task {}, objectives {}, {}{}",
            settings.structures.len(),
            settings.particles,
            settings.iterations,
            evals,
            settings.seed,
            settings.task,
            settings.objectives.join(","),
            evaluator.1,
            if resuming { "; resuming the checkpoint" } else { "" }
        );
    }
    let mut observer = Progress::new(args.quiet, &settings);
    let (result, outcome) =
        run::run(prepared, evaluator.0.as_mut(), &checkpoint, &stop, &mut observer).map_err(run_error)?;
    observer.finish();
    drop(evaluator);

    write_results(&result, &task, &args.out)?;
    if outcome != Outcome::Interrupted {
        checkpoint.remove().map_err(|e| CliError::System(e.to_string()))?;
    }
    let ended = match outcome {
        Outcome::Completed => "completed",
        Outcome::TimeLimit => "ended by --time-limit",
        Outcome::Interrupted => "interrupted",
    };
    let headline = format!(
        "prfit synth {ended} in {:.1} s (run total {:.1} s), task {}",
        started.elapsed().as_secs_f64(),
        result.wall_s,
        result.settings.task
    );
    let mut out = io::stdout().lock();
    let written = write_summary(&mut out, &result, &headline, &args.out).and_then(|()| out.flush());
    if outcome == Outcome::Interrupted {
        let last = result.structures.iter().map(|r| r.iterations).min().unwrap_or(0);
        return Err(CliError::Interrupted(format!(
            "interrupted after iteration {last} of {}; the checkpoint is kept in {}: rerun the same \
             command to resume",
            settings.iterations,
            checkpoint.dir().display()
        )));
    }
    Ok(written?)
}

/// Writes the artifacts of `result` (a run on `task`) into `dir` in place of a previous run's:
/// figures, the results files and, for a shard, its [`SHARD_FILE`] (docs/interfaces.md §5). A
/// run and `prfit synth merge` write their folders through this one path.
fn write_results(result: &SynthResult, task: &SynthTask, dir: &Path) -> Result<(), CliError> {
    let designs = select_designs(result);
    remove_previous_artifacts(dir)?;
    let figures = figures::write_figures(result, &designs, task, &dir.join("figures"))
        .map_err(|e| CliError::System(format!("figures: {e}")))?;
    artifacts::write_artifacts(result, &designs, &figures, task, dir)
        .map_err(|e| CliError::System(format!("results: {e}")))?;
    if result.settings.shard.is_some() {
        shard::write_shard_file(result, task, dir).map_err(|e| CliError::System(format!("results: {e}")))?;
    }
    Ok(())
}

/// Runs `prfit synth merge`: loads every shard (each finished, of one run, every K once), checks
/// `--out` as a run does (a finished run or a checkpoint is refused without `--force`; a shard's
/// folder always), reassembles the whole run and writes its artifacts; the results table goes to
/// stdout. Every refusal is an input error before anything is written.
fn merge(args: &MergeArgs) -> Result<(), CliError> {
    let started = Instant::now();
    let out = args.out.canonicalize().ok();
    let mut shards = Vec::with_capacity(args.shards.len());
    let mut tasks: Vec<SynthTask> = Vec::with_capacity(args.shards.len());
    for dir in &args.shards {
        if out.is_some() && dir.canonicalize().ok() == out {
            return Err(CliError::Input(format!(
                "--out {} is the shard folder {}: merge into another folder",
                args.out.display(),
                dir.display()
            )));
        }
        let (result, task) = shard::load_shard(dir).map_err(|e| CliError::Input(e.to_string()))?;
        shards.push((dir.clone(), result));
        tasks.push(task);
    }
    let count = shards.len();
    let result = shard::merge(shards).map_err(|e| CliError::Input(e.to_string()))?;
    // The shards have one task id (merge compares their settings), hence one task source.
    let task = tasks.into_iter().next().ok_or_else(|| CliError::Input("no shard folder given".into()))?;

    let checkpoint = Checkpoint::new(&args.out);
    let dir = args.out.display();
    if !args.force {
        if args.out.join(SUMMARY).is_file() {
            return Err(CliError::Input(format!(
                "{dir} holds a finished run (its {SUMMARY}); add --force to overwrite it, or choose \
                 another --out"
            )));
        }
        if checkpoint.exists() {
            return Err(CliError::Input(format!(
                "{} holds the checkpoint of an interrupted run; add --force to discard it, or choose \
                 another --out",
                checkpoint.dir().display()
            )));
        }
    }
    std::fs::create_dir_all(&args.out).map_err(|e| CliError::Input(format!("cannot create {dir}: {e}")))?;
    checkpoint.remove().map_err(|e| CliError::System(e.to_string()))?;
    write_results(&result, &task, &args.out)?;

    let headline = format!(
        "prfit synth merge: {count} shards merged in {:.1} s (shards' total {:.1} s{}), task {}",
        started.elapsed().as_secs_f64(),
        result.wall_s,
        if result.time_limited { ", ended by --time-limit" } else { "" },
        result.settings.task
    );
    let mut stdout = io::stdout().lock();
    Ok(write_summary(&mut stdout, &result, &headline, &args.out).and_then(|()| stdout.flush())?)
}

/// The exit status and message of a failed run: evaluator, checkpoint and record failures are
/// system failures (1), the rest input errors (2).
fn run_error(e: run::RunError) -> CliError {
    match e {
        run::RunError::Evaluator(_) | run::RunError::Checkpoint(_) | run::RunError::Record(_) => {
            CliError::System(e.to_string())
        }
        _ => CliError::Input(e.to_string()),
    }
}

/// Checks what `DIR` holds before the run (docs/interfaces.md §5) and creates it; returns whether
/// the run resumes a checkpoint. A finished run (`summary.json` without a checkpoint) and a
/// checkpoint of other settings are refused (input errors) unless `--force` is given, which
/// discards any checkpoint so that the run starts afresh; a checkpoint of the same settings is
/// resumed.
fn prepare_folder(
    args: &SynthArgs,
    settings: &SynthSettings,
    checkpoint: &Checkpoint,
) -> Result<bool, CliError> {
    let dir = args.out.display();
    if !args.force {
        if args.out.join(SUMMARY).is_file() && !checkpoint.exists() {
            return Err(CliError::Input(format!(
                "{dir} holds a finished run (its {SUMMARY}); add --force to overwrite it, or choose \
                 another --out"
            )));
        }
        let discard = "or add --force to discard it and start afresh";
        match run::checkpoint_difference(settings, checkpoint) {
            Ok(None) => {}
            Ok(Some(detail)) => {
                return Err(CliError::Input(format!(
                    "{} holds the checkpoint of an interrupted run with other settings ({detail}); \
                     rerun with those settings to resume it, {discard}",
                    checkpoint.dir().display()
                )));
            }
            Err(run::RunError::Checkpoint(e @ CheckpointError::Malformed { .. })) => {
                return Err(CliError::Input(format!("{e}; {discard}")));
            }
            Err(e) => return Err(run_error(e)),
        }
    }
    std::fs::create_dir_all(&args.out).map_err(|e| CliError::Input(format!("cannot create {dir}: {e}")))?;
    if args.force {
        checkpoint.remove().map_err(|e| CliError::System(e.to_string()))?;
    }
    Ok(checkpoint.exists())
}

/// `summary.json`: the artifact that marks a results folder (docs/interfaces.md §5).
const SUMMARY: &str = "summary.json";

/// The artifact files of docs/interfaces.md §5 that a run writes into `DIR`.
const ARTIFACT_FILES: [&str; 6] =
    [SUMMARY, "pareto.csv", "pareto.parquet", "particles.parquet", "report.html", SHARD_FILE];
/// The artifact folders of docs/interfaces.md §5 that a run writes into `DIR`.
const ARTIFACT_FOLDERS: [&str; 3] = ["structures", "figures", "designs"];

/// Removes the artifacts a previous run wrote into `dir` before this run writes its own, so that
/// the folder never mixes two runs (stale structure folders, figures of designs no longer
/// selected). Only a results folder (one with `summary.json`) is touched, and only the fixed
/// names of its artifacts; other files stay.
fn remove_previous_artifacts(dir: &Path) -> Result<(), CliError> {
    if !dir.join(SUMMARY).is_file() {
        return Ok(());
    }
    let failed =
        |path: &Path, e: io::Error| CliError::System(format!("cannot remove {}: {e}", path.display()));
    let absent =
        |r: io::Result<()>| r.or_else(|e| if e.kind() == io::ErrorKind::NotFound { Ok(()) } else { Err(e) });
    for name in ARTIFACT_FILES {
        let path = dir.join(name);
        absent(std::fs::remove_file(&path)).map_err(|e| failed(&path, e))?;
    }
    for name in ARTIFACT_FOLDERS {
        let path = dir.join(name);
        absent(std::fs::remove_dir_all(&path)).map_err(|e| failed(&path, e))?;
    }
    Ok(())
}

/// Installs the handler of SIGINT (Ctrl-C; also SIGTERM and SIGHUP) and returns the stop flag it
/// sets: the first signal ends the run after the iteration in progress (the artifacts of what was
/// done are written, the checkpoint is kept, exit status 130); the second ends the process at once
/// with exit status 130, after stopping the server this run started (`server_pid`, 0 = none),
/// keeping the checkpoint of the last completed iteration.
fn interrupt_flag(out: &Path, server_pid: Arc<AtomicU32>) -> Result<Arc<AtomicBool>, CliError> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let checkpoint = Checkpoint::new(out).dir().display().to_string();
    ctrlc::set_handler(move || {
        let mut err = io::stderr();
        if flag.swap(true, Ordering::Relaxed) {
            let pid = server_pid.load(Ordering::Relaxed);
            if pid != 0 {
                let _ = Command::new("kill")
                    .args(["-TERM", &pid.to_string()])
                    .stdout(Stdio::null())
                    .stderr(Stdio::null())
                    .status();
            }
            let _ = writeln!(
                err,
                "\nprfit synth: aborted; the checkpoint of the last completed iteration is kept in {checkpoint}"
            );
            std::process::exit(130);
        }
        let _ = writeln!(err, "\nprfit synth: stopping after the current iteration (Ctrl-C again to abort)");
    })
    .map_err(|e| CliError::System(format!("cannot install the SIGINT handler: {e}")))?;
    Ok(stop)
}

/// The structures `prfit synth` runs with `args`, in list order (the order `--shard K/N` deals
/// them out), resolved as the run resolves them.
pub fn structure_list(args: &SynthArgs) -> Result<Vec<String>, CliError> {
    let (task, source) = load_task(&args.task)?;
    let task = SynthTask::new(task, source, args.task.clone());
    run::resolve_structures(args.structures.as_deref(), args.full, &task).map_err(run_error)
}

/// The run settings from the flags, for `task`.
fn settings(args: &SynthArgs, task: &SynthTask) -> Result<SynthSettings, CliError> {
    let whole = run::resolve_structures(args.structures.as_deref(), args.full, task).map_err(run_error)?;
    let (structures, shard) = match args.shard {
        Some(spec) => {
            let (part, shard) = spec.shard(&whole).map_err(CliError::Input)?;
            (part, Some(shard))
        }
        None => (whole, None),
    };
    let objectives = match &args.objectives {
        Some(list) => list.split(',').map(|s| s.trim().to_owned()).filter(|s| !s.is_empty()).collect(),
        None => task.objectives(),
    };
    let default_run =
        !args.full && args.structures.is_none() && args.particles.is_none() && args.iterations.is_none();
    let (particles, iterations) = if args.full {
        (run::FULL_PARTICLES, run::FULL_ITERATIONS)
    } else {
        (run::DEFAULT_PARTICLES, run::DEFAULT_ITERATIONS)
    };
    Ok(SynthSettings {
        structures,
        particles: args.particles.map_or(particles, |n| n as usize),
        iterations: args.iterations.unwrap_or(iterations),
        time_limit_s: args.time_limit.or(default_run.then_some(run::DEFAULT_TIME_LIMIT_S)),
        seed: args.seed,
        objectives,
        task: task.label().to_owned(),
        task_id: task.id(),
        evaluator: if args.in_process { "in-process" } else { "server" }.to_owned(),
        init: args.init,
        dominance: args.dominance,
        guidance: args.guidance,
        shard,
    })
}

/// The evaluator the flags ask for, for models of the task `task_source` (`hrc` or the task file's
/// text), and a description for the header line.
fn evaluator(args: &SynthArgs, task_source: &str) -> Result<(Box<dyn BatchEvaluator>, String), CliError> {
    if args.in_process {
        let e = InProcess::new();
        let text = format!("in-process on {} threads", e.threads());
        return Ok((Box::new(e), text));
    }
    if args.server {
        let e = crate::evaluator::server(args.service.as_deref(), task_source)?;
        let text = format!("prfit-server on service {:?}", e.service());
        return Ok((Box::new(e), text));
    }
    let locate_server = || {
        let spawn_error = |path: PathBuf, source: io::Error| EvaluatorError::Spawn { path, source };
        let exe = crate::program_path()
            .map_err(|e| {
                spawn_error(
                    "prfit-server".into(),
                    io::Error::new(e.kind(), format!("cannot locate prfit: {e}")),
                )
            })?
            .with_file_name(format!("prfit-server{}", std::env::consts::EXE_SUFFIX));
        if exe.is_file() {
            Ok(exe)
        } else {
            let detail = "no server runs on the service and the binary next to prfit is missing: start \
                          one, build it (cargo build --release -p prfit-server) or use --in-process";
            Err(spawn_error(exe, io::Error::new(io::ErrorKind::NotFound, detail)))
        }
    };
    let log = args.out.join("server.log");
    let (e, started) = ServerEvaluator::attach_or_spawn(args.service.as_deref(), locate_server, Some(&log))
        .map_err(crate::evaluator::system)?;
    let e = e.with_task_source(task_source);
    let text = if started {
        format!("started prfit-server on service {:?} (log {})", e.service(), log.display())
    } else {
        format!("attached to prfit-server on service {:?}", e.service())
    };
    Ok((Box::new(e), text))
}

/// Progress bars per structure on a terminal, with a status line of the ETA and the remaining
/// `--time-limit`; a line per round with the same otherwise.
struct Progress {
    quiet: bool,
    bars: Option<(MultiProgress, Vec<ProgressBar>, ProgressBar)>,
    iterations: u32,
    time_limit_s: Option<f64>,
    /// The first round this part of the run evaluates (after a resume, the checkpoint's next one).
    first_round: Option<u32>,
    reported_round: Option<u32>,
    counts: Vec<(usize, usize, usize)>,
    started: Instant,
}

impl Progress {
    fn new(quiet: bool, settings: &SynthSettings) -> Self {
        Progress {
            quiet,
            bars: None,
            iterations: run::moves(settings),
            time_limit_s: settings.time_limit_s,
            first_round: None,
            reported_round: None,
            counts: Vec::new(),
            started: Instant::now(),
        }
    }

    fn message(run: &StructureRun) -> String {
        format!(
            "{:>6} evaluated · {:>5} valid · {:>3} Pareto",
            run.particles.len(),
            run.valid_count(),
            run.pareto.len()
        )
    }

    /// Elapsed time, ETA and the remaining time limit once round `round` is done: the rounds
    /// left at the mean round time of this part of the run.
    fn timing(&self, round: u32) -> String {
        let elapsed = self.started.elapsed().as_secs_f64();
        let done = round + 1 - self.first_round.unwrap_or(0).min(round);
        let left = self.iterations.saturating_sub(round);
        let eta = elapsed / f64::from(done.max(1)) * f64::from(left);
        let mut text = format!("{} elapsed, ETA {}", clock(elapsed), clock(eta));
        if let Some(limit) = self.time_limit_s {
            let _ = write!(text, ", time limit {} left", clock((limit - elapsed).max(0.0)));
        }
        text
    }

    /// Leaves the final state of the bars on the terminal, and the cursor on the next line.
    fn finish(&mut self) {
        if let Some((_, bars, status)) = &self.bars {
            for b in bars {
                b.finish();
            }
            status.finish();
            let _ = writeln!(io::stderr());
        }
    }
}

/// A duration for the progress output: `4.2 s`, `42 s`, `3 min 05 s`, `1 h 02 min`.
fn clock(seconds: f64) -> String {
    let seconds = seconds.max(0.0);
    if seconds < 9.95 {
        return format!("{seconds:.1} s");
    }
    let s = seconds.round() as u64;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {:02} s", s / 60, s % 60),
        _ => format!("{} h {:02} min", s / 3600, s / 60 % 60),
    }
}

impl Observer for Progress {
    fn begin(&mut self, result: &SynthResult) {
        self.counts =
            result.structures.iter().map(|r| (r.particles.len(), r.valid_count(), r.pareto.len())).collect();
        if self.quiet || !io::stderr().is_terminal() {
            return;
        }
        let multi = MultiProgress::new();
        let style = ProgressStyle::with_template("{prefix:>14} [{bar:28}] {pos:>3}/{len} {msg} {elapsed:>4}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
        let bars = result
            .structures
            .iter()
            .map(|r| {
                let done = if r.particles.is_empty() { 0 } else { u64::from(r.iterations) + 1 };
                let bar = multi.add(ProgressBar::new(u64::from(self.iterations) + 1));
                bar.set_style(style.clone());
                bar.set_prefix(r.name.clone());
                bar.set_position(done);
                bar.set_message(Self::message(r));
                bar
            })
            .collect();
        let status = multi.add(ProgressBar::new_spinner());
        status.set_style(
            ProgressStyle::with_template("{msg}").unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        status.set_message(match self.time_limit_s {
            Some(limit) => format!("ETA after the first iteration; time limit {}", clock(limit)),
            None => "ETA after the first iteration".to_owned(),
        });
        self.bars = Some((multi, bars, status));
    }

    fn iteration(&mut self, k: usize, run: &StructureRun) {
        self.first_round.get_or_insert(run.iterations);
        if let Some(c) = self.counts.get_mut(k) {
            *c = (run.particles.len(), run.valid_count(), run.pareto.len());
        }
        let round_done = k + 1 == self.counts.len() && self.reported_round != Some(run.iterations);
        if round_done {
            self.reported_round = Some(run.iterations);
        }
        match &self.bars {
            Some((_, bars, status)) => {
                if let Some(bar) = bars.get(k) {
                    bar.set_position(u64::from(run.iterations) + 1);
                    bar.set_message(Self::message(run));
                }
                if round_done {
                    status.set_message(self.timing(run.iterations));
                }
            }
            None if !self.quiet && round_done => {
                let (evaluated, valid) = self.counts.iter().fold((0, 0), |(e, v), c| (e + c.0, v + c.1));
                let structures_valid = self.counts.iter().filter(|c| c.1 > 0).count();
                let _ = writeln!(
                    io::stderr(),
                    "iteration {:>3}/{}: {evaluated} evaluated, {valid} valid, {structures_valid}/{} structures \
                     with valid designs ({})",
                    run.iterations,
                    self.iterations,
                    self.counts.len(),
                    self.timing(run.iterations)
                );
            }
            None => {}
        }
    }
}

/// The closing summary on stdout: the headline, a table per structure and where the results
/// (in `dir`) are.
fn write_summary(out: &mut impl Write, result: &SynthResult, headline: &str, dir: &Path) -> io::Result<()> {
    writeln!(out, "{headline}")?;
    let Some(first) = result.structures.first() else { return Ok(()) };
    let objectives: Vec<&str> = first.selected.iter().map(|&k| first.objectives[k].name.as_str()).collect();
    write!(out, "{:<16}{:>8}{:>7}{:>7}", "structure", "evals", "valid", "pareto")?;
    for (o, &k) in objectives.iter().zip(&first.selected) {
        write!(out, "{:>12}", format!("{o} [{}]", first.objectives[k].unit))?;
    }
    writeln!(out)?;
    for run in &result.structures {
        write!(
            out,
            "{:<16}{:>8}{:>7}{:>7}",
            run.name,
            run.particles.len(),
            run.valid_count(),
            run.pareto.len()
        )?;
        for &k in &run.selected {
            let maximize = run.objectives[k].maximize;
            let best = run
                .pareto
                .iter()
                .map(|&i| run.particles[i].phys[k])
                .filter(|v| v.is_finite())
                .reduce(|a, b| if (b > a) == maximize { b } else { a });
            match best {
                Some(v) => write!(out, "{:>12}", format!("{v:.4}"))?,
                None => write!(out, "{:>12}", "-")?,
            }
        }
        writeln!(out)?;
    }
    // N = the leg chains of the run's structures.
    let chains: BTreeSet<&str> = result.structures.iter().map(|r| r.chain.as_str()).collect();
    let valid: BTreeSet<&str> =
        result.structures.iter().filter(|r| !r.pareto.is_empty()).map(|r| r.chain.as_str()).collect();
    writeln!(
        out,
        "best physical values over each Pareto set; valid designs for {} of {} leg chain{}; combined \
         Pareto set: {}",
        valid.len(),
        chains.len(),
        if chains.len() == 1 { "" } else { "s" },
        result.combined_pareto.len()
    )?;
    writeln!(
        out,
        "results: {}/report.html (summary.json, pareto.csv, structures/, particles.parquet, figures/)",
        dir.display()
    )
}

#[cfg(test)]
mod tests {
    use super::clock;

    #[test]
    fn durations_read_at_a_glance() {
        assert_eq!(clock(-1.0), "0.0 s");
        assert_eq!(clock(4.24), "4.2 s");
        assert_eq!(clock(9.96), "10 s");
        assert_eq!(clock(42.4), "42 s");
        assert_eq!(clock(185.0), "3 min 05 s");
        assert_eq!(clock(3725.0), "1 h 02 min");
    }
}
