//! `--structure NAME [--task FILE|hrc]`: the model selection shared by `prfit eval` and
//! `prfit layout` (docs/interfaces.md §3).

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
    /// (what `load_model` of `prfit-server` takes, docs/model.md §9.3).
    ///
    /// The model must fit the memory budget of the server's default (half the physical memory,
    /// [`MemoryBudget::from_meminfo`]) with one workspace per core, so that a task with a tiny
    /// `ts` or too many reference points is refused here instead of aborting a worker.
    pub fn compile_with_source(&self) -> Result<(Model, String), CliError> {
        let (task, source) = if self.task == BUILTIN_TASK {
            (Task::hrc(), BUILTIN_TASK.to_owned())
        } else {
            let path = PathBuf::from(&self.task);
            let text = fs::read_to_string(&path)
                .map_err(|e| CliError::Input(format!("cannot read task file `{}`: {e}", self.task)))?;
            let task = parse_task_file(&text).map_err(|e| CliError::Input(format!("{}: {e}", self.task)))?;
            (task, text)
        };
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
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        MemoryBudget::from_meminfo(fs::read_to_string(MEMINFO_PATH).ok().as_deref())
            .check(Workspace::memory_need(&model, threads))
            .map_err(|e| CliError::Input(format!("{}: {e}", self.task)))?;
        Ok((model, source))
    }

    /// The task as given, for headings (`hrc` or the file name).
    pub fn task_label(&self) -> &str {
        &self.task
    }
}
