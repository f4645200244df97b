//! Task limits (docs/model.md §4.3) and the names of the raw constraint values G (docs/model.md §5.4).
//!
//! All values are SI and radians. The seven limits from the condition number to the
//! actuator torque carry a `hard` flag: hard limits give their penalty band and discard the
//! particle, soft ones only show in the constraint values (docs/model.md §4.3, §5.2).

use std::f64::consts::PI;
use std::fmt;

use crate::kinematics::TrajIkLimits;
use crate::robot::JointKind;

/// Joints moving less than this over the trajectory are inactive (rad, docs/model.md §4.3).
pub const INACTIVE_JOINT_TOLERANCE: f64 = 1e-8;

/// `arcsec` (″) in rad, evaluated as `a/3600·π/180` (the expression of
/// `kinematics::ACTUATOR_RESOLUTION` for 7″).
#[inline]
pub fn arcsec_to_rad(arcsec: f64) -> f64 {
    arcsec / 3600.0 * PI / 180.0
}

/// One limit value with its hard/soft flag (docs/model.md §4.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limit {
    /// The threshold (SI units, rad).
    pub value: f64,
    /// `true`: a violation gives the limit's band and discards the particle; `false`: it is
    /// only reported (G > 0).
    pub hard: bool,
}

impl Limit {
    /// A hard limit.
    pub const fn hard(value: f64) -> Self {
        Self { value, hard: true }
    }

    /// A soft limit.
    pub const fn soft(value: f64) -> Self {
        Self { value, hard: false }
    }
}

/// Allowed joint spans per joint kind (rad): circular span at the IK points, max − min on
/// the trajectory (docs/model.md §4.3). Passive revolute and the last spherical coordinate are
/// unlimited.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointSpanLimits {
    /// Actuated joint (default 400°).
    pub actuated: f64,
    /// Universal-joint coordinates (default 180°).
    pub universal: f64,
    /// First two spherical-joint coordinates (default 120°).
    pub spherical: f64,
}

impl JointSpanLimits {
    /// 400° / 180° / 120° (docs/model.md §4.3).
    pub fn default_spans() -> Self {
        Self { actuated: 400f64.to_radians(), universal: 180f64.to_radians(), spherical: 120f64.to_radians() }
    }

    /// The allowed span of a joint of `kind` (rad); `∞` for `R` and `S*`.
    #[inline]
    pub fn for_kind(&self, kind: JointKind) -> f64 {
        match kind {
            JointKind::Actuated => self.actuated,
            JointKind::Universal => self.universal,
            JointKind::Spherical => self.spherical,
            JointKind::Revolute | JointKind::SphericalLast => f64::INFINITY,
        }
    }
}

/// Joint velocity or acceleration limits: actuated joint and passive joints (rad/s or rad/s²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointRateLimits {
    /// Actuated joint (joint 1).
    pub actuated: f64,
    /// Every passive joint coordinate.
    pub passive: f64,
}

impl JointRateLimits {
    /// The limit of a joint of `kind`.
    #[inline]
    pub fn for_kind(&self, kind: JointKind) -> f64 {
        if kind == JointKind::Actuated { self.actuated } else { self.passive }
    }
}

/// Task-file keys of the seven limits with a hard/soft flag, in constraint order; each is also
/// the name of its raw constraint value (docs/model.md §4.3, §5.4).
pub const FLAGGED_LIMITS: [&str; 7] = [
    "condition",
    "position_error",
    "material_stress",
    "detection_torque",
    "clamping_angle",
    "clamping_distance",
    "actuator_torque",
];

