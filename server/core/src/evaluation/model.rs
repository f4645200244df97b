//! A compiled model: one structure for one task (docs/model.md §0.2 glossary, §10.2 rule 1).
//!
//! Compiling resolves the structure in the catalog, checks its admission (§1.6: the catalog's
//! rules, then the numeric rank check for a row of unknown rank), builds the parameter layout
//! (§1.7) and the output record layout (§5.7, §9.3). A `Model` is immutable
//! and shared by all threads; per-thread scratch lives in a [`super::Workspace`].

use std::fmt;

use crate::kinematics::rank_check::{RANK_RATIO_LIMIT, RankCheckReport, numeric_rank_check};
use crate::robot::Structure;
use crate::robot::catalog::{Admission, Catalog, CatalogEntry, CatalogError};
use crate::robot::params::{LayoutError, ParameterLayout};
use crate::task::{Constraint, ConstraintInfo, Objective, Task};

/// Head fields and trailing extras of every record (docs/model.md §5.7, §9.3), defined with the wire
/// layout in `prfit-vocab`.
pub use prfit_vocab::{RECORD_EXTRA_UNITS, RECORD_EXTRAS, RECORD_HEAD};

/// Names and order of the per-particle output values (docs/model.md §5.7, §9.3):
/// `[fval, stage_code, assembly_mode, eval_us, obj_norm[n_obj], obj_phys[n_obj], g[n_con], extras[8]]`
/// ([`RECORD_EXTRAS`]: link section and elbow signs).
#[derive(Clone, Debug, PartialEq)]
pub struct RecordLayout {
    /// Reported objectives: f1..f6, then the enabled reference objectives in task order.
    pub objectives: Vec<Objective>,
    /// Which reported objectives enter the aggregate and the mode selection, with their weights
    /// (`0` = reported only).
    pub weights: Vec<f64>,
    /// Reported constraints with their limits and hard flags (docs/model.md §5.4).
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

    /// The flat wire layout of these records: the counts and the [`RECORD_EXTRAS`], with the
    /// offset of every block (docs/model.md §9.3).
    pub fn wire(&self) -> prfit_vocab::RecordLayout {
        // At most 14 objectives and `Constraint::ALL.len()` constraints: the casts are exact.
        prfit_vocab::RecordLayout::new(self.n_objectives() as u32, self.n_constraints() as u32)
            .with_extras(RECORD_EXTRAS.len() as u32)
    }

    /// Values per particle.
    pub fn width(&self) -> usize {
        self.wire().width()
    }

    /// Position of a constraint in the record's constraint block, if reported.
    pub fn constraint_index(&self, c: Constraint) -> Option<usize> {
        self.constraints.iter().position(|i| i.constraint == c)
    }
}

/// Why a model could not be compiled.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// Unknown or inadmissible structure (docs/model.md §1.6).
    #[error(transparent)]
    Structure(#[from] CatalogError),
    /// The parameter settings of the task do not fit the structure.
    #[error(transparent)]
    Layout(#[from] LayoutError),
    /// The numeric rank check rejected a catalog row of unknown rank (docs/model.md §1.6).
    #[error(
        "structure {structure} ({catalog_name}) is rank-deficient (numeric rank check, §1.6): \
         σ_min/σ_max(J_qa_x) < {RANK_RATIO_LIMIT:e} in all {} converged designs ({} drawn, best {:.1e}) at \
         the task's first IK point",
        report.converged,
        report.draws,
        report.best_ratio
    )]
    RankDeficient {
        /// Short name.
        structure: String,
        /// Catalog name.
        catalog_name: String,
        /// The check's verdict and statistics.
        report: RankCheckReport,
    },
}

/// One structure compiled for one task.
#[derive(Clone, Debug)]
pub struct Model {
    structure: Structure,
    entry: CatalogEntry,
    task: Task,
    layout: ParameterLayout,
    record: RecordLayout,
    rank_check: Option<RankCheckReport>,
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
        let rank_check = Self::admit(&entry, &task)?;
        let layout = ParameterLayout::new(structure, &entry.fixed_alphas, task.parameters())?;
        let record = RecordLayout::new(&task);
        let id = model_id(&structure, task_source);
        Ok(Model { structure, entry, task, layout, record, rank_check, id })
    }

    /// Admission of the catalog row `entry` for `task` (docs/model.md §1.6), as [`Model::compile`]
    /// applies it: the catalog's rules ([`CatalogEntry::admission`]), then, for a row of
    /// unknown rank, the [`numeric_rank_check`] under the task's parameter settings at its first
    /// IK point (its first reference point if it has any). `Ok(None)` for a row of known full rank,
    /// `Ok(Some(report))` when the check admitted the row ([`RankCheckReport::warning`]: too
    /// few designs converged to decide).
    ///
    /// Deterministic (the check's designs are seeded from the catalog name). The check costs
    /// tens of milliseconds and runs on every call for a row of unknown rank (only
    /// `6-RURU:G5P1` in the built-in catalog); rows of known rank cost nothing beyond the catalog
    /// rules.
    pub fn admit(entry: &CatalogEntry, task: &Task) -> Result<Option<RankCheckReport>, ModelError> {
        if entry.admission()? == Admission::Admitted {
            return Ok(None);
        }
        // A valid task always has an IK point.
        let x = task.ik_points().first().copied().unwrap_or_default();
        let report = numeric_rank_check(entry, task.parameters(), &x)?;
        if !report.admitted() {
            return Err(ModelError::RankDeficient {
                structure: entry.structure.to_string(),
                catalog_name: entry.name.clone(),
                report,
            });
        }
        Ok(Some(report))
    }

    /// The structure (with the mirror option).
    pub fn structure(&self) -> Structure {
        self.structure
    }

    /// Its catalog row.
    pub fn catalog_entry(&self) -> &CatalogEntry {
        &self.entry
    }

    /// The numeric rank check that admitted the structure (docs/model.md §1.6), `None` for a catalog
    /// row of known full rank.
    pub fn rank_check(&self) -> Option<&RankCheckReport> {
        self.rank_check.as_ref()
    }

    /// The task.
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// The normalized parameter vector layout (docs/model.md §1.7).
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

    /// FNV-1a-64 of the canonical model description, stable across restarts (docs/model.md §9.3).
    pub fn id(&self) -> u64 {
        self.id
    }
}

