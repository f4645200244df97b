//! Typed rows of the Pareto tables and of `particles.parquet`, and their column layout
//! (docs/interfaces.md §5).

use prfit_core::evaluation::Model;

use crate::data::{Particle, StructureRun, SynthResult, elbow_signs_text};

/// Physical and normalized value of one objective in one row (`None` = NaN / not reached /
/// not reported by the row's structure).
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectiveValue {
    /// Objective name (`f1`, ...).
    pub name: String,
    /// Physical value (SI units, docs/model.md §5.3), column `<name>_phys`.
    pub phys: Option<f64>,
    /// Normalized value, column `<name>_norm`.
    pub norm: Option<f64>,
}

/// One row of `pareto.csv` / `structures/<NAME>/pareto.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct ParetoRow {
    /// Short structure name (`6-RUS:G6P4`).
    pub structure: String,
    /// Normalized parameters `p1..pn` (`None` beyond the structure's parameter count).
    pub params: Vec<Option<f64>>,
    /// Objectives in [`ParetoTable::objectives`] order.
    pub objectives: Vec<ObjectiveValue>,
    /// Every soft-limit G ≤ 0 (docs/model.md §5.8).
    pub soft_ok: bool,
    /// The physical additions after `soft_ok`.
    pub extra: ParetoExtra,
}

/// The columns after `soft_ok` ([`PARETO_EXTRA_COLUMNS`], docs/interfaces.md §5 "Additions").
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParetoExtra {
    /// Chosen assembly mode (docs/model.md §2.3).
    pub assembly_mode: Option<i32>,
    /// Elbow signs of legs 1..6 as `+`, `-` or `0` ([`crate::data::elbow_signs_text`]).
    pub elbow_signs: Option<String>,
    /// Rated power f5·f6 (W, docs/model.md §5.8): largest actuator torque (Nm) times largest
    /// actuator speed (rad/s); `None` if either is not reported or not reached.
    pub rated_power_w: Option<f64>,
    /// Link outer diameter chosen by the design search (m, docs/model.md §7); `None` if it did not
    /// run (the default section of §3.4 is used).
    pub link_outer_diameter_m: Option<f64>,
    /// Link wall thickness chosen by the design search (m); `None` if it did not run.
    pub link_wall_thickness_m: Option<f64>,
}

/// Names of the columns after `soft_ok`, in file order.
pub const PARETO_EXTRA_COLUMNS: [&str; 5] =
    ["assembly_mode", "elbow_signs", "rated_power_w", "link_outer_diameter_m", "link_wall_thickness_m"];

impl ParetoExtra {
    /// The additions of particle `p` of `run`.
    fn of(run: &StructureRun, p: &Particle) -> Self {
        let phys = |name: &str| {
            run.objectives.iter().position(|o| o.name == name).and_then(|k| p.phys.get(k)).copied()
        };
        let rated_power_w = match (phys("f5"), phys("f6")) {
            (Some(torque), Some(speed)) => value(torque * speed),
            _ => None,
        };
        ParetoExtra {
            assembly_mode: p.assembly_mode.map(i32::from),
            elbow_signs: p.elbow_signs.as_ref().map(elbow_signs_text),
            rated_power_w,
            link_outer_diameter_m: value(p.link_section[0]),
            link_wall_thickness_m: value(p.link_section[1]),
        }
    }
}

/// A Pareto table: header and typed rows.
#[derive(Clone, Debug, PartialEq)]
pub struct ParetoTable {
    /// Number of parameter columns `p1..pn`.
    pub parameters: usize,
    /// Objective names, one `<name>_phys`, `<name>_norm` column pair each.
    pub objectives: Vec<String>,
    /// The rows.
    pub rows: Vec<ParetoRow>,
}

impl ParetoTable {
    /// The header: `structure`, `p1..pn`, `<name>_phys`, `<name>_norm` per objective, `soft_ok`,
    /// then the [`PARETO_EXTRA_COLUMNS`].
    pub fn header(&self) -> Vec<String> {
        let mut h = vec!["structure".to_owned()];
        h.extend(param_columns(self.parameters));
        h.extend(objective_columns(&self.objectives));
        h.push("soft_ok".to_owned());
        h.extend(PARETO_EXTRA_COLUMNS.map(str::to_owned));
        h
    }

