//! Objective names and the objective settings of a task (docs/model.md §5.3, §5.7).

use std::fmt;
use std::str::FromStr;

/// Whether the physical value of an objective is to be minimized or maximized (the
/// normalized values are always minimized).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Smaller is better.
    Min,
    /// Larger is better.
    Max,
}

impl Direction {
    /// `min` or `max` (docs/interfaces.md §3 `prfit layout`).
    pub fn name(self) -> &'static str {
        match self {
            Direction::Min => "min",
            Direction::Max => "max",
        }
    }
}

/// One objective: the paper's f1..f6 or a reference objective (docs/model.md §5.3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Objective {
    /// f1 detection torque (Nm, max).
    F1,
    /// f2 clamping angle (rad, max).
    F2,
    /// f3 clamping distance (m, max).
    F3,
    /// f4 effective mass (kg, min).
    F4,
    /// f5 maximum actuator torque (Nm, min).
    F5,
    /// f6 maximum actuator speed (rad/s, min).
    F6,
    /// Moved mass (kg, min).
    Mass,
    /// Maximum condition number (min).
    Condition,
    /// Maximum position error (m, min).
    PositionError,
    /// Smallest collision distance over all §6 pairs (m, max).
    CollDist,
    /// Span of the critical joint (rad, min).
    JointRange,
    /// Material stress ratio (min).
    MaterialStress,
    /// Positive actuator energy (J, min).
    Energy,
    /// `6·τ_max·q̇_max` (W, min).
    Power,
}

impl Objective {
    /// Every objective, f1..f6 first.
    pub const ALL: [Objective; 14] = [
        Objective::F1,
        Objective::F2,
        Objective::F3,
        Objective::F4,
        Objective::F5,
        Objective::F6,
        Objective::Mass,
        Objective::Condition,
        Objective::PositionError,
        Objective::CollDist,
        Objective::JointRange,
        Objective::MaterialStress,
        Objective::Energy,
        Objective::Power,
    ];

    /// The paper's objectives f1..f6 (HRC list, custom default).
    pub const PAPER: [Objective; 6] =
        [Objective::F1, Objective::F2, Objective::F3, Objective::F4, Objective::F5, Objective::F6];

    /// The name in task files and JSON (`f1`, `mass`, `positionerror`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Objective::F1 => "f1",
            Objective::F2 => "f2",
            Objective::F3 => "f3",
            Objective::F4 => "f4",
            Objective::F5 => "f5",
            Objective::F6 => "f6",
            Objective::Mass => "mass",
            Objective::Condition => "condition",
            Objective::PositionError => "positionerror",
            Objective::CollDist => "colldist",
            Objective::JointRange => "jointrange",
            Objective::MaterialStress => "materialstress",
            Objective::Energy => "energy",
            Objective::Power => "power",
        }
    }

    /// Direction of the physical value.
    pub fn direction(self) -> Direction {
        match self {
            Objective::F1 | Objective::F2 | Objective::F3 | Objective::CollDist => Direction::Max,
            _ => Direction::Min,
        }
    }

    /// SI unit of the physical value (`1` = dimensionless).
    pub fn unit(self) -> &'static str {
        match self {
            Objective::F1 | Objective::F5 => "Nm",
            Objective::F2 | Objective::JointRange => "rad",
            Objective::F3 | Objective::PositionError | Objective::CollDist => "m",
            Objective::F4 | Objective::Mass => "kg",
            Objective::F6 => "rad/s",
            Objective::Condition | Objective::MaterialStress => "1",
            Objective::Energy => "J",
            Objective::Power => "W",
        }
    }

    /// Title, axis label, meaning and normalization in words, for reports and figures.
    pub fn text(self) -> ObjectiveText {
        let (title, label, meaning, normalization) = match self {
            Objective::F1 => (
                "Detection torque",
                "detection torque",
                "Largest actuator torque caused by a 140 N contact force, minimized over the contact \
                 points on the links and the end effector inside the interaction space and over the force \
                 directions: the least detectable contact (paper Alg. 1). Larger is better: every \
                 collision is detected early.",
                Some("1e3·sat(10 Nm/τ_det)"),
            ),
            Objective::F2 => (
                "Clamping angle",
                "clamping angle",
                "Smallest angle between consecutive link segments at a passive joint inside the \
                 interaction space (π = straight). Larger is better: less risk of clamping a hand.",
                Some("1e3(π − θ_min)/π"),
            ),
            Objective::F3 => (
                "Clamping distance",
                "clamping distance",
                "Smallest clearance between link capsules of different legs inside the interaction \
                 space. Larger is better: no gap that traps a body part.",
                Some("1e2·sat(0.1 m/d) for d > 0"),
            ),
            Objective::F4 => (
                "Effective mass",
                "effective mass",
                "Largest translational reflected mass at the end effector over the trajectory (worst \
                 direction). Smaller is better: lower impact force.",
                Some("1e3·sat(m/10 kg)"),
            ),
            Objective::F5 => (
                "Maximum actuator torque",
                "max. actuator torque",
                "Largest actuator torque over the trajectory (gravity, payload, inertia). Smaller is better.",
                Some("1e3·sat(τ/100 Nm)"),
            ),
            Objective::F6 => (
                "Maximum actuator speed",
                "max. actuator speed",
                "Largest actuator speed over the trajectory. Smaller is better.",
                Some("1e3·sat(q̇/2 rad/s)"),
            ),
            Objective::Mass => {
                ("Moved mass", "moved mass", "Mass of the moving parts.", Some("1e3·sat(m/100 kg)"))
            }
            Objective::Condition => (
                "Condition number",
                "condition number",
                "Largest condition number of the Jacobian over the trajectory.",
                None,
            ),
            Objective::PositionError => (
                "Position error",
                "position error",
                "Largest end-effector position error from joint errors.",
                None,
            ),
            Objective::CollDist => (
                "Collision distance",
                "collision distance",
                "Smallest distance over all collision pairs (normalized as f3).",
                None,
            ),
            Objective::JointRange => (
                "Joint range",
                "joint range",
                "Span of the critical joint relative to its allowed range.",
                None,
            ),
            Objective::MaterialStress => (
                "Material stress",
                "material stress",
                "Largest link stress relative to the admissible stress.",
                None,
            ),
            Objective::Energy => (
                "Energy",
                "energy",
                "Positive actuator energy over the trajectory.",
                Some("1e3·sat(E/100 J)"),
            ),
            Objective::Power => ("Power", "power", "6·τ_max·q̇_max.", Some("1e3·sat(P/100 W)")),
        };
        ObjectiveText { title, label, meaning, normalization }
    }

    /// Whether this is one of the paper's f1..f6 (always reported, docs/model.md §5.7).
    pub fn is_paper_objective(self) -> bool {
        Objective::PAPER.contains(&self)
    }
}

