//! `prfit synth`: the main job (docs/interfaces.md §5, docs/model.md §5.8). Combined structural and
//! dimensional synthesis on the built-in `hrc` task: one MOPSO per structure through a
//! `prfit-server` (attached or started) or in-process, progress bars per structure,
//! checkpoint/resume, then the results folder with Pareto sets, diagrams and the report.

use std::io::{self, IsTerminal, Write};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use prfit_client::{BatchEvaluator, EvaluatorError, InProcess, ServerEvaluator};
use prfit_synth::checkpoint::Checkpoint;
use prfit_synth::data::{StructureRun, SynthResult, SynthSettings, select_designs};
use prfit_synth::mopso::{Dominance, Init};
use prfit_synth::run::{self, Observer, Outcome};
use prfit_synth::{artifacts, figures};

use crate::error::CliError;

/// Arguments of `prfit synth`.
#[derive(Debug, clap::Args)]
pub struct SynthArgs {
    /// Results folder (summary.json, pareto.csv, structures/, particles.parquet, figures/,
    /// report.html); an interrupted run in it is resumed.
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
    /// Comma-separated objectives to optimize [default: the task's list, f1..f6].
    #[arg(long, value_name = "LIST")]
    objectives: Option<String>,
    /// The paper's scale: every admitted catalog variant, 100 particles × 50 iterations.
    #[arg(long)]
    full: bool,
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
    /// No progress output.
    #[arg(long, short)]
    quiet: bool,
}

fn parse_seconds(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("`{s}` is not a non-negative number of seconds")),
    }
}

/// Runs `prfit synth`.
pub fn run(args: &SynthArgs) -> Result<(), CliError> {
    let started = Instant::now();
    let settings = settings(args)?;
    let checkpoint = Checkpoint::new(&args.out);
    std::fs::create_dir_all(&args.out)
        .map_err(|e| CliError::Input(format!("cannot create {}: {e}", args.out.display())))?;
    let resuming = checkpoint.exists();

    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::Relaxed) {
            let _ = writeln!(
                std::io::stderr(),
                "\nprfit synth: aborted; the checkpoint of the last iteration is kept"
            );
            std::process::exit(130);
        }
        let _ = writeln!(
            std::io::stderr(),
            "\nprfit synth: stopping after the current iteration (Ctrl-C again to abort)"
        );
    })
    .map_err(|e| CliError::System(format!("cannot install the SIGINT handler: {e}")))?;

    let mut evaluator = evaluator(args)?;
    // Progress and summary go to stderr best-effort: the results are the folder, so a reader
    // that went away (`prfit synth 2>&1 | head`) does not end the run.
    let mut err = std::io::stderr();
    if !args.quiet {
        let evals = settings.particles * (settings.iterations as usize + 1);
        let _ = writeln!(
            err,
            "prfit synth: {} structures × {} particles × {} iterations ({} evaluations each), seed {}, \
             objectives {}, {}{}",
            settings.structures.len(),
            settings.particles,
            settings.iterations,
            evals,
            settings.seed,
            settings.objectives.join(","),
            evaluator.1,
            if resuming { "; resuming the checkpoint" } else { "" }
        );
    }
    let mut observer = Progress::new(args.quiet, run::moves(&settings));
    let (result, outcome) = run::run(&settings, evaluator.0.as_mut(), &checkpoint, &stop, &mut observer)
        .map_err(|e| match e {
            run::RunError::Evaluator(_) | run::RunError::Checkpoint(_) | run::RunError::Record(_) => {
                CliError::System(e.to_string())
            }
            _ => CliError::Input(e.to_string()),
        })?;
    observer.finish();
    drop(evaluator);

    let designs = select_designs(&result);
    let figures = figures::write_figures(&result, &designs, &args.out.join("figures"))
        .map_err(|e| CliError::System(format!("figures: {e}")))?;
    artifacts::write_artifacts(&result, &designs, &figures, &args.out)
        .map_err(|e| CliError::System(format!("results: {e}")))?;
    if outcome != Outcome::Interrupted {
        checkpoint.remove().map_err(|e| CliError::System(e.to_string()))?;
    }
    if !args.quiet {
        let _ = write_summary(&mut err, &result, outcome, args, started.elapsed().as_secs_f64());
    }
    Ok(())
}

/// The run settings from the flags.
fn settings(args: &SynthArgs) -> Result<SynthSettings, CliError> {
    let structures = run::resolve_structures(args.structures.as_deref(), args.full)
        .map_err(|e| CliError::Input(e.to_string()))?;
    let objectives = match &args.objectives {
        Some(list) => list.split(',').map(|s| s.trim().to_owned()).filter(|s| !s.is_empty()).collect(),
        None => run::task_objectives(),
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
        task: "hrc".to_owned(),
        evaluator: if args.in_process { "in-process" } else { "server" }.to_owned(),
        init: args.init,
        dominance: args.dominance,
    })
}

