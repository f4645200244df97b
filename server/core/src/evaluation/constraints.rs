//! Raw constraint values G (docs/model.md §5.4): one dimensionless value per task limit, ≤ 0 feasible,
//! NaN (`null` on the wire) where the evaluation ended before the quantity was computed.
//!
//! The names and their order are [`Constraint`]'s; [`ConstraintValues`] holds one value per name.

use super::stage::Penalty;
use crate::task::Constraint;

/// G of a quantity that was not reached; to be treated as violated (docs/model.md §5.4).
pub const UNREACHED: f64 = f64::NAN;

/// Scale of the self-collision value `−d_min/0.02 m` (m).
pub const SELF_COLLISION_SCALE: f64 = 0.02;

/// Scale of the installation-space value `d_out/0.01 m` (m).
pub const INSTALLATION_SPACE_SCALE: f64 = 0.01;

/// Scale of the obstacle value `depth/0.01 m` (m).
pub const OBSTACLE_SCALE: f64 = 0.01;

/// Upper limit: `value/limit − 1`.
#[inline]
pub fn upper_limit(value: f64, limit: f64) -> f64 {
    value / limit - 1.0
}

/// Lower limit: `1 − value/limit`.
#[inline]
pub fn lower_limit(value: f64, limit: f64) -> f64 {
    1.0 - value / limit
}

/// G of one of the limit constraints: [`lower_limit`] for detection torque, clamping angle and
/// clamping distance, [`upper_limit`] for condition, position error, material stress, actuator
/// torque and the joint constraints (there `value` = worst ratio `max_j x_j/x_max,j`, `limit` = 1).
/// [`UNREACHED`] for the geometric and hierarchy constraints, which have their own functions.
pub fn limit_value(constraint: Constraint, value: f64, limit: f64) -> f64 {
    match constraint {
        Constraint::SelfCollision
        | Constraint::InstallationSpace
        | Constraint::Obstacle
        | Constraint::Hierarchy => UNREACHED,
        c if c.is_lower_limit() => lower_limit(value, limit),
        _ => upper_limit(value, limit),
    }
}

/// `self_collision`: `−d_min/0.02 m`, `d_min` = smallest signed §6 distance (m, < 0 = collision).
#[inline]
pub fn self_collision(d_min: f64) -> f64 {
    -d_min / SELF_COLLISION_SCALE
}

/// `installation_space`: `d_out/0.01 m`, `d_out` = largest signed distance outside (m, ≤ 0 inside).
#[inline]
pub fn installation_space(d_out: f64) -> f64 {
    d_out / INSTALLATION_SPACE_SCALE
}

/// `obstacle`: `depth/0.01 m`, `depth` = largest signed penetration depth (m, ≤ 0 = clear).
#[inline]
pub fn obstacle(depth: f64) -> f64 {
    depth / OBSTACLE_SCALE
}

/// `hierarchy`: `1 + log10(fval/1e3)` if the particle is invalid, −1 if valid.
pub fn hierarchy(penalty: &Penalty) -> f64 {
    if penalty.stage().is_valid() { -1.0 } else { 1.0 + (penalty.value() / 1e3).log10() }
}

/// One G per [`Constraint`] (indexed by the enum, docs/model.md §5.4 order), [`UNREACHED`] until set.
#[derive(Clone, Copy, Debug)]
pub struct ConstraintValues {
    values: [f64; Constraint::ALL.len()],
}

impl Default for ConstraintValues {
    fn default() -> Self {
        Self::new()
    }
}

impl ConstraintValues {
    /// Every value [`UNREACHED`].
    pub const fn new() -> Self {
        Self { values: [UNREACHED; Constraint::ALL.len()] }
    }

    /// The value of `constraint` (NaN if not set).
    #[inline]
    pub fn get(&self, constraint: Constraint) -> f64 {
        self.values[constraint as usize]
    }

    /// Sets the value of `constraint`.
    #[inline]
    pub fn set(&mut self, constraint: Constraint, g: f64) {
        self.values[constraint as usize] = g;
    }

    /// All values in [`Constraint::ALL`] order.
    pub fn as_array(&self) -> &[f64; Constraint::ALL.len()] {
        &self.values
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signs_and_scales() {
        assert!((upper_limit(600.0, 500.0) - 0.2).abs() < 1e-15);
        assert!(upper_limit(400.0, 500.0) < 0.0);
        assert_eq!(lower_limit(2.5, 5.0), 0.5);
        assert!(lower_limit(6.0, 5.0) < 0.0);
        assert_eq!(limit_value(Constraint::DetectionTorque, 2.5, 5.0), 0.5);
        assert_eq!(limit_value(Constraint::ActuatorTorque, 45.0, 30.0), 0.5);
        assert_eq!(limit_value(Constraint::JointVelocity, 1.25, 1.0), 0.25);
        assert!(limit_value(Constraint::Obstacle, 1.0, 1.0).is_nan());
        assert_eq!(self_collision(-0.01), 0.5);
        assert_eq!(self_collision(0.04), -2.0);
        assert_eq!(installation_space(0.005), 0.5);
        assert_eq!(obstacle(-0.02), -2.0);
    }

    #[test]
    fn hierarchy_value() {
        assert_eq!(hierarchy(&Penalty::valid(400.0)), -1.0);
        assert_eq!(hierarchy(&Penalty::invalid_input()), 12.0);
        assert_eq!(hierarchy(&Penalty::traj_inactive_joint()), 6.0);
        let h = hierarchy(&Penalty::actuator_torque(0.0));
        assert!((1.0..2.0).contains(&h), "{h}");
        // Monotone in the penalty: more severe stages give larger G.
        let a = hierarchy(&Penalty::ref_ik_failed(1, 24));
        let b = hierarchy(&Penalty::traj_ik_failed(1, 561));
        assert!(a > b && b > 0.0);
    }

    #[test]
    fn values_start_unreached() {
        let mut g = ConstraintValues::new();
        assert!(g.as_array().iter().all(|v| v.is_nan()));
        g.set(Constraint::Hierarchy, -1.0);
        g.set(Constraint::Condition, 0.25);
        assert_eq!(g.get(Constraint::Hierarchy), -1.0);
        assert_eq!(g.as_array()[0], 0.25);
        assert_eq!(g.as_array()[13], -1.0);
        assert!(g.get(Constraint::Obstacle).is_nan());
    }
}