/// How an objective is described to people (docs/model.md §5.3): the one source of the titles, labels
/// and explanations in the synthesis report and figures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ObjectiveText {
    /// Title (`Detection torque`).
    pub title: &'static str,
    /// Short lower-case label for axes and captions (`detection torque`, `max. actuator torque`).
    pub label: &'static str,
    /// What the physical value measures and which direction is better.
    pub meaning: &'static str,
    /// The normalization of docs/model.md §5.3 in words (`1e3·sat(10 Nm/τ_det)`), where stated.
    pub normalization: Option<&'static str>,
}

impl ObjectiveText {
    /// [`ObjectiveText::meaning`] followed by `Normalized <normalization>.` when stated.
    pub fn explanation(&self) -> String {
        match self.normalization {
            Some(n) => format!("{} Normalized {n}.", self.meaning),
            None => self.meaning.to_owned(),
        }
    }
}

impl fmt::Display for Objective {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The names of [`Objective::ALL`], comma-separated.
pub const OBJECTIVE_NAMES: &str = concat!(
    "f1, f2, f3, f4, f5, f6, ",
    "mass, condition, positionerror, colldist, jointrange, materialstress, energy, power"
);

/// An objective name that is not one of [`Objective::ALL`].
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown objective `{0}` (expected one of {names})", names = OBJECTIVE_NAMES)]
pub struct UnknownObjective(pub String);

impl FromStr for Objective {
    type Err = UnknownObjective;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Objective::ALL.into_iter().find(|o| o.name() == s).ok_or_else(|| UnknownObjective(s.to_string()))
    }
}

/// f1 evaluation: sampled force directions (default) or the exact minimum (docs/model.md §5.3).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum F1Mode {
    /// 24 radial / 200 hemisphere directions.
    #[default]
    Sampled,
    /// Exact polytope vertex enumeration.
    Exact,
}

/// Which leg segments carry f1 contact points (docs/model.md §5.3).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum F1Segments {
    /// Every link segment (the paper).
    #[default]
    All,
    /// Only the platform-nearest segment (the reference).
    Last,
}

named_enum!(F1Mode, "sampled, exact",
    F1Mode::Sampled => "sampled",
    F1Mode::Exact => "exact",
);
named_enum!(F1Segments, "all, last",
    F1Segments::All => "all",
    F1Segments::Last => "last",
);

/// The enabled objectives with their weights and the f1 options (docs/model.md §4.5 `[objectives]`).
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectiveSettings {
    /// Enabled objectives (aggregate and mode selection use these), distinct, non-empty.
    pub list: Vec<Objective>,
    /// One weight ≥ 0 per entry of `list` (weighted mean of the normalized values).
    pub weights: Vec<f64>,
    /// f1 evaluation mode.
    pub f1_mode: F1Mode,
    /// f1 contact segments.
    pub f1_segments: F1Segments,
}

impl Default for ObjectiveSettings {
    /// f1..f6 with equal weights, sampled f1 on all segments.
    fn default() -> Self {
        Self::with_equal_weights(Objective::PAPER.to_vec())
    }
}

impl ObjectiveSettings {
    /// `list` with weights 1 and the default f1 options.
    pub fn with_equal_weights(list: Vec<Objective>) -> Self {
        let weights = vec![1.0; list.len()];
        Self { list, weights, f1_mode: F1Mode::Sampled, f1_segments: F1Segments::All }
    }

