//! `summary.json` (docs/interfaces.md §5): run settings and per-structure statistics, in a fixed key
//! order (struct field order; maps keep record order).

use std::path::Path;

use prfit_core::evaluation::Stage;
use serde::{Serialize, Serializer};

use super::ArtifactError;
use super::table::value;
use crate::data::{SelectedDesign, StructureRun, SynthResult, SynthSettings};

/// Best value of one objective over a structure's valid particles (`None` if there is none).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Best {
    /// Best physical value (largest for maximized objectives, else smallest), NaN skipped.
    pub phys: Option<f64>,
    /// Smallest normalized value, NaN skipped.
    pub norm: Option<f64>,
}

/// [`Best`] per objective of `run` ([`StructureRun::objectives`] order). Physical and normalized
/// bests are taken independently (f1 without a qualifying point has physical NaN, normalized 0).
pub(super) fn best_values(run: &StructureRun) -> Vec<Best> {
    let valid: Vec<_> = run.particles.iter().filter(|p| p.is_valid()).collect();
    run.objectives
        .iter()
        .enumerate()
        .map(|(k, o)| {
            let phys = valid.iter().filter_map(|p| p.phys.get(k).copied().and_then(value));
            let norm = valid.iter().filter_map(|p| p.norm.get(k).copied().and_then(value));
            Best {
                phys: phys.reduce(|a, b| if o.maximize { a.max(b) } else { a.min(b) }),
                norm: norm.reduce(f64::min),
            }
        })
        .collect()
}

/// Particles per stage of `run`, ascending stage code, stages that occur only.
pub(super) fn stage_histogram(run: &StructureRun) -> Vec<(Stage, usize)> {
    let mut counts = [0usize; Stage::ALL.len()];
    for p in &run.particles {
        if let Some(k) = Stage::ALL.iter().position(|&s| s == p.stage) {
            counts[k] += 1;
        }
    }
    Stage::ALL.iter().zip(counts).filter(|&(_, n)| n > 0).map(|(&s, n)| (s, n)).collect()
}

/// A JSON number; `null` for none, the strings `inf`/`-inf` for infinities (as in the checkpoint).
#[derive(Clone, Copy)]
struct Num(Option<f64>);

impl Serialize for Num {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.0 {
            Some(v) => crate::data::json_f64::serialize(&v, s),
            None => s.serialize_none(),
        }
    }
}

/// A JSON object with the keys in the given order.
struct OrderedMap<K, V>(Vec<(K, V)>);

impl<K: Serialize, V: Serialize> Serialize for OrderedMap<K, V> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_map(self.0.iter().map(|(k, v)| (k, v)))
    }
}

#[derive(Serialize)]
struct Summary<'a> {
    settings: &'a SynthSettings,
    wall_s: Num,
    time_limited: bool,
    evaluations: usize,
    structures: Vec<StructureSummary<'a>>,
    combined_pareto_size: usize,
    selected_designs: Vec<DesignSummary<'a>>,
}

#[derive(Serialize)]
struct StructureSummary<'a> {
    name: &'a str,
    catalog_name: &'a str,
    chain: &'a str,
    evaluations: usize,
    valid: usize,
    pareto_size: usize,
    iterations: u32,
    wall_s: Num,
    stages: OrderedMap<&'static str, usize>,
    best: OrderedMap<&'a str, BestSummary<'a>>,
}

#[derive(Serialize)]
struct BestSummary<'a> {
    unit: &'a str,
    maximize: bool,
    phys: Num,
    norm: Num,
}

#[derive(Serialize)]
struct DesignSummary<'a> {
    label: &'a str,
    title: &'a str,
    structure: &'a str,
    particle: usize,
    iteration: u32,
    soft_ok: bool,
    objectives: OrderedMap<&'a str, ValueSummary>,
    parameters: OrderedMap<&'a str, Num>,
}

#[derive(Serialize)]
struct ValueSummary {
    phys: Num,
    norm: Num,
}

/// The summary of `result` (indices checked by the caller).
fn summary<'a>(result: &'a SynthResult, designs: &'a [SelectedDesign]) -> Summary<'a> {
    let structures = result
        .structures
        .iter()
        .map(|run| StructureSummary {
            name: &run.name,
            catalog_name: &run.catalog_name,
            chain: &run.chain,
            evaluations: run.particles.len(),
            valid: run.valid_count(),
            pareto_size: run.pareto.len(),
            iterations: run.iterations,
            wall_s: Num(value(run.wall_s)),
            stages: OrderedMap(stage_histogram(run).into_iter().map(|(s, n)| (s.name(), n)).collect()),
            best: OrderedMap(
                run.objectives
                    .iter()
                    .zip(best_values(run))
                    .map(|(o, b)| {
                        let best = BestSummary {
                            unit: &o.unit,
                            maximize: o.maximize,
                            phys: Num(b.phys),
                            norm: Num(b.norm),
                        };
                        (o.name.as_str(), best)
                    })
                    .collect(),
            ),
        })
        .collect();
    let selected_designs = designs
        .iter()
        .map(|d| {
            let run = &result.structures[d.member.0];
            let p = &run.particles[d.member.1];
            let at = |v: &[f64], k: usize| Num(v.get(k).copied().and_then(value));
            DesignSummary {
                label: &d.label,
                title: &d.title,
                structure: &run.name,
                particle: d.member.1,
                iteration: p.iteration,
                soft_ok: p.soft_ok(&run.constraints),
                objectives: OrderedMap(
                    (run.objectives.iter().enumerate())
                        .map(|(k, o)| {
                            (o.name.as_str(), ValueSummary { phys: at(&p.phys, k), norm: at(&p.norm, k) })
                        })
                        .collect(),
                ),
                parameters: OrderedMap(
                    (run.parameters.iter().enumerate())
                        .map(|(j, m)| (m.name.as_str(), at(&p.params, j)))
                        .collect(),
                ),
            }
        })
        .collect();
    Summary {
        settings: &result.settings,
        wall_s: Num(value(result.wall_s)),
        time_limited: result.time_limited,
        evaluations: result.structures.iter().map(|r| r.particles.len()).sum(),
        structures,
        combined_pareto_size: result.combined_pareto.len(),
        selected_designs,
    }
}

/// Writes `summary.json` (pretty, trailing newline). Finite numbers are exact (shortest
/// round-trip); missing values are `null`.
pub(super) fn write(
    result: &SynthResult,
    designs: &[SelectedDesign],
    path: &Path,
) -> Result<(), ArtifactError> {
    let mut text = serde_json::to_string_pretty(&summary(result, designs))
        .map_err(|source| ArtifactError::Json { path: path.to_owned(), source })?;
    text.push('\n');
    super::write_file(path, text.as_bytes())
}