    /// Index of the `soft_ok` column of a header written by [`ParetoTable::header`].
    pub(super) fn soft_ok_column(header: &[String]) -> usize {
        header.len().saturating_sub(1 + PARETO_EXTRA_COLUMNS.len())
    }

    /// Parameter count and objective names of a header written by [`ParetoTable::header`].
    pub(super) fn layout_from_header(header: &[String]) -> Result<(usize, Vec<String>), String> {
        let soft_ok = Self::soft_ok_column(header);
        if header.len() < 2 + PARETO_EXTRA_COLUMNS.len()
            || header[0] != "structure"
            || header[soft_ok] != "soft_ok"
            || !header[soft_ok + 1..].iter().eq(PARETO_EXTRA_COLUMNS.iter())
        {
            return Err(format!(
                "header must start with `structure` and end with `soft_ok`, {}: {header:?}",
                PARETO_EXTRA_COLUMNS.join(", ")
            ));
        }
        let inner = &header[1..soft_ok];
        let parameters = inner.iter().zip(param_columns(inner.len())).take_while(|(h, p)| **h == *p).count();
        let rest = &inner[parameters..];
        if !rest.len().is_multiple_of(2) {
            return Err(format!("unpaired objective columns: {rest:?}"));
        }
        let mut objectives = Vec::with_capacity(rest.len() / 2);
        for pair in rest.chunks(2) {
            match (pair[0].strip_suffix("_phys"), pair[1].strip_suffix("_norm")) {
                (Some(a), Some(b)) if a == b => objectives.push(a.to_owned()),
                _ => return Err(format!("expected `<name>_phys`, `<name>_norm`, found {pair:?}")),
            }
        }
        Ok((parameters, objectives))
    }
}

/// One row of `particles.parquet`.
#[derive(Clone, Debug, PartialEq)]
pub struct ParticleRow {
    /// Short structure name.
    pub structure: String,
    /// MOPSO iteration (0 = initial swarm).
    pub iteration: i32,
    /// Normalized parameters `p1..pN` (`None` beyond the structure's parameter count).
    pub params: Vec<Option<f64>>,
    /// Scalar fitness (docs/model.md §5.2).
    pub fval: f64,
    /// Stage name (docs/model.md §5.2).
    pub stage: String,
    /// Stage code (docs/model.md §5.2).
    pub stage_code: i32,
    /// Chosen assembly mode, if any (docs/model.md §2.3).
    pub assembly_mode: Option<i32>,
    /// Elbow signs of the chosen mode as `+`, `-`, `0` per leg, if any (`None` in files written
    /// before the column existed).
    pub elbow_signs: Option<String>,
    /// Objectives in file column order.
    pub objectives: Vec<ObjectiveValue>,
    /// Stage `valid`.
    pub valid: bool,
    /// Every soft-limit G ≤ 0.
    pub soft_ok: bool,
}

/// `p1..pn`.
pub(super) fn param_columns(n: usize) -> impl Iterator<Item = String> {
    (1..=n).map(|j| format!("p{j}"))
}

/// `<name>_phys`, `<name>_norm` per objective.
pub(super) fn objective_columns(names: &[String]) -> impl Iterator<Item = String> + '_ {
    names.iter().flat_map(|n| [format!("{n}_phys"), format!("{n}_norm")])
}

/// `v`, or `None` for NaN (an empty field / NULL).
pub(super) fn value(v: f64) -> Option<f64> {
    (!v.is_nan()).then_some(v)
}

/// Parameter columns needed for `runs`: the largest parameter count.
pub(super) fn param_count<'a>(runs: impl Iterator<Item = &'a StructureRun>) -> usize {
    runs.map(|r| r.particles.iter().map(|p| p.params.len()).fold(r.parameters.len(), usize::max))
        .max()
        .unwrap_or(0)
}