/// All limits of a task (docs/model.md §4.3), SI units and rad.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Joint spans per kind.
    pub joint_span: JointSpanLimits,
    /// Joint velocities (default 8 rad/s actuated, 20 rad/s passive).
    pub joint_velocity: JointRateLimits,
    /// Joint accelerations (default 100 rad/s² for all joints).
    pub joint_acceleration: JointRateLimits,
    /// `cond(Φ_q,i)` at points and samples (default 1e5).
    pub leg_singularity: f64,
    /// `cond(J_q,x leg rows)` on the trajectory (default 1e4).
    pub leg_singularity_traj: f64,
    /// `cond(J_qa_x)` (1e12, always caught, docs/model.md §11).
    pub actuation_singularity: f64,
    /// Largest joint jump against the prediction on the trajectory (default 5°, docs/model.md §2.4).
    pub configuration_jump: f64,
    /// Check for joints constant over the trajectory (default on).
    pub inactive_joint: bool,
    /// Upper limit of `max cond(J_x_qa)` (custom: none; HRC 500, hard).
    pub condition: Option<Limit>,
    /// Upper limit of the position error (m; custom: none; HRC 500 µm, hard).
    pub position_error: Option<Limit>,
    /// Encoder resolution `Δq_a` of the position error (rad; default 7″, docs/model.md §2.5).
    pub encoder_resolution: f64,
    /// Upper limit of the material stress ratio `f_ms` (custom 1.0, HRC 0.5; hard).
    pub material_stress: Limit,
    /// Lower limit of the detection torque f1 (Nm; custom: none; HRC 5 Nm, soft).
    pub detection_torque: Option<Limit>,
    /// Lower limit of the clamping angle f2 (rad; custom: none; HRC 30°, soft).
    pub clamping_angle: Option<Limit>,
    /// Lower limit of the clamping distance f3 (m; custom: none; HRC 0.03 m, soft).
    pub clamping_distance: Option<Limit>,
    /// Upper limit of the actuator torque f5 (Nm; custom: none; HRC 30 Nm, soft).
    pub actuator_torque: Option<Limit>,
    /// Upper limit of the leg reach `L_leg` (m; `param_chain_length`).
    pub max_chain_length: Option<f64>,
    /// Upper limit of the platform/base radius ratio (`param_platform_base_ratio`).
    pub max_platform_base_ratio: Option<f64>,
    /// Yield strength `R_e` of the link material (Pa; default 300 MPa, docs/model.md §3.4).
    pub yield_strength: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self::custom_default()
    }
}

impl Limits {
    /// The custom-task defaults of docs/model.md §4.3.
    pub fn custom_default() -> Self {
        Self {
            joint_span: JointSpanLimits::default_spans(),
            joint_velocity: JointRateLimits { actuated: 8.0, passive: 20.0 },
            joint_acceleration: JointRateLimits { actuated: 100.0, passive: 100.0 },
            leg_singularity: 1e5,
            leg_singularity_traj: 1e4,
            actuation_singularity: 1e12,
            configuration_jump: 5f64.to_radians(),
            inactive_joint: true,
            condition: None,
            position_error: None,
            encoder_resolution: arcsec_to_rad(7.0),
            material_stress: Limit::hard(1.0),
            detection_torque: None,
            clamping_angle: None,
            clamping_distance: None,
            actuator_torque: None,
            max_chain_length: None,
            max_platform_base_ratio: None,
            yield_strength: 300e6,
        }
    }

    /// The HRC limits (docs/model.md §4.3, §4.4): hard cond < 500, position error < 500 µm,
    /// stress < 50 %; soft f1 > 5 Nm, f2 > 30°, f3 > 3 cm, f5 < 30 Nm.
    pub fn hrc() -> Self {
        Self {
            condition: Some(Limit::hard(500.0)),
            position_error: Some(Limit::hard(500e-6)),
            material_stress: Limit::hard(0.5),
            detection_torque: Some(Limit::soft(5.0)),
            clamping_angle: Some(Limit::soft(30f64.to_radians())),
            clamping_distance: Some(Limit::soft(0.03)),
            actuator_torque: Some(Limit::soft(30.0)),
            ..Self::custom_default()
        }
    }

