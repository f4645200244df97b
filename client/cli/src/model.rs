//! `--structure NAME [--task FILE|hrc]`: the model selection shared by `prfit eval` and
//! `prfit layout` (docs/interfaces.md §3); the task loading also serves `prfit synth --task`
//! (docs/interfaces.md §5).

use std::fs;
use std::path::PathBuf;

use prfit_core::evaluation::{Model, Workspace};
use prfit_core::input::parse_task_file;
use prfit_core::memory::{MEMINFO_PATH, MemoryBudget};
use prfit_core::task::Task;

use crate::error::CliError;

/// Name of the built-in task (docs/model.md §4.4) for `--task`.
pub const BUILTIN_TASK: &str = "hrc";

/// Structure and task of a model.
#[derive(Debug, clap::Args)]
pub struct ModelArgs {
    /// Structure: short name `6-RUS:G6P4[:mirror]` or catalog name `P6RRRRRR10V6G6P4A1`.
    #[arg(long, value_name = "NAME")]
    pub structure: String,

    /// Task: `hrc` (the built-in HRC pick-and-place task) or a task file (TOML,
    /// docs/model.md §4.5). A file literally named `hrc` is given as `./hrc`.
    #[arg(long, value_name = "FILE|hrc", default_value = BUILTIN_TASK)]
    pub task: String,
}

impl ModelArgs {
    /// Reads the task and compiles the model. Unknown or inadmissible structures, unreadable or
    /// invalid task files, and models over the memory budget ([`ModelArgs::compile_with_source`])
    /// are input errors (exit status 2).
    pub fn compile(&self) -> Result<Model, CliError> {
        self.compile_with_source().map(|(model, _)| model)
    }

    /// Like [`ModelArgs::compile`], also returning the task source: `hrc` or the task file's text
    /// (what `load_model` of `prfit-server` takes, docs/model.md §9.3). The model must fit the
    /// memory budget ([`check_memory`]).
    pub fn compile_with_source(&self) -> Result<(Model, String), CliError> {
        let (task, source) = load_task(&self.task)?;
        let model =
            Model::compile(&self.structure, task, &source).map_err(|e| CliError::Input(e.to_string()))?;
        if let Some(r) = model.rank_check().filter(|r| r.warning()) {
            crate::warn(&format!(
                "{}: the numeric rank check is inconclusive ({} of {} drawn designs converged at the \
                 task's first IK point); admitted without a full-rank design",
                model.structure(),
                r.converged,
                r.draws
            ));
        }
        check_memory(&model, &self.task)?;
        Ok((model, source))
    }

    /// The task as given, for headings (`hrc` or the file name).
    pub fn task_label(&self) -> &str {
        &self.task
    }
}

/// Reads the task of `--task FILE|hrc` (`arg`): the built-in task for [`BUILTIN_TASK`], otherwise
/// the task file at the path `arg` (docs/model.md §4.5). Returns the task and its source (`hrc` or
/// the file's text, what `load_model` of `prfit-server` takes and what the model id hashes,
/// docs/model.md §9.3). An unreadable or invalid file is an input error (exit status 2).
pub fn load_task(arg: &str) -> Result<(Task, String), CliError> {
    if arg == BUILTIN_TASK {
        return Ok((Task::hrc(), BUILTIN_TASK.to_owned()));
    }
    let text = fs::read_to_string(PathBuf::from(arg))
        .map_err(|e| CliError::Input(format!("cannot read task file `{arg}`: {e}")))?;
    let task = parse_task_file(&text).map_err(|e| CliError::Input(format!("{arg}: {e}")))?;
    Ok((task, text))
}

/// Refuses (input error, exit status 2, naming `task_label`) a model whose workspaces, one per
/// core, do not fit the memory budget of the server's default (half the physical memory,
/// [`MemoryBudget::from_meminfo`]), so that a task with a tiny `ts` or too many reference points
/// is refused before evaluating instead of aborting a worker.
pub fn check_memory(model: &Model, task_label: &str) -> Result<(), CliError> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    MemoryBudget::from_meminfo(fs::read_to_string(MEMINFO_PATH).ok().as_deref())
        .check(Workspace::memory_need(model, threads))
        .map_err(|e| CliError::Input(format!("{task_label}: {e}")))
}
