//! The results of a synthesis run (docs/interfaces.md §5, docs/model.md §5.8): what the run produces and
//! every artifact writer and figure reads. Plain data, no I/O.

use prfit_core::evaluation::Stage;
use prfit_core::pareto;
use prfit_core::task::{Constraint, Objective};
use serde::{Deserialize, Serialize};

use crate::mopso::{Dominance, Guidance, Init};

/// One entry of the normalized parameter vector (docs/model.md §1.7), as `prfit layout` names it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParameterMeta {
    /// Parameter name (`base_radius`, ...).
    pub name: String,
    /// Lower bound of the normalized value.
    pub lower: f64,
    /// Upper bound of the normalized value.
    pub upper: f64,
    /// Unit of the normalized value.
    pub unit: String,
}

/// One reported objective (docs/model.md §5.3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectiveMeta {
    /// Name in task files and output (`f1`..`f6`, `mass`, ...).
    pub name: String,
    /// SI unit of the physical value (`Nm`, `rad`, `m`, `kg`, `rad/s`, ...).
    pub unit: String,
    /// Whether the physical value is better large (`true`, e.g. f1, f2, f3) or small.
    pub maximize: bool,
}

/// One reported constraint (docs/model.md §5.4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConstraintMeta {
    /// Constraint name (`g:` fields of the record without the prefix).
    pub name: String,
    /// Whether a violation discards the particle; soft violators stay valid (docs/model.md §4.3).
    pub hard: bool,
    /// Threshold in SI units, if a single one exists.
    pub limit: Option<f64>,
    /// Unit of the limit.
    pub unit: String,
}

impl ConstraintMeta {
    /// The objective this constraint limits and whether the limit is a lower one
    /// (docs/model.md §5.4); `None` for the other constraints and unknown names.
    pub fn bound_objective(&self) -> Option<(Objective, bool)> {
        let constraint = Constraint::ALL.into_iter().find(|k| k.name() == self.name)?;
        Some((limited_objective(constraint)?, constraint.is_lower_limit()))
    }
}

/// One evaluated particle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Particle {
    /// MOPSO iteration that produced it; 0 = the initial swarm (with `--init feasible` its
    /// whole oversampled sample).
    pub iteration: u32,
    /// Normalized parameters in layout order (docs/model.md §1.7).
    #[serde(with = "json_f64::seq")]
    pub params: Vec<f64>,
    /// Reference-compatible scalar fitness (docs/model.md §5.2).
    #[serde(with = "json_f64")]
    pub fval: f64,
    /// First violated constraint or [`Stage::Valid`].
    #[serde(with = "stage_code")]
    pub stage: Stage,
    /// Chosen assembly mode (docs/model.md §2.3), if any mode was formed.
    pub assembly_mode: Option<u8>,
    /// Elbow sign `s_i ∈ {−1, 0, +1}` of every leg of the chosen mode (docs/model.md §2.3), if any
    /// mode was formed. Checkpoints written before the field existed read as `None`.
    #[serde(default)]
    pub elbow_signs: Option<[i8; 6]>,
    /// Normalized objectives of every reported objective ([`StructureRun::objectives`] order).
    #[serde(with = "json_f64::seq")]
    pub norm: Vec<f64>,
    /// Physical objective values (SI units; `NaN` = not reached), same order.
    #[serde(with = "json_f64::seq")]
    pub phys: Vec<f64>,
    /// Raw constraint values G (≤ 0 feasible; `NaN` = not reached), [`StructureRun::constraints`]
    /// order.
    #[serde(with = "json_f64::seq")]
    pub constraints: Vec<f64>,
    /// Link outer diameter and wall thickness after the design optimization (m, docs/model.md §7).
    #[serde(with = "json_f64::seq")]
    pub link_section: [f64; 2],
}

/// Elbow signs as text, one character per leg: `+`, `-`, or `0` for an elbow within 1 % of
/// `L_leg` of the line `A_i B_i` (docs/model.md §2.3).
pub fn elbow_signs_text(signs: &[i8; 6]) -> String {
    signs
        .iter()
        .map(|&s| {
            if s > 0 {
                '+'
            } else if s < 0 {
                '-'
            } else {
                '0'
            }
        })
        .collect()
}

impl Particle {
    /// Whether every constraint holds (stage `valid`).
    pub fn is_valid(&self) -> bool {
        self.stage == Stage::Valid
    }

    /// `soft_ok` of docs/interfaces.md §5: every soft-limit G ≤ 0 (unreached values do not count).
    pub fn soft_ok(&self, constraints: &[ConstraintMeta]) -> bool {
        constraints.iter().zip(&self.constraints).all(|(c, &g)| c.hard || !(g > 0.0))
    }
}

