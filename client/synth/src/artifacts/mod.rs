//! The results folder of `prfit synth` (docs/interfaces.md §5, docs/model.md §5.8): `summary.json`,
//! `pareto.csv`, `structures/<NAME>/pareto.csv`, `structures/<NAME>/parameters.csv`,
//! `particles.parquet`, `designs/<label>.toml` and `report.html`, plus the Parquet twins of the
//! Pareto tables. The figures themselves are drawn by [`crate::figures`]; the report only
//! references them.
//!
//! Every file is a pure function of the [`SynthResult`] (no timestamps, no evaluation times), so a
//! seeded run reproduces its artifacts byte for byte.

mod csv_io;
pub mod design;
mod parquet_io;
mod report;
mod summary;
mod table;

use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::data::{Figure, SelectedDesign, SynthResult};
use crate::run::SynthTask;

pub use csv_io::{read_parameters_csv, read_pareto_csv};
pub use parquet_io::{read_pareto_parquet, read_particles_parquet};
pub use table::{
    ObjectiveValue, PARETO_EXTRA_COLUMNS, ParametersTable, ParetoExtra, ParetoRow, ParetoTable, ParticleRow,
};

/// Rows per Parquet row group.
pub const ROW_GROUP_ROWS: usize = 65_536;

/// Failure to write or read an artifact.
#[derive(Debug, thiserror::Error)]
pub enum ArtifactError {
    /// A file or directory could not be created, written or read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A CSV file could not be written or parsed.
    #[error("{}: CSV: {source}", path.display())]
    Csv {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: ::csv::Error,
    },
    /// A Parquet file could not be written or read.
    #[error("{}: Parquet: {source}", path.display())]
    Parquet {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: ::parquet::errors::ParquetError,
    },
    /// `summary.json` could not be serialized.
    #[error("{}: JSON: {source}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: serde_json::Error,
    },
    /// A file read back does not have the layout of docs/interfaces.md §5.
    #[error("{}: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The result cannot be written as is (index out of range, unusable name).
    #[error("inconsistent result: {0}")]
    Inconsistent(String),
}

impl ArtifactError {
    fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| Self::Io { path: path.to_owned(), source }
    }

    fn format(path: &Path, message: impl Into<String>) -> Self {
        Self::Format { path: path.to_owned(), message: message.into() }
    }
}

/// Writes every artifact of docs/interfaces.md §5 except the figures into `dir` (created if needed):
/// `summary.json`, `pareto.csv`/`.parquet` (combined non-dominated set),
/// `structures/<NAME>/pareto.csv`/`.parquet` (each structure's Pareto set) and `parameters.csv`
/// (its named parameters and their physical values), `particles.parquet` (every evaluated
/// particle), `designs/<label>.toml` (each design of `designs` as a robot file) and
/// `report.html` (referencing `figures/<stem>.svg` of `figures`). The physical values and robot
/// files come from the structures' models on `task`, the run's task; a design that cannot be
/// exported as a robot gets no file and the report says why.
pub fn write_artifacts(
    result: &SynthResult,
    designs: &[SelectedDesign],
    figures: &[Figure],
    task: &SynthTask,
    dir: &Path,
) -> Result<(), ArtifactError> {
    check(result, designs)?;
    if result.settings.task_id != task.id() {
        return Err(ArtifactError::Inconsistent(format!(
            "the results are of task id {}, the task given has id {}",
            result.settings.task_id,
            task.id()
        )));
    }
    fs::create_dir_all(dir).map_err(ArtifactError::io(dir))?;
    let models = design::models(result, task);

    summary::write(result, designs, &dir.join("summary.json"))?;

    let combined = table::pareto_table(result, None, &result.combined_pareto);
    csv_io::write_pareto_csv(&combined, &dir.join("pareto.csv"))?;
    parquet_io::write_pareto_parquet(&combined, &dir.join("pareto.parquet"))?;

    for (s, run) in result.structures.iter().enumerate() {
        let sub = dir.join("structures").join(&run.name);
        fs::create_dir_all(&sub).map_err(ArtifactError::io(&sub))?;
        let members: Vec<(usize, usize)> = run.pareto.iter().map(|&i| (s, i)).collect();
        let own = table::pareto_table(result, Some(s), &members);
        csv_io::write_pareto_csv(&own, &sub.join("pareto.csv"))?;
        parquet_io::write_pareto_parquet(&own, &sub.join("pareto.parquet"))?;
        let parameters = table::parameters_table(run, models[s].as_ref());
        csv_io::write_parameters_csv(&parameters, &sub.join("parameters.csv"))?;
    }

    parquet_io::write_particles_parquet(result, &dir.join("particles.parquet"))?;

    let sheets = design::sheets(result, designs, &models);
    let designs_dir = dir.join("designs");
    fs::create_dir_all(&designs_dir).map_err(ArtifactError::io(&designs_dir))?;
    for sheet in &sheets {
        if let Ok((_, text)) = &sheet.robot {
            write_file(&designs_dir.join(format!("{}.toml", sheet.design.label)), text.as_bytes())?;
        }
    }

    let html = report::render(result, designs, figures, &sheets);
    write_file(&dir.join("report.html"), html.as_bytes())
}

/// Whether `name` can be used as a file or directory name as it is (not empty, not `.`/`..`, no
/// path separators).
fn usable_name(name: &str) -> bool {
    !(name.is_empty() || name == "." || name == ".." || name.contains(['/', '\\', '\0']))
}

/// Rejects results whose indices are out of range or whose structure names or design labels
/// cannot be used as directory or file names (empty, `.`/`..`, path separators, duplicates).
fn check(result: &SynthResult, designs: &[SelectedDesign]) -> Result<(), ArtifactError> {
    let in_range = |(s, i): (usize, usize)| result.structures.get(s).is_some_and(|r| i < r.particles.len());
    for (s, run) in result.structures.iter().enumerate() {
        let name = run.name.as_str();
        if !usable_name(name) {
            return Err(ArtifactError::Inconsistent(format!(
                "structure name {name:?} is not a directory name"
            )));
        }
        if result.structures[..s].iter().any(|r| r.name == run.name) {
            return Err(ArtifactError::Inconsistent(format!("structure name {name:?} occurs twice")));
        }
        if let Some(&i) = run.pareto.iter().find(|&&i| i >= run.particles.len()) {
            return Err(ArtifactError::Inconsistent(format!("{name}: Pareto member {i} out of range")));
        }
    }
    if let Some(m) = result.combined_pareto.iter().find(|&&m| !in_range(m)) {
        return Err(ArtifactError::Inconsistent(format!("combined Pareto member {m:?} out of range")));
    }
    if let Some(d) = designs.iter().find(|d| !in_range(d.member)) {
        return Err(ArtifactError::Inconsistent(format!(
            "design {:?}: member {:?} out of range",
            d.label, d.member
        )));
    }
    for (k, d) in designs.iter().enumerate() {
        if !usable_name(&d.label) {
            return Err(ArtifactError::Inconsistent(format!(
                "design label {:?} is not a file name",
                d.label
            )));
        }
        if designs[..k].iter().any(|e| e.label == d.label) {
            return Err(ArtifactError::Inconsistent(format!("design label {:?} occurs twice", d.label)));
        }
    }
    Ok(())
}

/// Writes `bytes` to `path` (replacing it).
fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ArtifactError> {
    let file = fs::File::create(path).map_err(ArtifactError::io(path))?;
    let mut w = BufWriter::new(file);
    w.write_all(bytes).and_then(|()| w.flush()).map_err(ArtifactError::io(path))
}

#[cfg(test)]
mod tests;
