//! The results of a synthesis run (docs/interfaces.md §5, docs/model.md §5.8): what the run produces and
//! every artifact writer and figure reads. Plain data, no I/O.

use prfit_core::evaluation::Stage;
use prfit_core::pareto;
use serde::{Deserialize, Serialize};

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

/// One evaluated particle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Particle {
    /// MOPSO iteration that produced it; 0 = the initial swarm.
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
    /// Completed MOPSO iterations after the initial swarm.
    pub iterations: u32,
    /// Wall time spent evaluating and updating this structure's swarm (s).
    pub wall_s: f64,
}

impl StructureRun {
    /// Selected normalized objectives of particle `i` (the MOPSO's objective space).
    pub fn selected_norm(&self, i: usize) -> Vec<f64> {
        self.selected.iter().map(|&k| self.particles[i].norm[k]).collect()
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
    /// Iterations after the initial swarm.
    pub iterations: u32,
    /// Wall-time limit (s): the run ends after the iteration in progress.
    pub time_limit_s: Option<f64>,
    /// Seed of every swarm's SplitMix64 stream (with the structure name, docs/model.md §5.8).
    pub seed: u64,
    /// Objectives the swarms optimize.
    pub objectives: Vec<String>,
    /// Task (`hrc`).
    pub task: String,
    /// `server` or `in-process`.
    pub evaluator: String,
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

/// A design picked from the combined Pareto set for the radar charts and robot sketches
/// (the paper's Fig. 6/7).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SelectedDesign {
    /// File-name label: `compromise`, `best_f1`, `best_f3`, `best_f4`.
    pub label: String,
    /// Human-readable title.
    pub title: String,
    /// `(structure index, particle index)` into [`SynthResult::structures`].
    pub member: (usize, usize),
}

/// Picks the designs of the paper's Fig. 6/7 from the combined Pareto set: the compromise (the
/// member nearest to the ideal point after scaling every selected objective to [0, 1] over the
/// set) and the best member in f1, f3 and f4 (those that are selected). Empty if no valid design.
pub fn select_designs(result: &SynthResult) -> Vec<SelectedDesign> {
    let members = &result.combined_pareto;
    let Some(&first) = members.first() else { return Vec::new() };
    let points: Vec<Vec<f64>> = members.iter().map(|&(s, i)| result.structures[s].selected_norm(i)).collect();
    let m = points[0].len();
    let (mut lo, mut hi) = (vec![f64::INFINITY; m], vec![f64::NEG_INFINITY; m]);
    for p in &points {
        for k in 0..m {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let distance = |p: &Vec<f64>| -> f64 {
        (0..m).map(|k| if hi[k] > lo[k] { ((p[k] - lo[k]) / (hi[k] - lo[k])).powi(2) } else { 0.0 }).sum()
    };
    let argmin = |key: &dyn Fn(usize) -> f64| -> usize {
        (0..points.len()).fold(0, |b, k| if key(k) < key(b) { k } else { b })
    };
    let mut designs = vec![SelectedDesign {
        label: "compromise".to_owned(),
        title: "Compromise (nearest to the ideal point)".to_owned(),
        member: members[argmin(&|k| distance(&points[k]))],
    }];
    let run = &result.structures[first.0];
    for name in ["f1", "f3", "f4"] {
        let Some(j) = run.selected.iter().position(|&k| run.objectives[k].name == name) else { continue };
        designs.push(SelectedDesign {
            label: format!("best_{name}"),
            title: format!("Best {name}"),
            member: members[argmin(&|k| points[k][j])],
        });
    }
    designs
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
                evaluator: "in-process".into(),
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
        assert_eq!(labels, ["compromise", "best_f1", "best_f3", "best_f4"]);
        assert_eq!(designs[1].member, (1, 0));
        assert_eq!(designs[2].member, (0, 2));
        assert_eq!(designs[3].member, (0, 2));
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
