//! Stage codes, names and penalty bands of the hierarchical constraints (docs/model.md §5.2).
//!
//! A [`Stage`] names the first violated constraint of a particle (or `valid`); its wire code is
//! monotone in severity and every stage owns a disjoint [`Band`] of penalty values `fval`. The
//! penalty values inside the bands are computed by `prfit_core::evaluation::Penalty`.

use std::fmt;
use std::str::FromStr;

/// Number of stages (codes 0 ..= 46, docs/model.md §5.2).
pub const N_STAGES: usize = 47;

/// A set of penalty values: an interval with open or closed ends, or a single value (docs/model.md §5.2
/// "band").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Band {
    /// Lower end.
    pub lo: f64,
    /// Upper end (`== lo` for a constant band).
    pub hi: f64,
    /// Whether `lo` belongs to the band.
    pub lo_closed: bool,
    /// Whether `hi` belongs to the band.
    pub hi_closed: bool,
}

impl Band {
    /// `[lo, hi)`.
    pub const fn half_open(lo: f64, hi: f64) -> Self {
        Self { lo, hi, lo_closed: true, hi_closed: false }
    }

    /// `(lo, hi)`.
    pub const fn open(lo: f64, hi: f64) -> Self {
        Self { lo, hi, lo_closed: false, hi_closed: false }
    }

    /// `[lo, hi]`; `[v, v]` is the single value `v`.
    pub const fn closed(lo: f64, hi: f64) -> Self {
        Self { lo, hi, lo_closed: true, hi_closed: true }
    }

    /// Whether the band holds a single value.
    pub fn is_constant(&self) -> bool {
        self.lo == self.hi
    }

    /// Whether `v` lies in the band (`false` for NaN).
    pub fn contains(&self, v: f64) -> bool {
        let above = if self.lo_closed { v >= self.lo } else { v > self.lo };
        let below = if self.hi_closed { v <= self.hi } else { v < self.hi };
        above && below
    }

    /// The smallest `f64` in the band.
    pub fn min_value(&self) -> f64 {
        if self.lo_closed { self.lo } else { next_up(self.lo) }
    }

    /// The largest `f64` in the band.
    pub fn max_value(&self) -> f64 {
        if self.hi_closed { self.hi } else { next_down(self.hi) }
    }

    /// `v` limited to the band; NaN maps to [`Band::max_value`] (the most severe value of the band,
    /// so an undefined degree never leaves the stage).
    pub fn clamp(&self, v: f64) -> f64 {
        let (lo, hi) = (self.min_value(), self.max_value());
        if v.is_nan() || v > hi {
            hi
        } else if v < lo {
            lo
        } else {
            v
        }
    }
}

/// The next larger `f64` of a positive finite `x`.
fn next_up(x: f64) -> f64 {
    debug_assert!(x > 0.0 && x.is_finite());
    f64::from_bits(x.to_bits() + 1)
}

/// The next smaller `f64` of a positive finite `x`.
fn next_down(x: f64) -> f64 {
    debug_assert!(x > 0.0 && x.is_finite());
    f64::from_bits(x.to_bits() - 1)
}

/// Defines [`Stage`] from one row per stage: variant, wire code, JSON name, band (a [`Band`]
/// constructor with both ends) and the description of docs/model.md §5.2.
macro_rules! stages {
    ($($variant:ident = $code:literal, $name:literal, $kind:ident($lo:expr, $hi:expr), $doc:literal;)+) => {
        /// The first violated constraint of a particle, or `valid` (docs/model.md §5.2). The discriminant is
        /// the wire code (`stage_code`), monotone in severity.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
        #[repr(u8)]
        pub enum Stage {
            $(#[doc = $doc] $variant = $code,)+
        }

        impl Stage {
            /// Every stage in code order (`Stage::ALL[c].code() == c`).
            pub const ALL: [Stage; N_STAGES] = [$(Stage::$variant,)+];

            /// The JSON name (`valid`, `traj_ik_failed`, ...).
            pub const fn name(self) -> &'static str {
                match self {
                    $(Stage::$variant => $name,)+
                }
            }

            /// The penalty band. `numeric_error` reports the hull `[1e7, 1e14]` of its four group
            /// values (see [`NumericErrorGroup`]), which coincide with band ends of other stages.
            pub const fn band(self) -> Band {
                match self {
                    $(Stage::$variant => Band::$kind($lo, $hi),)+
                }
            }
        }
    };
}