/// The synthesis of one structure: its metadata and everything its swarm evaluated.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StructureRun {
    /// Short name, e.g. `6-RUS:G6P4` (docs/model.md §1.6).
    pub name: String,
    /// Catalog name, e.g. `P6RRRRRR10V6G6P4A1`.
    pub catalog_name: String,
    /// Leg chain, e.g. `6-RUS`.
    pub chain: String,
    /// Parameter vector entries.
    pub parameters: Vec<ParameterMeta>,
    /// Every reported objective, in record order.
    pub objectives: Vec<ObjectiveMeta>,
    /// Objectives the swarm optimizes: indices into [`StructureRun::objectives`].
    pub selected: Vec<usize>,
    /// Every reported constraint, in record order.
    pub constraints: Vec<ConstraintMeta>,
    /// Every evaluated particle, in evaluation order.
    pub particles: Vec<Particle>,
    /// The structure's Pareto set: indices into [`StructureRun::particles`] of the valid
    /// particles that are non-dominated in the selected normalized objectives (docs/model.md §5.8).
    pub pareto: Vec<usize>,
    /// Completed MOPSO iterations after the initial swarm (at most [`SynthSettings::iterations`],
    /// less the rounds an oversampled initial swarm took, `crate::run::moves`).
    pub iterations: u32,
    /// Wall time spent evaluating and updating this structure's swarm (s).
    pub wall_s: f64,
    /// CPU time of its evaluations (s): the sum of the `eval_us` of its particles
    /// (docs/interfaces.md §3), each timed on the worker thread that evaluated it, wherever that
    /// was — the CPU time unless the machine is oversubscribed; the structure's cost when shards
    /// are balanced (docs/interfaces.md §5). Absent in older checkpoints: 0.
    #[serde(default)]
    pub eval_cpu_s: f64,
}

impl StructureRun {
    /// Selected normalized objectives of particle `i` (the MOPSO's objective space).
    pub fn selected_norm(&self, i: usize) -> Vec<f64> {
        self.selected.iter().map(|&k| self.particles[i].norm[k]).collect()
    }

    /// Index of the reported objective `name` in [`StructureRun::objectives`].
    pub fn objective_index(&self, name: &str) -> Option<usize> {
        self.objectives.iter().position(|o| o.name == name)
    }

    /// The soft limit of the task on the objective `name`, if the task sets one with a single
    /// threshold (from the constraint metadata, docs/model.md §5.4).
    pub fn soft_limit(&self, name: &str) -> Option<SoftLimit> {
        self.constraints.iter().filter(|c| !c.hard).find_map(|c| {
            let (objective, lower) = c.bound_objective()?;
            let limit = c.limit.filter(|v| v.is_finite())?;
            (objective.name() == name).then_some(SoftLimit { limit, lower })
        })
    }

    /// Rated power of particle `i`: f5·f6 (W, docs/model.md §5.8), `None` without both values.
    pub fn rated_power_w(&self, i: usize) -> Option<f64> {
        let phys = |name| self.objective_index(name).and_then(|k| self.particles[i].phys.get(k).copied());
        let p = phys("f5")? * phys("f6")?;
        p.is_finite().then_some(p)
    }

    /// Particles per stage, in stage-code order (= band order, docs/model.md §5.2), stages that
    /// occur only.
    pub fn stage_counts(&self) -> Vec<(Stage, usize)> {
        let mut counts = [0usize; Stage::ALL.len()];
        for p in &self.particles {
            counts[usize::from(p.stage.code())] += 1;
        }
        Stage::ALL.iter().zip(counts).filter(|&(_, n)| n > 0).map(|(&s, n)| (s, n)).collect()
    }

    /// Number of valid particles.
    pub fn valid_count(&self) -> usize {
        self.particles.iter().filter(|p| p.is_valid()).count()
    }

    /// Recomputes [`StructureRun::pareto`] from the particles.
    pub fn update_pareto(&mut self) {
        self.pareto.clear();
        self.extend_pareto(0);
    }

