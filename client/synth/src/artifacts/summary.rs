//! `summary.json` (docs/interfaces.md §5): run settings and per-structure statistics, in a fixed key
//! order (struct field order; maps keep record order).

use std::path::Path;

use serde::{Serialize, Serializer};

use super::ArtifactError;
use super::table::value;
use crate::convergence::{self, Convergence};
use crate::data::{SelectedDesign, StructureRun, SynthResult, SynthSettings, compromise_objectives};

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
    compromise_objectives: Vec<String>,
    selected_designs: Vec<DesignSummary<'a>>,
    convergence: ConvergenceSettings,
}

/// How the per-structure convergence data is defined ([`crate::convergence`]).
#[derive(Serialize)]
struct ConvergenceSettings {
    objectives: [&'static str; 2],
    reference_point: [f64; 2],
    window_fraction: f64,
    moving_threshold: f64,
}

/// Per structure and iteration (index 0 = initial swarm): valid particles so far and the
/// hypervolume of the f3–f4 front; the trend over the last iterations.
#[derive(Serialize)]
struct ConvergenceSummary {
    valid_so_far: Vec<usize>,
    hypervolume_f3_f4: Option<Vec<Num>>,
    window_iterations: Option<usize>,
    hypervolume_growth: Num,
    front_moving: Option<bool>,
}

impl From<Convergence> for ConvergenceSummary {
    fn from(c: Convergence) -> Self {
        Self {
            valid_so_far: c.valid_so_far,
            hypervolume_f3_f4: c.hypervolume.map(|h| h.into_iter().map(|v| Num(Some(v))).collect()),
            window_iterations: c.trend.map(|t| t.window),
            hypervolume_growth: Num(c.trend.and_then(|t| t.growth)),
            front_moving: c.trend.map(|t| t.moving),
        }
    }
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
    eval_cpu_time_s: Num,
    stages: OrderedMap<&'static str, usize>,
    best: OrderedMap<&'a str, BestSummary<'a>>,
    convergence: ConvergenceSummary,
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
    kind: &'a str,
    chain: &'a str,
    title: &'a str,
    structure: &'a str,
    particle: usize,
    iteration: u32,
    soft_ok: bool,
    rated_power_w: Num,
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
            eval_cpu_time_s: Num(value(run.eval_cpu_s)),
            stages: OrderedMap(run.stage_counts().into_iter().map(|(s, n)| (s.name(), n)).collect()),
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
            convergence: convergence::convergence(run).into(),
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
                kind: &d.kind,
                chain: &d.chain,
                title: &d.title,
                structure: &run.name,
                particle: d.member.1,
                iteration: p.iteration,
                soft_ok: p.soft_ok(&run.constraints),
                rated_power_w: Num(run.rated_power_w(d.member.1)),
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
        compromise_objectives: compromise_objectives(result),
        selected_designs,
        convergence: ConvergenceSettings {
            objectives: convergence::OBJECTIVES,
            reference_point: convergence::REFERENCE,
            window_fraction: convergence::WINDOW_FRACTION,
            moving_threshold: convergence::MOVING_THRESHOLD,
        },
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