/// FNV-1a-64 of `"<short name>\n<task source>"` ([`prfit_vocab::model_id`]).
fn model_id(structure: &Structure, task_source: &str) -> u64 {
    prfit_vocab::model_id(&structure.short_name(), task_source)
}

impl fmt::Display for Model {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({}) [{:016x}]", self.structure, self.entry.name, self.id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::rank_check::{RANK_CHECK_SAMPLES, RankVerdict};

    #[test]
    fn compile_refuses_the_rank_deficient_row_of_unknown_rank() {
        for name in ["6-RURU:G5P1", "P6RRRRRR5V2G5P1A1"] {
            let e = Model::compile(name, Task::hrc(), "hrc").unwrap_err();
            let ModelError::RankDeficient { structure, catalog_name, report } = &e else { panic!("{e:?}") };
            assert_eq!((structure.as_str(), catalog_name.as_str()), ("6-RURU:G5P1", "P6RRRRRR5V2G5P1A1"));
            assert_eq!((report.verdict, report.converged), (RankVerdict::Deficient, RANK_CHECK_SAMPLES));
            let msg = e.to_string();
            assert!(
                msg.starts_with(
                    "structure 6-RURU:G5P1 (P6RRRRRR5V2G5P1A1) is rank-deficient (numeric rank check"
                ) && msg.contains(&format!("all {RANK_CHECK_SAMPLES} converged designs")),
                "{msg}"
            );
        }
    }

    #[test]
    fn compile_admits_rows_of_known_rank_without_the_check() {
        for name in ["6-RURU:G5P5", "6-RUS:G6P4:mirror"] {
            let model = Model::compile(name, Task::hrc(), "hrc").unwrap();
            assert_eq!(model.rank_check(), None, "{name}");
            assert_eq!(Model::admit(model.catalog_entry(), model.task()), Ok(None));
        }
        // Catalog rules first: a structurally deficient row never reaches the numeric check.
        let e = Model::compile("6-RURU:G5P4", Task::hrc(), "hrc").unwrap_err();
        assert!(matches!(e, ModelError::Structure(CatalogError::RankDeficient { .. })), "{e:?}");
    }
}

#[cfg(test)]
mod layout_tests {
    use super::*;
    use crate::evaluation::testing::{VALID, custom_model, hrc_model};
    use crate::task::ObjectiveSettings;

    /// Record width `4 + 2·n_obj + n_con + 2` with the reported objectives f1..f6 first, then the
    /// enabled reference objectives in task order, weights 0 for the reported-only ones.
    #[test]
    fn record_and_parameter_layout_widths() {
        let model = hrc_model();
        assert_eq!(model.dimension(), VALID[0].len());
        let record = model.record();
        assert_eq!(record.objectives, Objective::PAPER);
        assert_eq!(record.weights, [1.0; 6]);
        let n_con = record.n_constraints();
        assert_eq!(n_con, model.task().constraints().len());
        assert_eq!(record.width(), 4 + 2 * 6 + n_con + 8);
        let mass = custom_model(|d| {
            d.objectives = ObjectiveSettings {
                list: vec![Objective::Mass, Objective::F2],
                weights: vec![2.0, 3.0],
                ..ObjectiveSettings::with_equal_weights(vec![])
            }
        });
        let r = mass.record();
        assert_eq!(r.n_objectives(), 7);
        assert_eq!(r.objectives[6], Objective::Mass);
        assert_eq!(r.weights, [0.0, 3.0, 0.0, 0.0, 0.0, 0.0, 2.0]);
        assert_eq!(r.width(), 4 + 2 * 7 + r.n_constraints() + 8);
        assert_eq!(RECORD_HEAD.len() + RECORD_EXTRAS.len(), 12);
    }

    #[test]
    fn model_id_follows_structure_and_task_source() {
        let a = Model::compile("6-RUS:G6P4", Task::hrc(), "hrc").unwrap();
        let b = Model::compile("6-RUS:G6P4", Task::hrc(), "hrc ").unwrap();
        let c = Model::compile("6-RUS:G6P4:mirror", Task::hrc(), "hrc").unwrap();
        assert_eq!(a.id(), hrc_model().id());
        assert!(a.id() != b.id() && a.id() != c.id());
        assert!(a.to_string().contains(&format!("{:016x}", a.id())));
        assert!(matches!(Model::compile("6-XYZ:G6P4", Task::hrc(), "hrc"), Err(ModelError::Structure(_))));
    }
}