    /// Adds the particles from index `from` on to [`StructureRun::pareto`] (kept in index
    /// order; of identical points the first stays: a swarm re-evaluates positions clamped to
    /// the same bound). Equal to recomputing the set, by transitivity of dominance.
    pub fn extend_pareto(&mut self, from: usize) {
        for i in from..self.particles.len() {
            if !self.particles[i].is_valid() {
                continue;
            }
            let p = self.selected_norm(i);
            let covered = self.pareto.iter().any(|&j| {
                let q = self.selected_norm(j);
                q == p || pareto::dominates(&q, &p)
            });
            if covered {
                continue;
            }
            let particles = &self.particles;
            let selected = &self.selected;
            self.pareto.retain(|&j| {
                let q: Vec<f64> = selected.iter().map(|&k| particles[j].norm[k]).collect();
                !pareto::dominates(&p, &q)
            });
            self.pareto.push(i);
        }
    }
}

/// The settings a run was started with (echoed in `summary.json`; a resumed run must match).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SynthSettings {
    /// Structures in run order (short names).
    pub structures: Vec<String>,
    /// Swarm size = repository size.
    pub particles: usize,
    /// Iterations after the initial swarm; the evaluation budget per structure is
    /// `particles × (iterations + 1)`, of which `--init feasible` spends the first
    /// `oversample × particles` on its initial sample (docs/model.md §5.8).
    pub iterations: u32,
    /// Wall-time limit (s): the run ends after the iteration in progress.
    pub time_limit_s: Option<f64>,
    /// Seed of every swarm's SplitMix64 stream (with the structure name, docs/model.md §5.8).
    pub seed: u64,
    /// Objectives the swarms optimize.
    pub objectives: Vec<String>,
    /// Task as given to `--task`: `hrc` (the built-in task) or the task file's path.
    pub task: String,
    /// Identity of the task: FNV-1a-64 of its source (`hrc` or the task file's text) as 16
    /// lower-case hex digits ([`crate::run::SynthTask::id`]); a resumed run must have the same.
    pub task_id: String,
    /// `server` or `in-process`.
    pub evaluator: String,
    /// The initial swarms (`--init`; absent in older files: the reference's `uniform`).
    #[serde(default)]
    pub init: Init,
    /// How the swarms compare particles (`--dominance`; absent in older files: `penalty`).
    #[serde(default)]
    pub dominance: Dominance,
    /// How feasible positions steer the swarms (`--guidance`; absent in older files: the
    /// reference's `reference`).
    #[serde(default)]
    pub guidance: Guidance,
    /// The part of a larger run this run is (`--shard K/N`, docs/interfaces.md §5); `None` (and
    /// absent in the files) for a whole run. [`SynthSettings::structures`] is then the shard's
    /// part of [`Shard::structures`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
}

/// A shard of a run (`--shard K/N`, docs/interfaces.md §5): the structures at the positions
/// `K-1`, `K-1+N`, `K-1+2N`, … of the whole run's structure list (round robin in list order).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// `K`, 1-based.
    pub index: usize,
    /// `N`, the number of shards.
    pub count: usize,
    /// The whole run's structure list (short names, run order), which `prfit synth merge`
    /// checks the shards against.
    pub structures: Vec<String>,
}

/// A whole run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SynthResult {
    /// The settings.
    pub settings: SynthSettings,
    /// One entry per structure, in [`SynthSettings::structures`] order.
    pub structures: Vec<StructureRun>,
    /// Combined Pareto set across structures: `(structure index, particle index)`.
    pub combined_pareto: Vec<(usize, usize)>,
    /// Wall time of the run (s), summed over resumed parts.
    pub wall_s: f64,
    /// Whether `--time-limit` ended the run before its last iteration.
    pub time_limited: bool,
}

impl SynthResult {
    /// Recomputes every structure's Pareto set and the combined one. The combined set compares
    /// the selected normalized objectives, which the task normalizes alike for every structure.
    pub fn update_pareto(&mut self) {
        let mut members = Vec::new();
        let mut points = Vec::new();
        for (s, run) in self.structures.iter_mut().enumerate() {
            run.update_pareto();
            for &i in &run.pareto {
                members.push((s, i));
                points.push(run.selected_norm(i));
            }
        }
        self.combined_pareto = unique_front(&points).into_iter().map(|k| members[k]).collect();
    }

    /// The particle `(structure, index)`.
    pub fn particle(&self, member: (usize, usize)) -> &Particle {
        &self.structures[member.0].particles[member.1]
    }
}

/// Indices of the non-dominated points, keeping the first of identical points (a swarm
/// re-evaluates positions clamped to the same bound).
fn unique_front(points: &[Vec<f64>]) -> Vec<usize> {
    let mut front: Vec<usize> = Vec::new();
    for k in pareto::non_dominated(points) {
        if !front.iter().any(|&j| points[j] == points[k]) {
            front.push(k);
        }
    }
    front
}

