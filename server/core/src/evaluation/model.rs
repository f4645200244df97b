//! A compiled model: one structure for one task (SPEC.md §0.2 glossary, §10.2 rule 1).
//!
//! Compiling resolves the structure in the catalog, checks its admission (§1.6), builds the
//! parameter layout (§1.7) and the output record layout (§5.7, §9.3). A `Model` is immutable
//! and shared by all threads; per-thread scratch lives in a [`super::Workspace`].

use std::fmt;

use super::Workspace;
use crate::math::Fnv1a64;
use crate::memory::MemoryNeed;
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

    /// Memory this model needs for `threads` evaluation threads (SPEC.md §10.2 rule 1): one
    /// [`super::Workspace`] per thread ([`super::Workspace::bytes_for`]) plus the model with its
    /// task. Check it with [`crate::memory::MemoryBudget::check`] before evaluating.
    pub fn memory_need(&self, threads: usize) -> MemoryNeed {
        MemoryNeed {
            threads,
            samples: self.task.trajectory().map_or(0, |t| t.len()),
            ik_points: self.task.ik_points().len(),
            workspace_bytes: Workspace::bytes_for(&self.task),
            model_bytes: size_of::<Model>() as u64 + self.task.heap_bytes(),
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::memory::MemoryBudget;
    use crate::task::{HRC_TASK_TOML, parse_task_file};

    /// `6-RUS:G6P4` on the HRC task sampled every `ts` seconds.
    fn hrc_model(ts: &str) -> Model {
        let text = HRC_TASK_TOML.replacen("ts = 0.01\n", &format!("ts = {ts}\n"), 1);
        assert!(HRC_TASK_TOML.contains("ts = 0.01\n"));
        Model::compile("6-RUS:G6P4", parse_task_file(&text).unwrap(), &text).unwrap()
    }

    #[test]
    fn budget_grows_linearly_in_samples_and_threads() {
        let needs: Vec<MemoryNeed> =
            ["0.01", "0.005", "0.001"].iter().map(|ts| hrc_model(ts).memory_need(1)).collect();
        let (m, w): (Vec<i128>, Vec<i128>) =
            needs.iter().map(|n| (n.samples as i128, n.workspace_bytes as i128)).unzip();
        assert_eq!(m[0], 561, "SPEC.md §4.4 sample count");
        assert!(m[0] < m[1] && m[1] < m[2]);
        // w(M) = a + b·M once M exceeds the IK point count: equal slopes between the three tasks.
        assert_eq!((w[1] - w[0]) * (m[2] - m[1]), (w[2] - w[1]) * (m[1] - m[0]));
        let per_sample = (w[1] - w[0]) / (m[1] - m[0]);
        assert!(per_sample > 5_000, "{per_sample} bytes per sample");
        let model = hrc_model("0.01");
        let one = model.memory_need(1);
        for threads in [2, 3, 8] {
            let need = model.memory_need(threads);
            assert_eq!(need.total() - one.total(), (threads as u64 - 1) * one.workspace_bytes);
        }
        assert!(one.model_bytes > 561 * 100 && one.model_bytes < one.workspace_bytes);
    }

    #[test]
    fn small_task_fits_and_huge_task_is_refused_with_the_numbers() {
        let small = hrc_model("0.01").memory_need(2);
        MemoryBudget::new(64 << 20).check(small).unwrap();
        let huge = hrc_model("1e-5").memory_need(2);
        assert!(huge.samples > 500_000, "{huge:?}");
        let e = MemoryBudget::new(1 << 30).check(huge).unwrap_err();
        assert_eq!(e.need, huge);
        let text = e.to_string();
        for part in
            [format!("{} trajectory samples", huge.samples), "2 threads".into(), "limit 1.1 GB".into()]
        {
            assert!(text.contains(&part), "{part:?} missing in {text}");
        }
    }

    #[test]
    fn workspace_buffers_match_the_formula() {
        // The sample-sized stores dominate: their capacities are what the formula charges.
        let model = hrc_model("0.001");
        let ws = Workspace::new(&model);
        let need = model.memory_need(1);
        let n = need.samples;
        assert_eq!((ws.samples.q.capacity(), ws.design.cuts.capacity(), ws.trajectory.capacity()), (n, n, n));
        assert_eq!(
            ws.ref_geometry.pair_distance.capacity(),
            need.ik_points * crate::collision::MAX_PAIRS * 4
        );
        let sample_bytes = 3 * bytes_of_slice(&ws.samples.q)
            + bytes_of_slice(&ws.design.cuts)
            + bytes_of_slice(&ws.design.tau)
            + bytes_of_slice(&ws.design.mass)
            + bytes_of_slice(&ws.trajectory);
        assert!(
            sample_bytes < need.workspace_bytes && need.workspace_bytes < sample_bytes + (4 << 20),
            "{need:?}"
        );
    }

    fn bytes_of_slice<T>(v: &Vec<T>) -> u64 {
        crate::memory::bytes_of::<T>(v.capacity())
    }
}
