//! `prfit`: the command-line interface (docs/interfaces.md §2–§5) as a library, so that the
//! native binary (`src/main.rs`) and the `prfit` command of the Python wheel (an entry point into
//! its extension module, docs/interfaces.md §6) run the same code.
//!
//! [`run`] parses a command line and dispatches to one module per subcommand; each module turns
//! its arguments into calls of `prfit_core` and prints the result. Failures travel back as
//! [`CliError`] and end with one line on stderr and the exit status documented in `--help`.
//!
//! [`CliError`]: error::CliError

mod bench;
mod error;
mod eval;
mod evaluator;
mod layout;
mod lists;
mod model;
mod robot;
mod synth;
mod table;

use std::ffi::OsString;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use clap::{Parser, Subcommand};
use error::CliError;

/// Exit statuses of `prfit` and `prfit robot` (shown in `--help`).
const EXIT_STATUS_HELP: &str = "\
Exit status:
  0  success
  1  the pose is not reachable (inverse kinematics failed), or output could not be written
  2  usage or input error (bad flag, unreadable or invalid robot, task or parameter file,
     unknown structure, invalid pose)";

/// Exit statuses of `prfit eval` and `prfit layout` (shown in `--help`).
const MODEL_EXIT_STATUS_HELP: &str = "\
Exit status:
  0  success (invalid particles are results: stage `invalid_input` and the like; `prfit eval`
     names each particle with the wrong length or a non-finite or out-of-bounds value in a
     warning on stderr); also when the reader of the output went away (broken pipe)
  1  output could not be written, or worker threads could not be started
  2  usage or input error (bad flag, unknown or inadmissible structure, unreadable or invalid
     task file, unreadable parameter file or a value that is not a number)";

/// Exit statuses of `prfit synth` (shown in `--help`, docs/interfaces.md §5).
const SYNTH_EXIT_STATUS_HELP: &str = "\
Exit status:
  0    done (also when --time-limit ended the run)
  1    a system or output failure (server, IPC, results or checkpoint files)
  2    usage or input error (bad flag, unknown structure or objective, unreadable or invalid
       task file, a finished run in DIR without --force, a checkpoint of other settings, an
       invalid --shard K/N; for `merge`: shards of different runs, overlapping, missing or
       unfinished shards)
  130  interrupted by Ctrl-C (SIGINT): the artifacts of the iterations done are written and the
       checkpoint is kept (rerun the same command to resume); a second Ctrl-C aborts at once";

/// Synthesis and evaluation of 6-DoF fully parallel robots (documentation: docs/README.md).
#[derive(Debug, Parser)]
#[command(name = "prfit", version, after_help = EXIT_STATUS_HELP)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The subcommands, one module each.
#[derive(Debug, Subcommand)]
enum Command {
    /// Kinematics and dynamics of one robot at one pose (docs/interfaces.md §2).
    #[command(after_help = EXIT_STATUS_HELP)]
    Robot(robot::RobotArgs),
    /// Fitness of normalized parameter vectors for one structure and task (docs/interfaces.md §3).
    #[command(after_help = MODEL_EXIT_STATUS_HELP)]
    Eval(eval::EvalArgs),
    /// Parameter vector, objectives, constraints and record layout of one structure and task
    /// (docs/interfaces.md §3).
    #[command(after_help = MODEL_EXIT_STATUS_HELP)]
    Layout(layout::LayoutArgs),
    /// Combined structural and dimensional synthesis on a task (the built-in HRC task by default):
    /// one MOPSO per structure, Pareto sets, diagrams and a report (docs/interfaces.md §5).
    #[command(after_help = SYNTH_EXIT_STATUS_HELP, args_conflicts_with_subcommands = true)]
    Synth(synth::SynthArgs),
    /// Evaluation latency and throughput against a running server or in-process (round-trip
    /// percentiles, particles/s, server compute share; docs/interfaces.md §4).
    Bench(bench::BenchArgs),
}

/// Writes `prfit: warning: <message>` as one line on stderr. A warning that cannot be written
/// is dropped: it must not end the run.
pub(crate) fn warn(message: &str) {
    let _ = writeln!(std::io::stderr(), "prfit: warning: {message}");
}

/// The path of the running `prfit` program, set by [`run_as`]; the executable of the process
/// otherwise.
static PROGRAM: OnceLock<PathBuf> = OnceLock::new();

/// The path of the running `prfit` program: `prfit synth` starts the `prfit-server` next to it.
/// It is the executable of the process for the native binary, and the `prfit` command's own path
/// when a host process (the Python wheel's entry point) runs the CLI through [`run_as`].
pub(crate) fn program_path() -> std::io::Result<PathBuf> {
    match PROGRAM.get() {
        Some(p) => Ok(p.clone()),
        None => std::env::current_exe(),
    }
}

/// Runs `prfit` with the command line `args` (the first item is the program name) and returns
/// its exit status (0, 1, 2 or 130; see `--help`). Usage errors, `--help` and `--version` print
/// as clap does and return 2 or 0. Standard output is flushed before returning, so a host
/// process that keeps running sees all of it.
pub fn run<I, T>(args: I) -> u8
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let status = match Cli::try_parse_from(args) {
        Ok(cli) => dispatch(&cli),
        Err(e) => {
            // As clap's own exit: help and version on stdout (status 0), usage errors on stderr
            // (status 2).
            let _ = e.print();
            u8::try_from(e.exit_code()).unwrap_or(2)
        }
    };
    let _ = std::io::stdout().flush();
    status
}

/// [`run`] for a host process whose executable is not `prfit` (the Python wheel's `prfit`
/// command): `program` is the path of the command, next to which `prfit synth` looks for
/// `prfit-server` (docs/interfaces.md §5, §6). The first call in a process fixes the path.
pub fn run_as<I, T>(program: &Path, args: I) -> u8
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let _ = PROGRAM.set(program.to_path_buf());
    run(args)
}

/// The structures `prfit synth FLAGS` runs, in list order (the order in which `--shard K/N` deals
/// them out round robin, docs/interfaces.md §5): the shard plan of a distributed run
/// (docs/interfaces.md §6). `flags` are the arguments after `prfit synth`; a usage or input error
/// (bad flag, unknown structure, unreadable task file) is returned as its one-line message.
pub fn synth_structures<I, T>(flags: I) -> Result<Vec<String>, String>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let args = [OsString::from("prfit"), OsString::from("synth")]
        .into_iter()
        .chain(flags.into_iter().map(Into::into));
    match Cli::try_parse_from(args) {
        Ok(Cli { command: Command::Synth(args) }) => synth::structure_list(&args).map_err(|e| e.to_string()),
        Ok(_) => Err("not a `prfit synth` command line".to_owned()),
        Err(e) => Err(e.render().to_string().trim_end().replace('\n', "; ")),
    }
}

/// Runs the parsed command and maps its result to the exit status.
fn dispatch(cli: &Cli) -> u8 {
    prfit_client::quiet_ipc_logging();
    let result = match &cli.command {
        Command::Robot(args) => robot::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Layout(args) => layout::run(args),
        Command::Synth(args) => synth::run(args),
        Command::Bench(args) => bench::run(args),
    };
    match result {
        Ok(()) => 0,
        // The reader went away (`prfit ... | head`): nothing left to report.
        Err(CliError::Output(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => 0,
        Err(e) => {
            eprintln!("prfit: {e}");
            e.exit_code()
        }
    }
}