/// The objectives whose best design of each leg chain is selected, if optimized (paper §5).
pub const BEST_OF: [&str; 3] = ["f1", "f3", "f4"];

/// The objectives of the compromise (paper §5: clamping distance and effective mass).
pub const COMPROMISE_OF: [&str; 2] = ["f3", "f4"];

/// A design selected for the radar charts, robot sketches and `summary.json` (the paper's
/// Fig. 5–7; docs/interfaces.md §5 “Selected designs”).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SelectedDesign {
    /// File-name label `<kind>_<chain>`, e.g. `compromise_6-RUS`, `best_f3_6-RUS` (ASCII letters,
    /// digits, `-` and `_`).
    pub label: String,
    /// What the design is best in: `compromise`, `best_f1`, `best_f3` or `best_f4`.
    pub kind: String,
    /// Leg chain, e.g. `6-RUS`.
    pub chain: String,
    /// Human-readable title, e.g. `Compromise of 6-RUS`.
    pub title: String,
    /// `(structure index, particle index)` into [`SynthResult::structures`].
    pub member: (usize, usize),
}

/// The objectives the compromise weighs (names, in [`COMPROMISE_OF`] order): those of f3 and f4
/// that the swarms optimize; if neither is, every optimized objective (equal weights alike).
pub fn compromise_objectives(result: &SynthResult) -> Vec<String> {
    let selected: Vec<String> = result.settings.objectives.clone();
    let paper: Vec<String> =
        COMPROMISE_OF.iter().filter(|n| selected.iter().any(|s| s == *n)).map(|n| (*n).to_owned()).collect();
    if paper.is_empty() { selected } else { paper }
}

/// Selects the designs of the paper's §5 (docs/interfaces.md §5, docs/model.md §5.8), per leg
/// chain in the order the chains first appear in the run:
///
/// * `compromise_<chain>`: the member of the chain's Pareto set (the valid particles of the
///   chain's structures that are non-dominated in the optimized normalized objectives) with the
///   smallest equally weighted sum of the [`compromise_objectives`], each scaled to [0, 1] by its
///   range over the combined Pareto set (an objective without range adds 0);
/// * `best_<f>_<chain>` for f1, f3, f4 that are optimized: the member with the smallest
///   normalized value of f (ties: the smaller compromise sum).
///
/// Remaining ties go to the first member (run order of the structures, then evaluation order).
/// Chains without valid designs get none; no valid design at all gives an empty list.
pub fn select_designs(result: &SynthResult) -> Vec<SelectedDesign> {
    let norm = |(s, i): (usize, usize), name: &str| -> f64 {
        let run = &result.structures[s];
        run.objective_index(name).map_or(f64::NAN, |k| run.particles[i].norm[k])
    };
    let weighed = compromise_objectives(result);
    let scales: Vec<(f64, f64)> = weighed
        .iter()
        .map(|name| {
            result
                .combined_pareto
                .iter()
                .map(|&m| norm(m, name))
                .filter(|v| v.is_finite())
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
        })
        .collect();
    let compromise_sum = |m: (usize, usize)| -> f64 {
        weighed
            .iter()
            .zip(&scales)
            .map(|(name, &(lo, hi))| if hi > lo { (norm(m, name) - lo) / (hi - lo) } else { 0.0 })
            .sum()
    };
    let best = |front: &[(usize, usize)], key: &dyn Fn((usize, usize)) -> (f64, f64)| -> (usize, usize) {
        let mut chosen = front[0];
        for &m in &front[1..] {
            let (a, b) = (key(m), key(chosen));
            if a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)).is_lt() {
                chosen = m;
            }
        }
        chosen
    };
    let mut designs = Vec::new();
    for chain in chains(result) {
        let front = chain_front(result, &chain);
        if front.is_empty() {
            continue;
        }
        let mut push = |kind: String, title: String, member| {
            designs.push(SelectedDesign {
                label: format!("{kind}_{chain}"),
                kind,
                chain: chain.clone(),
                title: format!("{title} of {chain}"),
                member,
            });
        };
        push("compromise".to_owned(), "Compromise".to_owned(), best(&front, &|m| (compromise_sum(m), 0.0)));
        for name in BEST_OF.iter().filter(|n| result.settings.objectives.iter().any(|s| s == *n)) {
            let member = best(&front, &|m| (norm(m, name), compromise_sum(m)));
            push(format!("best_{name}"), format!("Best {name}"), member);
        }
    }
    designs
}

/// The leg chains of the run, in order of first appearance.
fn chains(result: &SynthResult) -> Vec<String> {
    let mut chains: Vec<String> = Vec::new();
    for run in &result.structures {
        if !chains.contains(&run.chain) {
            chains.push(run.chain.clone());
        }
    }
    chains
}