/// Objective names of `runs` in order of first appearance.
pub(super) fn objective_names<'a>(runs: impl Iterator<Item = &'a StructureRun>) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for o in runs.flat_map(|r| &r.objectives) {
        if !names.contains(&o.name) {
            names.push(o.name.clone());
        }
    }
    names
}

/// For each of `names`: its index in `run.objectives`, if reported.
pub(super) fn objective_indices(run: &StructureRun, names: &[String]) -> Vec<Option<usize>> {
    names.iter().map(|n| run.objectives.iter().position(|o| o.name == *n)).collect()
}

/// Parameters padded to `n` columns.
pub(super) fn padded_params(p: &Particle, n: usize) -> Vec<Option<f64>> {
    (0..n).map(|j| p.params.get(j).copied().and_then(value)).collect()
}

/// The objective values of `p` for columns mapped by `indices` (from [`objective_indices`]).
pub(super) fn objective_values(
    p: &Particle,
    names: &[String],
    indices: &[Option<usize>],
) -> Vec<ObjectiveValue> {
    names
        .iter()
        .zip(indices)
        .map(|(name, &k)| ObjectiveValue {
            name: name.clone(),
            phys: k.and_then(|k| p.phys.get(k)).copied().and_then(value),
            norm: k.and_then(|k| p.norm.get(k)).copied().and_then(value),
        })
        .collect()
}

/// The Pareto table of `members` (`(structure, particle)`, in range). Its columns cover
/// structure `only`, or every structure of the run if `None` (the combined table).
pub(super) fn pareto_table(
    result: &SynthResult,
    only: Option<usize>,
    members: &[(usize, usize)],
) -> ParetoTable {
    let layout_runs = || result.structures.iter().enumerate().filter(|(s, _)| only.is_none_or(|o| o == *s));
    let parameters = param_count(layout_runs().map(|(_, r)| r));
    let objectives = objective_names(layout_runs().map(|(_, r)| r));
    let indices: Vec<Vec<Option<usize>>> =
        result.structures.iter().map(|r| objective_indices(r, &objectives)).collect();
    let rows = members
        .iter()
        .map(|&(s, i)| {
            let run = &result.structures[s];
            let p = &run.particles[i];
            ParetoRow {
                structure: run.name.clone(),
                params: padded_params(p, parameters),
                objectives: objective_values(p, &objectives, &indices[s]),
                soft_ok: p.soft_ok(&run.constraints),
                extra: ParetoExtra::of(run, p),
            }
        })
        .collect();
    ParetoTable { parameters, objectives, rows }
}

/// `structures/<NAME>/parameters.csv` (docs/interfaces.md §5 "Additions"): per Pareto member the
/// normalized parameters under their `prfit layout` names, then their physical values
/// (`<name>_m`, `<name>_deg`; [`super::design::physical_values`]).
#[derive(Clone, Debug, PartialEq)]
pub struct ParametersTable {
    /// Column names: the layout names, then the physical columns (none without a model).
    pub columns: Vec<String>,
    /// One row per Pareto member, in `pareto.csv` order; `None` = empty field.
    pub rows: Vec<Vec<Option<f64>>>,
}

/// The parameters table of structure `run` with the physical values of `model` (the structure's
/// model, [`super::design::models`]; without it the normalized columns only).
pub(super) fn parameters_table(run: &StructureRun, model: Option<&Model>) -> ParametersTable {
    let n = run.parameters.len();
    let mut columns: Vec<String> = run.parameters.iter().map(|p| p.name.clone()).collect();
    let physical = model.map(super::design::physical_columns).unwrap_or_default();
    columns.extend(physical.iter().cloned());
    let rows = run
        .pareto
        .iter()
        .map(|&i| {
            let p = &run.particles[i];
            let mut row = padded_params(p, n);
            if let Some(m) = model {
                match super::design::physical_values(m, &p.params) {
                    Some(values) => row.extend(values.iter().map(|v| value(v.value))),
                    None => row.extend(physical.iter().map(|_| None)),
                }
            }
            row
        })
        .collect();
    ParametersTable { columns, rows }
}