stages! {
    Valid = 0, "valid", half_open(0.0, 1e3), "No violation; value = weighted mean of the enabled normalized objectives.";
    ActuatorTorque = 1, "actuator_torque", half_open(1e3, 1e4), "Hard f5 limit: maximum actuator torque.";
    DesignYieldStrength = 2, "design_yield_strength", half_open(1e5, 4e5), "Design optimization (§7) found no section with `f_ms ≤ f_lim`.";
    MaterialStress = 3, "material_stress", half_open(3e5, 4e5), "Material stress above its limit (design optimization off).";
    DesignSelfCollision = 4, "design_self_collision", half_open(4e5, 8e5), "Every feasible §7 section collides (enlarged capsules).";
    DesignError = 5, "design_error", closed(9.9e5, 9.9e5), "NaN inside the §7 design optimization.";
    DetectionTorque = 6, "detection_torque", half_open(2e6, 3e6), "Hard f1 limit: detection torque.";
    ClampingAngle = 7, "clamping_angle", half_open(3e6, 4e6), "Hard f2 limit: clamping angle.";
    ClampingDistance = 8, "clamping_distance", half_open(4e6, 5e6), "Hard f3 limit: clamping distance.";
    PositionError = 9, "position_error", half_open(5e6, 6e6), "Hard position-error limit.";
    Condition = 10, "condition", half_open(6e6, 1e7), "Hard condition-number limit.";
    TrajObstacle = 11, "traj_obstacle", half_open(1.2e7, 2e7), "Obstacle penetration on the trajectory.";
    TrajInstallationSpace = 12, "traj_installation_space", half_open(2e7, 3e7), "Installation space left on the trajectory.";
    TrajSelfCollision = 13, "traj_self_collision", half_open(3e7, 4e7), "Self-collision on the trajectory.";
    TrajConfigurationJump = 14, "traj_configuration_jump", half_open(4e7, 5e7), "Joint jump against the prediction (§2.4).";
    TrajJointAcceleration = 15, "traj_joint_acceleration", half_open(5e7, 6e7), "Joint acceleration limit.";
    TrajJointVelocity = 16, "traj_joint_velocity", half_open(6e7, 7e7), "Joint velocity limit.";
    TrajJointRange = 17, "traj_joint_range", half_open(8e7, 9e7), "Joint span limit on the trajectory (max − min).";
    TrajInactiveJoint = 18, "traj_inactive_joint", closed(1e8, 1e8), "A joint constant over the trajectory.";
    TrajLegSingularity = 19, "traj_leg_singularity", half_open(4e8, 5e8), "`cond(J_q,x leg rows)` above its limit on the trajectory.";
    TrajIkSingularity = 20, "traj_ik_singularity", closed(5e8, 5e8), "`cond(Φ_q,i)` above its limit on the trajectory.";
    TrajActuationSingularity = 21, "traj_actuation_singularity", open(5e8, 6e8), "`cond(J_qa_x) > 1e12` on the trajectory.";
    TrajIkFailed = 22, "traj_ik_failed", half_open(6e8, 1e9), "Trajectory IK failed.";
    RefObstacle = 23, "ref_obstacle", half_open(1e9, 2e9), "Obstacle penetration at the reference points.";
    RefInstallationSpace = 24, "ref_installation_space", half_open(2e9, 3e9), "Installation space left at the reference points.";
    RefSelfCollision = 25, "ref_self_collision", half_open(3e9, 3.5e9), "Self-collision at the reference points.";
    RefAssemblyMode = 26, "ref_assembly_mode", half_open(5.4e9, 5.5e9), "The mode does not match the `assembly` option (§2.3).";
    RefJointRange = 27, "ref_joint_range", half_open(6e9, 7e9), "Circular joint span limit at the reference points.";
    RefPositionError = 28, "ref_position_error", half_open(7e9, 7.5e9), "Hard position-error limit at the reference points.";
    RefCondition = 29, "ref_condition", half_open(7.5e9, 8e9), "Hard condition-number limit at the reference points.";
    RefActuationSingularity = 30, "ref_actuation_singularity", half_open(8e9, 9e9), "`cond(J_qa_x) > 1e12` at reference points.";
    RefLegSingularity = 31, "ref_leg_singularity", half_open(9e9, 1e10), "`cond(Φ_q,i) > 1e5` at reference points.";
    RefIkFailed = 32, "ref_ik_failed", closed(1e10, 9.5e10), "IK failed at some reference points.";
    RefIkAllSingular = 33, "ref_ik_all_singular", closed(9.9e10, 9.9e10), "IK failed with `cond(Φ_q,i) > 1e10` at every attempted point.";
    RefCouplingUnreachable = 34, "ref_coupling_unreachable", half_open(1e11, 1e12), "A platform coupling point out of reach of its leg.";
    RefLegTooShort = 35, "ref_leg_too_short", half_open(1e12, 1e13), "The legs cannot bridge base and platform radii.";
    ParamConicBaseNearAxis = 36, "param_conic_base_near_axis", half_open(1e13, 1.5e13), "Conic base (G4, G8) elevation within 5° of 0, 90° or 180°.";
    ParamConicBaseElevation = 37, "param_conic_base_elevation", half_open(1.5e13, 2e13), "Conic base elevation above its limit.";
    ParamBaseSize = 38, "param_base_size", half_open(3e13, 4e13), "Effective base radius outside its absolute limits.";
    ParamPlatformSize = 39, "param_platform_size", half_open(4e13, 5e13), "Effective platform radius outside its absolute limits.";
    ParamMinJointDistance = 40, "param_min_joint_distance", half_open(5e13, 6e13), "A link segment shorter than the minimum joint distance.";
    ParamBaseTilt = 41, "param_base_tilt", half_open(6e13, 7e13), "Base tilt above its limit.";
    ParamChainLength = 42, "param_chain_length", half_open(7e13, 8e13), "Leg reach above its limit.";
    ParamPlatformBaseRatio = 43, "param_platform_base_ratio", half_open(8e13, 9e13), "Platform/base radius ratio above its limit.";
    ParamMirrorRatio = 44, "param_mirror_ratio", half_open(9e13, 1e14), "Mirrored legs with `Σ|d|/Σ|a| < 0.05` (mirror without effect).";
    InvalidInput = 45, "invalid_input", closed(1e14, 1e14), "Wrong length, non-finite values or bound excursions of `p` (§1.7).";
    NumericError = 46, "numeric_error", closed(1e7, 1e14), "NaN or failed factorization; value = top of the group where it occurred.";
}