/// The Pareto set of leg chain `chain`: the members of its structures' Pareto sets that no other
/// member dominates in the optimized normalized objectives (identical points once, the first).
fn chain_front(result: &SynthResult, chain: &str) -> Vec<(usize, usize)> {
    let mut members = Vec::new();
    let mut points = Vec::new();
    for (s, run) in result.structures.iter().enumerate().filter(|(_, r)| r.chain == chain) {
        for &i in &run.pareto {
            members.push((s, i));
            points.push(run.selected_norm(i));
        }
    }
    unique_front(&points).into_iter().map(|k| members[k]).collect()
}

/// A soft limit of a task on one objective (docs/model.md §4.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SoftLimit {
    /// The threshold on the physical value (SI units of the objective).
    pub limit: f64,
    /// `true` for a lower limit (the value must stay above), `false` for an upper limit.
    pub lower: bool,
}

/// The objective a limit constraint bounds (docs/model.md §5.4), `None` for the constraints on
/// other quantities (joints, collisions, spaces, the hierarchy).
fn limited_objective(constraint: Constraint) -> Option<Objective> {
    Some(match constraint {
        Constraint::DetectionTorque => Objective::F1,
        Constraint::ClampingAngle => Objective::F2,
        Constraint::ClampingDistance => Objective::F3,
        Constraint::ActuatorTorque => Objective::F5,
        Constraint::Condition => Objective::Condition,
        Constraint::PositionError => Objective::PositionError,
        Constraint::MaterialStress => Objective::MaterialStress,
        _ => return None,
    })
}

/// One figure written by [`crate::figures`]: `figures/<stem>.svg` and `figures/<stem>.png`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Figure {
    /// File stem, e.g. `pareto_f3_f4`, `radar_compromise`, `robot_best_f1`.
    pub stem: String,
    /// Title shown above the figure in the report.
    pub title: String,
    /// How to read the figure (one or two sentences for the report).
    pub caption: String,
}

/// Serde form of [`Stage`]: its numeric code (docs/model.md §5.2).
mod stage_code {
    use prfit_core::evaluation::Stage;
    use serde::{Deserialize, Deserializer, Serializer, de::Error};

    pub fn serialize<S: Serializer>(stage: &Stage, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u8(stage.code())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Stage, D::Error> {
        let code = u8::deserialize(d)?;
        Stage::from_code(code).ok_or_else(|| D::Error::custom(format!("unknown stage code {code}")))
    }
}

/// Serde form of `f64` values that may be non-finite: finite values as JSON numbers (exact with
/// `float_roundtrip`), others as the strings `NaN`, `inf`, `-inf`.
pub(crate) mod json_f64 {
    use serde::{Deserialize, Deserializer, Serialize, Serializer, de::Error};

    #[derive(Serialize, Deserialize)]
    #[serde(untagged)]
    enum Repr {
        Number(f64),
        Word(String),
    }

    fn repr(v: f64) -> Repr {
        match v {
            v if v.is_finite() => Repr::Number(v),
            v if v.is_nan() => Repr::Word("NaN".to_owned()),
            v if v > 0.0 => Repr::Word("inf".to_owned()),
            _ => Repr::Word("-inf".to_owned()),
        }
    }

    fn value<E: Error>(r: Repr) -> Result<f64, E> {
        match r {
            Repr::Number(v) => Ok(v),
            Repr::Word(w) => match w.as_str() {
                "NaN" => Ok(f64::NAN),
                "inf" => Ok(f64::INFINITY),
                "-inf" => Ok(f64::NEG_INFINITY),
                _ => Err(E::custom(format!("not a number: {w:?}"))),
            },
        }
    }

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        repr(*v).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        value(Repr::deserialize(d)?)
    }

    /// The same for sequences (`Vec<f64>`, `[f64; N]`).
    pub mod seq {
        use super::*;

        pub fn serialize<T: AsRef<[f64]>, S: Serializer>(v: &T, s: S) -> Result<S::Ok, S::Error> {
            s.collect_seq(v.as_ref().iter().map(|&x| repr(x)))
        }

