//! A compiled model: one structure for one task (SPEC.md §0.2 glossary, §10.2 rule 1).
//!
//! Compiling resolves the structure in the catalog, checks its admission (§1.6), builds the
//! parameter layout (§1.7) and the output record layout (§5.7, §9.3). A `Model` is immutable
//! and shared by all threads; per-thread scratch lives in a [`super::Workspace`].

use std::fmt;

use crate::math::Fnv1a64;
use crate::robot::Structure;
use crate::robot::catalog::{Catalog, CatalogEntry, CatalogError};
use crate::robot::params::{LayoutError, ParameterLayout};
use crate::task::{Constraint, ConstraintInfo, Objective, Task};

/// Trailing physical values of every record after the constraint values: the link section chosen
/// by the design optimization of SPEC.md §7 (m; `null` when it did not run).
pub const RECORD_EXTRAS: [&str; 2] = ["link_outer_diameter", "link_wall_thickness"];

/// Leading fields of every record: `fval`, `stage_code`, `assembly_mode`, `eval_us` (SPEC.md §9.3).
pub const RECORD_HEAD: [&str; 4] = ["fval", "stage_code", "assembly_mode", "eval_us"];

/// Names and order of the per-particle output values (SPEC.md §5.7, §9.3):
/// `[fval, stage_code, assembly_mode, eval_us, obj_norm[n_obj], obj_phys[n_obj], g[n_con], extras[2]]`.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordLayout {
    /// Reported objectives: f1..f6, then the enabled reference objectives in task order.
    pub objectives: Vec<Objective>,
    /// Which reported objectives enter the aggregate and the mode selection, with their weights
    /// (`0` = reported only).
    pub weights: Vec<f64>,
    /// Reported constraints with their limits and hard flags (SPEC.md §5.4).
    pub constraints: Vec<ConstraintInfo>,
}

impl RecordLayout {
    fn new(task: &Task) -> Self {
        let settings = task.objectives();
        let mut objectives: Vec<Objective> = Objective::PAPER.to_vec();
        for o in &settings.list {
            if !objectives.contains(o) {
                objectives.push(*o);
            }
        }
        let weights = objectives
            .iter()
            .map(|o| settings.list.iter().position(|e| e == o).map_or(0.0, |k| settings.weights[k]))
            .collect();
        RecordLayout { objectives, weights, constraints: task.constraints() }
    }

    /// Number of reported objectives.
    pub fn n_objectives(&self) -> usize {
        self.objectives.len()
    }

    /// Number of reported constraints.
    pub fn n_constraints(&self) -> usize {
        self.constraints.len()
    }

    /// Values per particle.
    pub fn width(&self) -> usize {
        RECORD_HEAD.len() + 2 * self.n_objectives() + self.n_constraints() + RECORD_EXTRAS.len()
    }

    /// Position of a constraint in the record's constraint block, if reported.
    pub fn constraint_index(&self, c: Constraint) -> Option<usize> {
        self.constraints.iter().position(|i| i.constraint == c)
    }
}

/// Why a model could not be compiled.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// Unknown or inadmissible structure (SPEC.md §1.6).
    #[error(transparent)]
    Structure(#[from] CatalogError),
    /// The parameter settings of the task do not fit the structure.
    #[error(transparent)]
    Layout(#[from] LayoutError),
    /// The numeric rank check rejected the structure (SPEC.md §1.6).
    #[error("structure {0} is rank-deficient (numeric rank check)")]
    RankDeficient(String),
}

/// One structure compiled for one task.
#[derive(Clone, Debug)]
pub struct Model {
    structure: Structure,
    entry: CatalogEntry,
    task: Task,
    layout: ParameterLayout,
    record: RecordLayout,
    id: u64,
}

impl Model {
    /// Compiles `structure` (short name `6-RUS:G6P4[:mirror]` or catalog name) for `task`.
    /// `task_source` is the canonical text of the task (the TOML text, or `hrc` for the built-in
    /// task); with the canonical structure name it determines [`Model::id`].
    pub fn compile(structure: &str, task: Task, task_source: &str) -> Result<Model, ModelError> {
        let catalog = Catalog::builtin();
        let (entry, structure) = catalog.resolve_structure(structure)?;
        let entry = entry.clone();
        entry.admission()?;
        let layout = ParameterLayout::new(structure, &entry.fixed_alphas, task.parameters())?;
        let record = RecordLayout::new(&task);
        let id = model_id(&structure, task_source);
        Ok(Model { structure, entry, task, layout, record, id })
    }

    /// The structure (with the mirror option).
    pub fn structure(&self) -> Structure {
        self.structure
    }

    /// Its catalog row.
    pub fn catalog_entry(&self) -> &CatalogEntry {
        &self.entry
    }

    /// The task.
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// The normalized parameter vector layout (SPEC.md §1.7).
    pub fn layout(&self) -> &ParameterLayout {
        &self.layout
    }

    /// Dimension of the parameter vector.
    pub fn dimension(&self) -> usize {
        self.layout.len()
    }

    /// The output record layout.
    pub fn record(&self) -> &RecordLayout {
        &self.record
    }

    /// FNV-1a-64 of the canonical model description, stable across restarts (SPEC.md §9.3).
    pub fn id(&self) -> u64 {
        self.id
    }
}

/// FNV-1a-64 of `"<short name>\n<task source>"`.
fn model_id(structure: &Structure, task_source: &str) -> u64 {
    Fnv1a64::new()
        .write(structure.short_name().as_bytes())
        .write(b"\n")
        .write(task_source.as_bytes())
        .finish()
}

impl fmt::Display for Model {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({}) [{:016x}]", self.structure, self.entry.name, self.id)
    }
}
