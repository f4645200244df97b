//! Evaluation options of a task (docs/model.md §4.5 `[options]`).

use crate::kinematics::AssemblyFilter;

/// How the assembly mode of a particle is chosen among its valid modes (docs/model.md §5.5).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ModeSelection {
    /// Pareto-non-dominated with ≥ 2 objectives (default).
    #[default]
    Pareto,
    /// Minimum aggregate.
    Scalar,
}

/// A name that is not one of the allowed values of an option.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown value `{value}` (expected one of {expected})")]
pub struct UnknownOption {
    /// The value given.
    pub value: String,
    /// The allowed values, comma-separated.
    pub expected: &'static str,
}

// The task-file names of the assembly filter (kinematics knows the filter, not its names).
named_enum!(AssemblyFilter, "all, elbow_out, elbow_in, alternating",
    AssemblyFilter::All => "all",
    AssemblyFilter::ElbowOut => "elbow_out",
    AssemblyFilter::ElbowIn => "elbow_in",
    AssemblyFilter::Alternating => "alternating",
);
named_enum!(ModeSelection, "pareto, scalar",
    ModeSelection::Pareto => "pareto",
    ModeSelection::Scalar => "scalar",
);

/// Upper bound of `ik_random_starts` (guards against absurd inputs).
pub const MAX_IK_RANDOM_STARTS: usize = 10_000;

/// Upper bound of `installspace_segment_points`.
pub const MAX_INSTALLSPACE_SEGMENT_POINTS: usize = 1_000;

/// Evaluation options (docs/model.md §4.5 `[options]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaskOptions {
    /// Admitted assembly modes (default `all`).
    pub assembly: AssemblyFilter,
    /// Link-strength design optimization (docs/model.md §7; custom default off, HRC on).
    pub design_optimization: bool,
    /// Diameter of the leg-link collision capsules `2r_c` (m; default 0.040, docs/model.md §6.1).
    pub collision_diameter: f64,
    /// Interior points per leg segment in the installation-space test (default 3, docs/model.md §4.2).
    pub installspace_segment_points: usize,
    /// Self-collision check (default on).
    pub self_collision: bool,
    /// Random starts of the assembly-mode discovery `N_r` (default 30, docs/model.md §2.3).
    pub ik_random_starts: usize,
    /// Assembly-mode selection (default `pareto`).
    pub mode_selection: ModeSelection,
}

impl Default for TaskOptions {
    fn default() -> Self {
        Self::custom_default()
    }
}

impl TaskOptions {
    /// Defaults of a task file.
    pub fn custom_default() -> Self {
        Self {
            assembly: AssemblyFilter::All,
            design_optimization: false,
            collision_diameter: 0.040,
            installspace_segment_points: 3,
            self_collision: true,
            ik_random_starts: 30,
            mode_selection: ModeSelection::Pareto,
        }
    }

    /// The HRC options (docs/model.md §4.5): the defaults with design optimization on.
    pub fn hrc() -> Self {
        Self { design_optimization: true, ..Self::custom_default() }
    }

    /// Collision capsule radius of the leg links `r_c` (m).
    pub fn collision_radius(&self) -> f64 {
        self.collision_diameter / 2.0
    }

    /// Checks the values; the error names the key below `[options]`.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let d = self.collision_diameter;
        if !(d.is_finite() && d > 0.0) {
            return Err(("collision_diameter", format!("must be finite and > 0, got {d}")));
        }
        if self.ik_random_starts > MAX_IK_RANDOM_STARTS {
            return Err((
                "ik_random_starts",
                format!("must be ≤ {MAX_IK_RANDOM_STARTS}, got {}", self.ik_random_starts),
            ));
        }
        if self.installspace_segment_points > MAX_INSTALLSPACE_SEGMENT_POINTS {
            return Err((
                "installspace_segment_points",
                format!(
                    "must be ≤ {MAX_INSTALLSPACE_SEGMENT_POINTS}, got {}",
                    self.installspace_segment_points
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::objectives::{F1Mode, F1Segments};
    use super::*;

    #[test]
    fn names_round_trip() {
        for a in [
            AssemblyFilter::All,
            AssemblyFilter::ElbowOut,
            AssemblyFilter::ElbowIn,
            AssemblyFilter::Alternating,
        ] {
            assert_eq!(a.name().parse::<AssemblyFilter>().unwrap(), a);
        }
        assert_eq!("elbow_in".parse::<AssemblyFilter>().unwrap(), AssemblyFilter::ElbowIn);
        assert_eq!("scalar".parse::<ModeSelection>().unwrap().to_string(), "scalar");
        assert_eq!("exact".parse::<F1Mode>().unwrap(), F1Mode::Exact);
        assert_eq!("last".parse::<F1Segments>().unwrap(), F1Segments::Last);
        let e = "elbow".parse::<AssemblyFilter>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown value `elbow` (expected one of all, elbow_out, elbow_in, alternating)"
        );
    }

    #[test]
    fn defaults_and_validation() {
        let c = TaskOptions::default();
        assert_eq!(c, TaskOptions::custom_default());
        assert_eq!((c.assembly, c.mode_selection), (AssemblyFilter::All, ModeSelection::Pareto));
        assert!(!c.design_optimization && c.self_collision);
        assert_eq!((c.collision_diameter, c.installspace_segment_points, c.ik_random_starts), (0.04, 3, 30));
        assert_eq!(c.collision_radius(), 0.02);
        assert!(TaskOptions::hrc().design_optimization);
        c.validate().unwrap();
        assert_eq!(
            TaskOptions { collision_diameter: 0.0, ..c }.validate().unwrap_err().0,
            "collision_diameter"
        );
        assert_eq!(
            TaskOptions { ik_random_starts: 1 << 20, ..c }.validate().unwrap_err().0,
            "ik_random_starts"
        );
        assert_eq!(
            TaskOptions { installspace_segment_points: 5000, ..c }.validate().unwrap_err().0,
            "installspace_segment_points"
        );
    }
}