        pub fn deserialize<'de, T: TryFrom<Vec<f64>>, D: Deserializer<'de>>(d: D) -> Result<T, D::Error> {
            let values = Vec::<Repr>::deserialize(d)?
                .into_iter()
                .map(value)
                .collect::<Result<Vec<f64>, D::Error>>()?;
            let n = values.len();
            T::try_from(values).map_err(|_| D::Error::custom(format!("unexpected length {n}")))
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A small hand-made result with two structures for the writers' and figures' tests.
    pub(crate) fn sample_result() -> SynthResult {
        let objectives: Vec<ObjectiveMeta> = [("f1", "Nm", true), ("f3", "m", true), ("f4", "kg", false)]
            .iter()
            .map(|&(n, u, max)| ObjectiveMeta { name: n.into(), unit: u.into(), maximize: max })
            .collect();
        let constraints = vec![
            ConstraintMeta { name: "cond".into(), hard: true, limit: Some(100.0), unit: "1".into() },
            ConstraintMeta { name: "f1_soft".into(), hard: false, limit: Some(5.0), unit: "Nm".into() },
        ];
        let particle = |it: u32, stage: Stage, norm: [f64; 3], g: [f64; 2]| Particle {
            iteration: it,
            params: vec![0.1 * f64::from(it), 0.5],
            fval: if stage == Stage::Valid { norm.iter().sum::<f64>() / 3.0 } else { 2.0e6 },
            stage,
            assembly_mode: (stage == Stage::Valid).then_some(3),
            elbow_signs: (stage == Stage::Valid).then_some([1, -1, 1, -1, 0, -1]),
            norm: norm.to_vec(),
            phys: norm.iter().map(|v| v / 100.0).collect(),
            constraints: g.to_vec(),
            link_section: [0.03, 0.002],
        };
        let run = |name: &str, chain: &str, particles: Vec<Particle>| StructureRun {
            name: name.into(),
            catalog_name: format!("CAT_{chain}"),
            chain: chain.into(),
            parameters: vec![
                ParameterMeta { name: "a".into(), lower: 0.0, upper: 1.0, unit: "1".into() },
                ParameterMeta { name: "b".into(), lower: -1.0, upper: 1.0, unit: "rad".into() },
            ],
            objectives: objectives.clone(),
            selected: vec![0, 1, 2],
            constraints: constraints.clone(),
            particles,
            pareto: Vec::new(),
            iterations: 1,
            wall_s: 0.5,
            eval_cpu_s: 0.9,
        };
        let mut result = SynthResult {
            settings: SynthSettings {
                structures: vec!["6-RUS:G6P4".into(), "6-RRRS:G6P4".into()],
                particles: 3,
                iterations: 1,
                time_limit_s: None,
                seed: 1,
                objectives: vec!["f1".into(), "f3".into(), "f4".into()],
                task: "hrc".into(),
                task_id: crate::run::SynthTask::hrc().id(),
                evaluator: "in-process".into(),
                init: Init::Uniform,
                dominance: Dominance::Penalty,
                guidance: Guidance::Reference,
                shard: None,
            },
            structures: vec![
                run(
                    "6-RUS:G6P4",
                    "6-RUS",
                    vec![
                        particle(0, Stage::Valid, [100.0, 200.0, 300.0], [-1.0, -0.5]),
                        particle(0, Stage::from_code(32).unwrap_or(Stage::Valid), [2e6; 3], [f64::NAN; 2]),
                        particle(1, Stage::Valid, [300.0, 100.0, 250.0], [-2.0, 0.7]),
                        particle(1, Stage::Valid, [400.0, 300.0, 400.0], [-2.0, -0.1]),
                    ],
                ),
                run(
                    "6-RRRS:G6P4",
                    "6-RRRS",
                    vec![
                        particle(0, Stage::Valid, [50.0, 500.0, 500.0], [-1.0, -1.0]),
                        particle(1, Stage::Valid, [120.0, 210.0, 310.0], [-1.0, -1.0]),
                    ],
                ),
            ],
            combined_pareto: Vec::new(),
            wall_s: 1.0,
            time_limited: false,
        };
        result.update_pareto();
        result
    }

    #[test]
    fn pareto_sets_and_selection() {
        let r = sample_result();
        assert_eq!(r.structures[0].pareto, vec![0, 2]);
        assert_eq!(r.structures[1].pareto, vec![0, 1]);
        // (1, 1) is dominated by (0, 0) in every objective.
        assert_eq!(r.combined_pareto, vec![(0, 0), (0, 2), (1, 0)]);
        let designs = select_designs(&r);
        let labels: Vec<&str> = designs.iter().map(|d| d.label.as_str()).collect();
        assert_eq!(
            labels,
            [
                "compromise_6-RUS",
                "best_f1_6-RUS",
                "best_f3_6-RUS",
                "best_f4_6-RUS",
                "compromise_6-RRRS",
                "best_f1_6-RRRS",
                "best_f3_6-RRRS",
                "best_f4_6-RRRS"
            ]
        );
        // Scales over the combined set: f3 100..500, f4 250..500. 6-RUS: (0, 0) sums
        // 0.25 + 0.2, (0, 2) sums 0 + 0; 6-RRRS: (1, 0) sums 1 + 1, (1, 1) (outside the combined
        // set, but in the chain's Pareto set) 0.275 + 0.24.
        let members: Vec<(usize, usize)> = designs.iter().map(|d| d.member).collect();
        assert_eq!(members, [(0, 2), (0, 0), (0, 2), (0, 2), (1, 1), (1, 0), (1, 1), (1, 1)]);
        assert_eq!((designs[0].kind.as_str(), designs[0].chain.as_str()), ("compromise", "6-RUS"));
        assert_eq!(designs[5].title, "Best f1 of 6-RRRS");
        assert_eq!(compromise_objectives(&r), ["f3", "f4"]);
        assert!(labels.iter().all(|l| l.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')));
    }

    /// A result with one structure per `(name, chain, points)` (normalized f1, f3, f4 of valid
    /// particles), all three objectives optimized.
    fn constructed(structures: &[(&str, &str, &[[f64; 3]])]) -> SynthResult {
        let mut r = sample_result();
        let template = r.structures[0].clone();
        r.structures = structures
            .iter()
            .map(|&(name, chain, points)| {
                let mut run = template.clone();
                run.name = name.into();
                run.chain = chain.into();
                run.particles = points
                    .iter()
                    .map(|v| {
                        let mut p = template.particles[0].clone();
                        p.norm = v.to_vec();
                        p.phys = v.iter().map(|x| x / 100.0).collect();
                        p
                    })
                    .collect();
                run
            })
            .collect();
        r.settings.structures = structures.iter().map(|s| s.0.to_owned()).collect();
        r.update_pareto();
        r
    }

    #[test]
    fn chain_front_spans_the_chains_structures() {
        // Two 6-RUS structures: (0, 0) is dominated by (1, 0) of the other coupling variant and
        // so cannot be selected; 6-RRUU has one design, selected for everything.
        let r = constructed(&[
            ("6-RUS:G6P4", "6-RUS", &[[100.0, 50.0, 500.0], [300.0, 90.0, 200.0]]),
            ("6-RUS:G8P4", "6-RUS", &[[90.0, 40.0, 450.0]]),
            ("6-RRUU:G3P3", "6-RRUU", &[[500.0, 60.0, 300.0]]),
        ]);
        let designs = select_designs(&r);
        let of = |label: &str| designs.iter().find(|d| d.label == label).map(|d| d.member);
        // Combined scales: f3 40..90, f4 200..450. 6-RUS members: (0, 1) sums 1 + 0 = 1,
        // (1, 0) sums 0 + 1 = 1: a tie, the first member in run order wins.
        assert_eq!(of("compromise_6-RUS"), Some((0, 1)));
        assert_eq!(of("best_f1_6-RUS"), Some((1, 0)));
        assert_eq!(of("best_f3_6-RUS"), Some((1, 0)));
        assert_eq!(of("best_f4_6-RUS"), Some((0, 1)));
        for kind in ["compromise", "best_f1", "best_f3", "best_f4"] {
            assert_eq!(of(&format!("{kind}_6-RRUU")), Some((2, 0)), "{kind}");
        }
        assert!(designs.iter().all(|d| d.member != (0, 0)));
    }

    #[test]
    fn compromise_minimizes_the_equally_weighted_scaled_sum() {
        // f3 spans 0..100 and f4 0..700 over the combined set. (0, 1) at (30, 300) sums
        // 0.3 + 3/7 and beats the extremes (0, 700) and (100, 0) with 1 each — although (100, 0)
        // has the smallest unscaled sum f3 + f4.
        let r = constructed(&[(
            "6-RUS:G6P4",
            "6-RUS",
            &[[1.0, 0.0, 700.0], [2.0, 30.0, 300.0], [3.0, 100.0, 0.0]],
        )]);
        let designs = select_designs(&r);
        assert_eq!(designs[0].member, (0, 1));
        // Ties in f1: the smaller compromise sum decides the best f1.
        let r = constructed(&[(
            "6-RUS:G6P4",
            "6-RUS",
            &[[0.0, 0.0, 700.0], [0.0, 30.0, 300.0], [1.0, 100.0, 0.0]],
        )]);
        let designs = select_designs(&r);
        // (0, 0) and (0, 1) tie in f1 = 0; (0, 0) dominates nothing: both are members.
        assert_eq!(designs[1].label, "best_f1_6-RUS");
        assert_eq!(designs[1].member, (0, 1));
    }

    #[test]
    fn without_f3_or_f4_the_compromise_weighs_what_is_optimized() {
        let mut r = constructed(&[(
            "6-RUS:G6P4",
            "6-RUS",
            &[[0.0, 0.0, 900.0], [500.0, 50.0, 100.0], [1000.0, 60.0, 0.0]],
        )]);
        // Only f1 and f4 optimized: the compromise weighs f4 alone, best designs in f1 and f4.
        r.settings.objectives = vec!["f1".into(), "f4".into()];
        for run in &mut r.structures {
            run.selected = vec![0, 2];
        }
        r.update_pareto();
        assert_eq!(compromise_objectives(&r), ["f4"]);
        let designs = select_designs(&r);
        let labels: Vec<&str> = designs.iter().map(|d| d.label.as_str()).collect();
        assert_eq!(labels, ["compromise_6-RUS", "best_f1_6-RUS", "best_f4_6-RUS"]);
        assert_eq!(designs[0].member, (0, 2));
        // Neither f3 nor f4: every optimized objective, here f1 alone.
        r.settings.objectives = vec!["f1".into()];
        for run in &mut r.structures {
            run.selected = vec![0];
        }
        r.update_pareto();
        assert_eq!(compromise_objectives(&r), ["f1"]);
        let designs = select_designs(&r);
        assert_eq!(
            designs.iter().map(|d| d.label.as_str()).collect::<Vec<_>>(),
            ["compromise_6-RUS", "best_f1_6-RUS"]
        );
        assert_eq!(designs[0].member, (0, 0));
    }

    #[test]
    fn soft_limits_and_rated_power_from_the_metadata() {
        let mut r = sample_result();
        let run = &mut r.structures[0];
        assert_eq!(run.soft_limit("f1"), None, "`f1_soft` is no task constraint");
        run.constraints.push(ConstraintMeta {
            name: "clamping_distance".into(),
            hard: false,
            limit: Some(0.03),
            unit: "m".into(),
        });
        run.constraints.push(ConstraintMeta {
            name: "actuator_torque".into(),
            hard: true,
            limit: Some(30.0),
            unit: "Nm".into(),
        });
        assert_eq!(run.soft_limit("f3"), Some(SoftLimit { limit: 0.03, lower: true }));
        assert_eq!(run.soft_limit("f5"), None, "hard limits are not soft");
        assert_eq!(run.rated_power_w(0), None, "no f5 and f6 reported");
        for (name, unit) in [("f5", "Nm"), ("f6", "rad/s")] {
            run.objectives.push(ObjectiveMeta { name: name.into(), unit: unit.into(), maximize: false });
        }
        run.particles[0].phys.extend([20.0, 2.5]);
        assert_eq!(run.rated_power_w(0), Some(50.0));
        assert_eq!(run.objective_index("f6"), Some(4));
    }

    #[test]
    fn stage_counts_in_band_order() {
        let r = sample_result();
        let counts = r.structures[0].stage_counts();
        assert_eq!(counts, [(Stage::Valid, 3), (Stage::RefIkFailed, 1)]);
    }

    #[test]
    fn soft_ok_ignores_hard_and_unreached() {
        let r = sample_result();
        let c = &r.structures[0].constraints;
        assert!(r.structures[0].particles[0].soft_ok(c));
        assert!(!r.structures[0].particles[2].soft_ok(c));
        assert!(r.structures[0].particles[1].soft_ok(c));
    }

    #[test]
    fn elbow_signs_as_text_and_absent_in_old_checkpoints() {
        assert_eq!(elbow_signs_text(&[1, -1, 1, -1, 0, -1]), "+-+-0-");
        let p = &sample_result().structures[0].particles[0];
        let mut v = serde_json::to_value(p).unwrap();
        assert_eq!(v["elbow_signs"], serde_json::json!([1, -1, 1, -1, 0, -1]));
        v.as_object_mut().unwrap().remove("elbow_signs");
        let old: Particle = serde_json::from_value(v).unwrap();
        assert_eq!(old, Particle { elbow_signs: None, ..p.clone() });
    }

    #[test]
    fn particles_round_trip_through_json_bit_for_bit() {
        let r = sample_result();
        let text = serde_json::to_string(&r).unwrap();
        let back: SynthResult = serde_json::from_str(&text).unwrap();
        assert_eq!(serde_json::to_string(&back).unwrap(), text);
    }
}