    /// Checks every value; the error names the task-file key below `[limits]`
    /// (`condition.max`, `joint_span.actuated`, ...).
    pub fn validate(&self) -> Result<(), LimitError> {
        let check = |key: &'static str, value: f64, ok: bool, what: &str| {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(LimitError { key, reason: format!("must be finite and {what}, got {value}") })
            }
        };
        let pos = |key, v: f64| check(key, v, v > 0.0, "> 0");
        let cond = |key, v: f64| check(key, v, v > 1.0, "> 1 (a condition number is ≥ 1)");
        pos("joint_span.actuated", self.joint_span.actuated)?;
        pos("joint_span.universal", self.joint_span.universal)?;
        pos("joint_span.spherical", self.joint_span.spherical)?;
        pos("joint_velocity.actuated", self.joint_velocity.actuated)?;
        pos("joint_velocity.passive", self.joint_velocity.passive)?;
        pos("joint_acceleration.actuated", self.joint_acceleration.actuated)?;
        pos("joint_acceleration.passive", self.joint_acceleration.passive)?;
        cond("leg_singularity", self.leg_singularity)?;
        cond("leg_singularity_traj", self.leg_singularity_traj)?;
        cond("actuation_singularity", self.actuation_singularity)?;
        pos("configuration_jump", self.configuration_jump)?;
        if let Some(l) = self.condition {
            cond("condition.max", l.value)?;
        }
        if let Some(l) = self.position_error {
            pos("position_error.max", l.value)?;
        }
        pos("position_error.encoder_arcsec", self.encoder_resolution)?;
        pos("material_stress.max", self.material_stress.value)?;
        if let Some(l) = self.detection_torque {
            pos("detection_torque.min", l.value)?;
        }
        if let Some(l) = self.clamping_angle {
            check("clamping_angle.min", l.value, l.value > 0.0 && l.value < PI, "in (0°, 180°)")?;
        }
        if let Some(l) = self.clamping_distance {
            pos("clamping_distance.min", l.value)?;
        }
        if let Some(l) = self.actuator_torque {
            pos("actuator_torque.max", l.value)?;
        }
        if let Some(v) = self.max_chain_length {
            pos("max_chain_length", v)?;
        }
        if let Some(v) = self.max_platform_base_ratio {
            pos("max_platform_base_ratio", v)?;
        }
        pos("yield_strength", self.yield_strength)
    }
}

/// An invalid limit value.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct LimitError {
    /// Task-file key below `[limits]`.
    pub key: &'static str,
    /// What is wrong.
    pub reason: String,
}

/// The raw constraint values G of docs/model.md §5.4, in their reporting order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Constraint {
    /// `max cond(J_x_qa)` upper limit.
    Condition,
    /// Position-error upper limit.
    PositionError,
    /// Material-stress upper limit (after §7).
    MaterialStress,
    /// Detection-torque f1 lower limit.
    DetectionTorque,
    /// Clamping-angle f2 lower limit.
    ClampingAngle,
    /// Clamping-distance f3 lower limit.
    ClampingDistance,
    /// Actuator-torque f5 upper limit.
    ActuatorTorque,
    /// Joint spans.
    JointRange,
    /// Joint velocities.
    JointVelocity,
    /// Joint accelerations.
    JointAcceleration,
    /// Self-collision (`−d_min/0.02 m`).
    SelfCollision,
    /// Installation space (`d_out/0.01 m`).
    InstallationSpace,
    /// Obstacles (`depth/0.01 m`).
    Obstacle,
    /// Penalty hierarchy (`1 + log10(fval/1e3)` if invalid, −1 if valid).
    Hierarchy,
}

impl Constraint {
    /// All constraints in reporting order.
    pub const ALL: [Constraint; 14] = [
        Constraint::Condition,
        Constraint::PositionError,
        Constraint::MaterialStress,
        Constraint::DetectionTorque,
        Constraint::ClampingAngle,
        Constraint::ClampingDistance,
        Constraint::ActuatorTorque,
        Constraint::JointRange,
        Constraint::JointVelocity,
        Constraint::JointAcceleration,
        Constraint::SelfCollision,
        Constraint::InstallationSpace,
        Constraint::Obstacle,
        Constraint::Hierarchy,
    ];