/// The evaluator the flags ask for, and a description for the header line.
fn evaluator(args: &SynthArgs) -> Result<(Box<dyn BatchEvaluator>, String), CliError> {
    if args.in_process {
        let e = InProcess::new();
        let text = format!("in-process on {} threads", e.threads());
        return Ok((Box::new(e), text));
    }
    let system = |e: EvaluatorError| CliError::System(e.to_string());
    if args.server {
        let e = ServerEvaluator::attach(args.service.as_deref(), std::time::Duration::from_secs(5))
            .map_err(system)?;
        let text = format!("prfit-server on service {:?}", e.service());
        return Ok((Box::new(e), text));
    }
    let locate_server = || {
        let spawn_error = |path: PathBuf, source: io::Error| EvaluatorError::Spawn { path, source };
        let exe = std::env::current_exe()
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
        .map_err(system)?;
    let text = if started {
        format!("started prfit-server on service {:?} (log {})", e.service(), log.display())
    } else {
        format!("attached to prfit-server on service {:?}", e.service())
    };
    Ok((Box::new(e), text))
}

/// Progress bars per structure on a terminal; a line per round otherwise.
struct Progress {
    quiet: bool,
    bars: Option<(MultiProgress, Vec<ProgressBar>)>,
    iterations: u32,
    reported_round: Option<u32>,
    counts: Vec<(usize, usize, usize)>,
    started: Instant,
}

impl Progress {
    fn new(quiet: bool, iterations: u32) -> Self {
        Progress {
            quiet,
            bars: None,
            iterations,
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

    fn finish(&mut self) {
        if let Some((_, bars)) = &self.bars {
            for b in bars {
                b.finish();
            }
        }
    }
}

impl Observer for Progress {
    fn begin(&mut self, result: &SynthResult) {
        self.counts =
            result.structures.iter().map(|r| (r.particles.len(), r.valid_count(), r.pareto.len())).collect();
        if self.quiet || !std::io::stderr().is_terminal() {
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
        self.bars = Some((multi, bars));
    }

    fn iteration(&mut self, k: usize, run: &StructureRun) {
        if let Some(c) = self.counts.get_mut(k) {
            *c = (run.particles.len(), run.valid_count(), run.pareto.len());
        }
        match &self.bars {
            Some((_, bars)) => {
                if let Some(bar) = bars.get(k) {
                    bar.set_position(u64::from(run.iterations) + 1);
                    bar.set_message(Self::message(run));
                }
            }
            None if !self.quiet
                && k + 1 == self.counts.len()
                && self.reported_round != Some(run.iterations) =>
            {
                self.reported_round = Some(run.iterations);
                let (evaluated, valid) = self.counts.iter().fold((0, 0), |(e, v), c| (e + c.0, v + c.1));
                let structures_valid = self.counts.iter().filter(|c| c.1 > 0).count();
                let _ = writeln!(
                    std::io::stderr(),
                    "iteration {:>3}/{}: {evaluated} evaluated, {valid} valid, {structures_valid}/{} structures \
                     with valid designs ({:.1} s)",
                    run.iterations,
                    self.iterations,
                    self.counts.len(),
                    self.started.elapsed().as_secs_f64()
                );
            }
            None => {}
        }
    }
}

/// The closing summary: a table per structure and where the results are.
fn write_summary(
    out: &mut impl Write,
    result: &SynthResult,
    outcome: Outcome,
    args: &SynthArgs,
    wall: f64,
) -> std::io::Result<()> {
    let ended = match outcome {
        Outcome::Completed => "completed".to_owned(),
        Outcome::TimeLimit => "ended by --time-limit".to_owned(),
        Outcome::Interrupted => "interrupted; rerun the same command to resume".to_owned(),
    };
    writeln!(out, "\nprfit synth {ended} in {wall:.1} s (run total {:.1} s)", result.wall_s)?;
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
    let chains: std::collections::BTreeSet<&str> =
        result.structures.iter().filter(|r| !r.pareto.is_empty()).map(|r| r.chain.as_str()).collect();
    writeln!(
        out,
        "best physical values over each Pareto set; {} of 5 leg chains with valid designs; combined Pareto set: {}",
        chains.len(),
        result.combined_pareto.len()
    )?;
    writeln!(
        out,
        "results: {}/report.html (summary.json, pareto.csv, structures/, particles.parquet, figures/)",
        args.out.display()
    )
}