impl Stage {
    /// The wire code 0 ..= 46.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The stage of a wire code, `None` outside 0 ..= 46.
    pub fn from_code(code: u8) -> Option<Stage> {
        Stage::ALL.get(usize::from(code)).copied()
    }

    /// The stage of a JSON name, `None` if unknown.
    pub fn from_name(name: &str) -> Option<Stage> {
        Stage::ALL.into_iter().find(|s| s.name() == name)
    }

    /// `true` only for [`Stage::Valid`].
    pub const fn is_valid(self) -> bool {
        matches!(self, Stage::Valid)
    }
}

impl fmt::Display for Stage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is not one of the stages of docs/model.md §5.2.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnknownStage(pub String);

impl fmt::Display for UnknownStage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "unknown stage `{}`", self.0)
    }
}

impl std::error::Error for UnknownStage {}

impl FromStr for Stage {
    type Err = UnknownStage;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Stage::from_name(s).ok_or_else(|| UnknownStage(s.to_string()))
    }
}

/// The evaluation group in which a `numeric_error` occurred; the penalty is the top of the group's
/// bands (docs/model.md §5.1, §5.2 code 46).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NumericErrorGroup {
    /// Input check and parameter checks (groups 1–2): 1e14.
    InputOrParameters,
    /// Reference points (group 3): 1e13.
    ReferencePoints,
    /// Trajectory (group 4): 1e9.
    Trajectory,
    /// Post-trajectory checks and objectives (group 5): 1e7.
    PostTrajectory,
}