    /// The JSON name (docs/model.md §5.4).
    pub fn name(self) -> &'static str {
        match self {
            Constraint::Condition => "condition",
            Constraint::PositionError => "position_error",
            Constraint::MaterialStress => "material_stress",
            Constraint::DetectionTorque => "detection_torque",
            Constraint::ClampingAngle => "clamping_angle",
            Constraint::ClampingDistance => "clamping_distance",
            Constraint::ActuatorTorque => "actuator_torque",
            Constraint::JointRange => "joint_range",
            Constraint::JointVelocity => "joint_velocity",
            Constraint::JointAcceleration => "joint_acceleration",
            Constraint::SelfCollision => "self_collision",
            Constraint::InstallationSpace => "installation_space",
            Constraint::Obstacle => "obstacle",
            Constraint::Hierarchy => "hierarchy",
        }
    }

    /// `true` for lower limits (`G = 1 − value/limit`), `false` for upper limits.
    pub fn is_lower_limit(self) -> bool {
        matches!(self, Constraint::DetectionTorque | Constraint::ClampingAngle | Constraint::ClampingDistance)
    }
}

impl fmt::Display for Constraint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One constraint as `prfit layout` lists it (docs/interfaces.md §3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConstraintInfo {
    /// Which constraint.
    pub constraint: Constraint,
    /// Whether a violation discards the particle.
    pub hard: bool,
    /// The threshold in SI units and rad; `None` where it depends on the joint kind
    /// (joint range, velocity, acceleration) or for the hierarchy value.
    pub limit: Option<f64>,
    /// Unit of the limit: `1`, `m`, `rad`, `Nm`.
    pub unit: &'static str,
}

impl Limits {
    /// The constraints of a task with these limits, in [`Constraint::ALL`] order: the limits
    /// from condition number to actuator torque where set (material stress always), joint
    /// range, velocity and acceleration, self-collision if `self_collision`, the installation
    /// space and the obstacles if the task defines them, and the hierarchy value.
    pub fn constraints(
        &self,
        self_collision: bool,
        installation_space: bool,
        obstacles: bool,
    ) -> Vec<ConstraintInfo> {
        let info = |constraint, limit: Option<Limit>, unit| {
            limit.map(|l| ConstraintInfo { constraint, hard: l.hard, limit: Some(l.value), unit })
        };
        let always = |constraint, limit, unit| Some(ConstraintInfo { constraint, hard: true, limit, unit });
        [
            info(Constraint::Condition, self.condition, "1"),
            info(Constraint::PositionError, self.position_error, "m"),
            info(Constraint::MaterialStress, Some(self.material_stress), "1"),
            info(Constraint::DetectionTorque, self.detection_torque, "Nm"),
            info(Constraint::ClampingAngle, self.clamping_angle, "rad"),
            info(Constraint::ClampingDistance, self.clamping_distance, "m"),
            info(Constraint::ActuatorTorque, self.actuator_torque, "Nm"),
            always(Constraint::JointRange, None, "rad"),
            always(Constraint::JointVelocity, None, "rad/s"),
            always(Constraint::JointAcceleration, None, "rad/s^2"),
            self_collision.then(|| always(Constraint::SelfCollision, Some(0.0), "m")).flatten(),
            installation_space.then(|| always(Constraint::InstallationSpace, Some(0.0), "m")).flatten(),
            obstacles.then(|| always(Constraint::Obstacle, Some(0.0), "m")).flatten(),
            always(Constraint::Hierarchy, None, "1"),
        ]
        .into_iter()
        .flatten()
        .collect()
    }
}

// The task's view of the trajectory-IK event limits: kinematics knows the limits, the task sets them.
impl TrajIkLimits {
    /// The limits a task sets (docs/model.md §4.3).
    pub fn from_limits(limits: &Limits) -> Self {
        Self {
            max_jump: limits.configuration_jump,
            ik_singularity: limits.leg_singularity,
            leg_singularity: limits.leg_singularity_traj,
            actuation_singularity: limits.actuation_singularity,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::ACTUATOR_RESOLUTION;

    #[test]
    fn defaults_follow_the_table() {
        let c = Limits::custom_default();
        let deg = f64::to_radians;
        assert_eq!(c.joint_span.for_kind(JointKind::Actuated), deg(400.0));
        assert_eq!(c.joint_span.for_kind(JointKind::Universal), deg(180.0));
        assert_eq!(c.joint_span.for_kind(JointKind::Spherical), deg(120.0));
        assert_eq!(c.joint_span.for_kind(JointKind::Revolute), f64::INFINITY);
        assert_eq!(c.joint_span.for_kind(JointKind::SphericalLast), f64::INFINITY);
        assert_eq!(c.joint_velocity.for_kind(JointKind::Actuated), 8.0);
        assert_eq!(c.joint_velocity.for_kind(JointKind::Universal), 20.0);
        assert_eq!(c.joint_acceleration.for_kind(JointKind::Revolute), 100.0);
        assert_eq!((c.leg_singularity, c.leg_singularity_traj, c.actuation_singularity), (1e5, 1e4, 1e12));
        assert_eq!(c.configuration_jump, deg(5.0));
        assert!(c.inactive_joint);
        assert_eq!(c.encoder_resolution, ACTUATOR_RESOLUTION);
        assert_eq!(c.material_stress, Limit::hard(1.0));
        assert!(c.condition.is_none() && c.position_error.is_none() && c.actuator_torque.is_none());
        assert_eq!(c.yield_strength, 300e6);
        assert_eq!(Limits::default(), c);
        c.validate().unwrap();

        let h = Limits::hrc();
        h.validate().unwrap();
        assert_eq!(h.condition, Some(Limit { value: 500.0, hard: true }));
        assert_eq!(h.position_error, Some(Limit { value: 5e-4, hard: true }));
        assert_eq!(h.material_stress, Limit { value: 0.5, hard: true });
        assert_eq!(h.detection_torque, Some(Limit { value: 5.0, hard: false }));
        assert_eq!(h.clamping_angle, Some(Limit { value: deg(30.0), hard: false }));
        assert_eq!(h.clamping_distance, Some(Limit { value: 0.03, hard: false }));
        assert_eq!(h.actuator_torque, Some(Limit { value: 30.0, hard: false }));
        assert_eq!(Limits { joint_span: c.joint_span, ..h }.joint_velocity, c.joint_velocity);
    }

    #[test]
    fn validation_names_the_key() {
        let base = Limits::hrc();
        for (want, l) in [
            ("condition.max", Limits { condition: Some(Limit::hard(1.0)), ..base }),
            ("position_error.max", Limits { position_error: Some(Limit::hard(-1.0)), ..base }),
            ("clamping_angle.min", Limits { clamping_angle: Some(Limit::soft(4.0)), ..base }),
            ("material_stress.max", Limits { material_stress: Limit::hard(f64::NAN), ..base }),
            ("yield_strength", Limits { yield_strength: 0.0, ..base }),
            (
                "joint_span.universal",
                Limits { joint_span: JointSpanLimits { universal: 0.0, ..base.joint_span }, ..base },
            ),
            ("leg_singularity_traj", Limits { leg_singularity_traj: 0.5, ..base }),
        ] {
            assert_eq!(l.validate().unwrap_err().key, want);
        }
    }

    #[test]
    fn constraint_lists() {
        let names = |v: Vec<ConstraintInfo>| v.iter().map(|c| c.constraint.name()).collect::<Vec<_>>();
        let hrc = Limits::hrc().constraints(true, true, false);
        assert_eq!(names(hrc.clone())[..7], FLAGGED_LIMITS);
        assert_eq!(
            names(hrc.clone())[7..],
            [
                "joint_range",
                "joint_velocity",
                "joint_acceleration",
                "self_collision",
                "installation_space",
                "hierarchy"
            ]
        );
        assert_eq!(hrc.iter().filter(|c| !c.hard).count(), 4);
        assert_eq!(hrc[1].limit, Some(5e-4));
        assert_eq!(
            names(Limits::custom_default().constraints(false, false, true)),
            [
                "material_stress",
                "joint_range",
                "joint_velocity",
                "joint_acceleration",
                "obstacle",
                "hierarchy"
            ]
        );
        assert!(Constraint::ClampingAngle.is_lower_limit() && !Constraint::Condition.is_lower_limit());
        assert_eq!(Constraint::ALL.len(), 14);
        assert_eq!(Constraint::Obstacle.to_string(), "obstacle");
    }
}