    /// The weight of `objective`, `None` if it is not enabled.
    pub fn weight(&self, objective: Objective) -> Option<f64> {
        self.list.iter().position(|&o| o == objective).map(|i| self.weights[i])
    }

    /// Weighted mean `Σ wᵢvᵢ / Σ wᵢ` of the normalized values of the enabled objectives,
    /// `values[i]` belonging to `list[i]` (docs/model.md §5.2 band 0).
    pub fn aggregate(&self, values: &[f64]) -> f64 {
        let (num, den) = self
            .weights
            .iter()
            .zip(values)
            .fold((0.0, 0.0), |(n, d), (w, v)| if *w == 0.0 { (n, d) } else { (n + w * v, d + w) });
        num / den
    }

    /// Checks the list and the weights; the error names the key below `[objectives]`.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if self.list.is_empty() {
            return Err(("list", "at least one objective is required".into()));
        }
        for (i, o) in self.list.iter().enumerate() {
            if let Some(j) = self.list[..i].iter().position(|x| x == o) {
                return Err(("list", format!("objective `{o}` is listed twice (entries {j} and {i})")));
            }
        }
        if self.weights.len() != self.list.len() {
            return Err((
                "weights",
                format!("{} weights given for {} objectives", self.weights.len(), self.list.len()),
            ));
        }
        if let Some(w) = self.weights.iter().find(|w| !(w.is_finite() && **w >= 0.0)) {
            return Err(("weights", format!("weights must be finite and ≥ 0, got {w}")));
        }
        if self.weights.iter().all(|w| *w == 0.0) {
            return Err(("weights", "at least one weight must be > 0".into()));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_metadata() {
        for o in Objective::ALL {
            assert_eq!(o.name().parse::<Objective>().unwrap(), o);
            assert_eq!(o.to_string(), o.name());
        }
        assert_eq!(
            Objective::ALL.map(Objective::name),
            [
                "f1",
                "f2",
                "f3",
                "f4",
                "f5",
                "f6",
                "mass",
                "condition",
                "positionerror",
                "colldist",
                "jointrange",
                "materialstress",
                "energy",
                "power"
            ]
        );
        let err = "f7".parse::<Objective>().unwrap_err();
        assert!(err.to_string().contains("`f7`") && err.to_string().contains("power"));
        let max: Vec<_> = Objective::ALL.into_iter().filter(|o| o.direction() == Direction::Max).collect();
        assert_eq!(max, [Objective::F1, Objective::F2, Objective::F3, Objective::CollDist]);
        assert_eq!(
            (Objective::F4.unit(), Objective::F6.unit(), Objective::Power.unit()),
            ("kg", "rad/s", "W")
        );
        assert!(Objective::F6.is_paper_objective() && !Objective::Mass.is_paper_objective());
        assert_eq!(Direction::Max.name(), "max");
    }

    #[test]
    fn every_objective_has_a_text() {
        for o in Objective::ALL {
            let t = o.text();
            assert!(!t.title.is_empty() && t.label == t.label.to_lowercase(), "{o}");
            let explanation = t.explanation();
            assert!(explanation.starts_with(t.meaning) && explanation.ends_with('.'), "{o}");
        }
        assert_eq!(
            Objective::F5.text().explanation(),
            "Largest actuator torque over the trajectory (gravity, payload, inertia). Smaller is better. \
             Normalized 1e3·sat(τ/100 Nm)."
        );
        assert_eq!(Objective::Condition.text().explanation(), Objective::Condition.text().meaning);
        assert_eq!(
            (Objective::F5.text().title, Objective::F5.text().label),
            ("Maximum actuator torque", "max. actuator torque")
        );
    }

    #[test]
    fn settings_validation_and_aggregate() {
        let d = ObjectiveSettings::default();
        assert_eq!(d.list, Objective::PAPER);
        assert_eq!((d.f1_mode, d.f1_segments), (F1Mode::Sampled, F1Segments::All));
        d.validate().unwrap();
        assert_eq!(d.aggregate(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]), 3.5);
        let w = ObjectiveSettings { weights: vec![1.0, 3.0, 0.0, 0.0, 0.0, 0.0], ..d.clone() };
        assert_eq!(w.aggregate(&[1.0, 2.0, 30.0, 40.0, 50.0, f64::NAN]), 1.75);
        assert_eq!(w.weight(Objective::F2), Some(3.0));
        assert_eq!(w.weight(Objective::Mass), None);

        let bad = |s: ObjectiveSettings| s.validate().unwrap_err().0;
        assert_eq!(bad(ObjectiveSettings::with_equal_weights(vec![])), "list");
        assert_eq!(bad(ObjectiveSettings::with_equal_weights(vec![Objective::F1, Objective::F1])), "list");
        assert_eq!(bad(ObjectiveSettings { weights: vec![1.0; 5], ..d.clone() }), "weights");
        assert_eq!(bad(ObjectiveSettings { weights: vec![0.0; 6], ..d.clone() }), "weights");
        assert_eq!(bad(ObjectiveSettings { weights: vec![-1.0, 1.0, 1.0, 1.0, 1.0, 1.0], ..d }), "weights");
    }
}