impl NumericErrorGroup {
    /// The penalty value of a numeric error in this group.
    pub const fn fval(self) -> f64 {
        match self {
            NumericErrorGroup::InputOrParameters => 1e14,
            NumericErrorGroup::ReferencePoints => 1e13,
            NumericErrorGroup::Trajectory => 1e9,
            NumericErrorGroup::PostTrajectory => 1e7,
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Wire spelling: codes as `u32` (the record stores them as exact `f64` integers)
// ---------------------------------------------------------------------------------------------

/// Stage names by wire code (`stage_code` of a record), docs/model.md §5.2; the index is the code.
pub const STAGE_NAMES: [&str; N_STAGES] = {
    let mut names = [""; N_STAGES];
    let mut i = 0;
    while i < N_STAGES {
        names[i] = Stage::ALL[i].name();
        i += 1;
    }
    names
};

/// Stage code of a valid particle (docs/model.md §5.2).
pub const STAGE_VALID: u32 = Stage::Valid.code() as u32;
/// Stage code `invalid_input` (docs/model.md §5.2): wrong length or non-finite parameters.
pub const STAGE_INVALID_INPUT: u32 = Stage::InvalidInput.code() as u32;
/// Stage code `numeric_error` (docs/model.md §5.2).
pub const STAGE_NUMERIC_ERROR: u32 = Stage::NumericError.code() as u32;
/// Penalty `fval` of the stage `invalid_input` (docs/model.md §5.2).
pub const FVAL_INVALID_INPUT: f64 = Stage::InvalidInput.band().lo;

/// Name of a stage code, `None` outside 0 ..= 46.
pub fn stage_name(code: u32) -> Option<&'static str> {
    STAGE_NAMES.get(code as usize).copied()
}

/// Stage code of a name of docs/model.md §5.2.
pub fn stage_code(name: &str) -> Option<u32> {
    Stage::from_name(name).map(|s| u32::from(s.code()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_names_round_trip() {
        assert_eq!(Stage::ALL.len(), 47);
        for (c, s) in Stage::ALL.into_iter().enumerate() {
            assert_eq!(usize::from(s.code()), c);
            assert_eq!(Stage::from_code(s.code()), Some(s));
            assert_eq!(Stage::from_name(s.name()), Some(s));
            assert_eq!(s.to_string().parse::<Stage>().unwrap(), s);
            assert_eq!((STAGE_NAMES[c], stage_code(s.name())), (s.name(), Some(c as u32)));
        }
        assert_eq!(Stage::from_code(47), None);
        assert_eq!("traj_ik_fail".parse::<Stage>().unwrap_err().to_string(), "unknown stage `traj_ik_fail`");
        assert_eq!(STAGE_NAMES[0], "valid");
        assert_eq!(STAGE_NAMES[22], "traj_ik_failed");
        assert_eq!(STAGE_NAMES[26], "ref_assembly_mode");
        assert_eq!(STAGE_NAMES[35], "ref_leg_too_short");
        assert_eq!(STAGE_NAMES[36], "param_conic_base_near_axis");
        assert_eq!(&STAGE_NAMES[44..], ["param_mirror_ratio", "invalid_input", "numeric_error"]);
        let mut sorted = STAGE_NAMES;
        sorted.sort_unstable();
        assert!(sorted.windows(2).all(|w| w[0] < w[1]), "names are unique");
        assert_eq!((stage_name(45), stage_name(47), stage_code("nope")), (Some("invalid_input"), None, None));
        assert_eq!((STAGE_VALID, STAGE_INVALID_INPUT, STAGE_NUMERIC_ERROR), (0, 45, 46));
        assert_eq!(FVAL_INVALID_INPUT, 1e14);
        assert!(Stage::Valid.is_valid() && !Stage::ActuatorTorque.is_valid());
    }

    #[test]
    fn bands_are_disjoint_and_ordered_by_code() {
        // design_yield_strength (design opt. on) and material_stress (off) are alternatives that
        // share [3e5, 4e5); numeric_error reuses group tops. Every other pair is strictly ordered.
        let alternatives = |a: Stage, b: Stage| {
            matches!((a, b), (Stage::DesignYieldStrength, Stage::MaterialStress))
                || a == Stage::NumericError
                || b == Stage::NumericError
        };
        for (i, a) in Stage::ALL.into_iter().enumerate() {
            let ba = a.band();
            assert!(ba.min_value() <= ba.max_value(), "{a}");
            assert!(ba.contains(ba.min_value()) && ba.contains(ba.max_value()), "{a}");
            for b in Stage::ALL[i + 1..].iter().copied().filter(|&b| !alternatives(a, b)) {
                assert!(ba.max_value() < b.band().min_value(), "{a} vs {b}");
            }
        }
        assert!(!Stage::TrajActuationSingularity.band().contains(5e8));
        assert!(Stage::RefIkFailed.band().contains(9.5e10));
        assert!(!Stage::Valid.band().contains(1e3) && !Stage::Valid.band().contains(f64::NAN));
        assert!(Stage::DesignError.band().is_constant() && !Stage::Valid.band().is_constant());
        let top = Stage::NumericError.band();
        let groups = [
            NumericErrorGroup::InputOrParameters,
            NumericErrorGroup::ReferencePoints,
            NumericErrorGroup::Trajectory,
            NumericErrorGroup::PostTrajectory,
        ];
        assert!(groups.iter().all(|g| top.contains(g.fval())));
    }

    #[test]
    fn clamp_keeps_values_inside_open_ends() {
        let b = Band::half_open(1e3, 1e4);
        assert_eq!((b.clamp(0.0), b.clamp(5e3), b.clamp(f64::NAN)), (1e3, 5e3, b.max_value()));
        assert!(b.max_value() < 1e4 && b.contains(b.clamp(f64::INFINITY)));
        let o = Band::open(5e8, 6e8);
        assert!(o.clamp(f64::NEG_INFINITY) > 5e8 && o.contains(o.min_value()));
    }
}
