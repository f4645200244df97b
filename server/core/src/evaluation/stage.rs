//! Penalty values of the hierarchical constraints (docs/model.md §5.2).
//!
//! A [`Stage`] names the first violated constraint of a particle (or `valid`); its wire code is
//! monotone in severity and every stage owns a disjoint [`Band`] of penalty values `fval`. Codes,
//! names and bands are defined in `prfit-vocab` (shared with the wire format) and re-exported
//! here. A [`Penalty`] is a stage together with its value, built by one constructor per stage that
//! evaluates the "value" column of the table and keeps the result inside the band.

use std::f64::consts::{FRAC_PI_2, PI};

use super::objectives::normalize;
use crate::math::sat;
use crate::task::Objective;

pub use prfit_vocab::stage::{Band, N_STAGES, NumericErrorGroup, Stage, UnknownStage};

/// The outcome of the hierarchical constraints: a stage and its penalty value `fval` inside the
/// stage's band (docs/model.md §5.2).
///
/// Built only by the per-stage constructors, which evaluate the "value" column and clamp it into
/// the band ([`Band::clamp`]): inputs that do not describe a violation give the band's lower end,
/// unbounded ones (∞, `n = N`, `sat(∞) = 1`) the largest value below an open upper end, NaN the
/// largest value of the band. Constructors named after a stage take the same inputs as the table:
/// physical values in SI units (rad, m, Nm), or `sample`/`n_samples` for the trajectory fail ratio
/// `FR = 1 − k/N_t` (k = index of the first violating sample, sample 0 = first key pose, §4.1), or
/// counts `n`/`N` for the reference-point fractions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Penalty {
    stage: Stage,
    value: f64,
}

/// `1 − k/N_t` (docs/model.md §5.2).
fn fail_ratio(sample: usize, n_samples: usize) -> f64 {
    1.0 - sample as f64 / n_samples as f64
}

/// `n/N` (docs/model.md §5.2); NaN for `N = 0` (clamped to the band top).
fn fraction(n: usize, total: usize) -> f64 {
    n as f64 / total as f64
}

impl Penalty {
    fn banded(stage: Stage, raw: f64) -> Self {
        Self { stage, value: stage.band().clamp(raw) }
    }

    fn constant(stage: Stage) -> Self {
        Self { stage, value: stage.band().lo }
    }

    /// The stage.
    pub fn stage(&self) -> Stage {
        self.stage
    }

    /// The penalty value `fval` (for `valid`: the aggregate).
    pub fn value(&self) -> f64 {
        self.value
    }

    /// Code 0: the weighted mean of the enabled normalized objectives (each ≤ 999.999, docs/model.md §5.3).
    pub fn valid(aggregate: f64) -> Self {
        Self::banded(Stage::Valid, aggregate)
    }

    /// Code 1: `1e3(1 + 9ν_f5)` from the maximum actuator torque `tau_max` (Nm).
    pub fn actuator_torque(tau_max: f64) -> Self {
        let nu = normalize(Objective::F5, tau_max) / 1e3;
        Self::banded(Stage::ActuatorTorque, 1e3 * (1.0 + 9.0 * nu))
    }

    /// Code 2: `1e5 + 3e5·sat(r_min − 1)`, `r_min` = best achievable `f_ms/f_lim` of §7.
    pub fn design_yield_strength(r_min: f64) -> Self {
        Self::banded(Stage::DesignYieldStrength, 1e5 + 3e5 * sat(r_min - 1.0))
    }

    /// Code 3: `3e5 + 1e5·sat(f_ms/f_lim − 1)` (material stress `f_ms` and its limit, both
    /// dimensionless).
    pub fn material_stress(f_ms: f64, f_lim: f64) -> Self {
        Self::banded(Stage::MaterialStress, 3e5 + 1e5 * sat(f_ms / f_lim - 1.0))
    }

    /// Code 4: `4e5 + 4e5·sat(100c)`, `c` = §6.3 collision measure with enlarged capsules.
    pub fn design_self_collision(c: f64) -> Self {
        Self::banded(Stage::DesignSelfCollision, 4e5 + 4e5 * sat(100.0 * c))
    }

    /// Code 5: constant 9.9e5.
    pub fn design_error() -> Self {
        Self::constant(Stage::DesignError)
    }

    /// Code 6: `2e6 + 1e6ν_f1` from the detection torque `tau_det` (Nm).
    pub fn detection_torque(tau_det: f64) -> Self {
        let nu = normalize(Objective::F1, tau_det) / 1e3;
        Self::banded(Stage::DetectionTorque, 2e6 + 1e6 * nu)
    }

    /// Code 7: `3e6 + 1e6ν_f2` from the clamping angle `theta_min` (rad).
    pub fn clamping_angle(theta_min: f64) -> Self {
        let nu = normalize(Objective::F2, theta_min) / 1e3;
        Self::banded(Stage::ClampingAngle, 3e6 + 1e6 * nu)
    }

    /// Code 8: `4e6 + 1e6ν_f3` from the clamping distance `d_min` (m).
    pub fn clamping_distance(d_min: f64) -> Self {
        let nu = normalize(Objective::F3, d_min) / 1e3;
        Self::banded(Stage::ClampingDistance, 4e6 + 1e6 * nu)
    }

    /// Code 9: `5e6 + 1e6ν_pe`, `ν_pe = sat(e_max/1.5e-4)`, `e_max` = position error (m).
    pub fn position_error(e_max: f64) -> Self {
        Self::banded(Stage::PositionError, 5e6 + 1e6 * sat(e_max / 1.5e-4))
    }

    /// Code 10: `6e6 + 4e6ν_c`, `ν_c = sat(ln(c_max)/20)`, `c_max` = largest `cond(J_x_qa)`.
    pub fn condition(c_max: f64) -> Self {
        Self::banded(Stage::Condition, 6e6 + 4e6 * sat(c_max.ln() / 20.0))
    }

    /// Code 11: `1.2e7 + 8e6·sat(depth)`, `depth` = largest obstacle penetration (m).
    pub fn traj_obstacle(depth: f64) -> Self {
        Self::banded(Stage::TrajObstacle, 1.2e7 + 8e6 * sat(depth))
    }

    /// Code 12: `2e7 + 1e7·sat(d_out)`, `d_out` = largest installation-space excess (m).
    pub fn traj_installation_space(d_out: f64) -> Self {
        Self::banded(Stage::TrajInstallationSpace, 2e7 + 1e7 * sat(d_out))
    }

    /// Code 13: `3e7 + 1e7·sat(100c)`, `c` = §6.3 collision measure.
    pub fn traj_self_collision(c: f64) -> Self {
        Self::banded(Stage::TrajSelfCollision, 3e7 + 1e7 * sat(100.0 * c))
    }

    /// Code 14: `1e7(4 + FR)`, first jump at trajectory sample `sample` of `n_samples`.
    pub fn traj_configuration_jump(sample: usize, n_samples: usize) -> Self {
        Self::banded(Stage::TrajConfigurationJump, 1e7 * (4.0 + fail_ratio(sample, n_samples)))
    }

    /// Code 15: `1e7(5 + sat(f − 1))`, `worst_ratio` = `f = max |q̈_j|/q̈_max,j`.
    pub fn traj_joint_acceleration(worst_ratio: f64) -> Self {
        Self::banded(Stage::TrajJointAcceleration, 1e7 * (5.0 + sat(worst_ratio - 1.0)))
    }

    /// Code 16: `1e7(6 + sat(f − 1))`, `worst_ratio` = `f = max |q̇_j|/q̇_max,j`.
    pub fn traj_joint_velocity(worst_ratio: f64) -> Self {
        Self::banded(Stage::TrajJointVelocity, 1e7 * (6.0 + sat(worst_ratio - 1.0)))
    }

    /// Code 17: `1e7(8 + sat(ρ/0.3))`, `ρ = worst_ratio − 1`, `worst_ratio = max_j span_j/allowed_j`
    /// (spans max − min).
    pub fn traj_joint_range(worst_ratio: f64) -> Self {
        Self::banded(Stage::TrajJointRange, 1e7 * (8.0 + sat((worst_ratio - 1.0) / 0.3)))
    }

    /// Code 18: constant 1e8.
    pub fn traj_inactive_joint() -> Self {
        Self::constant(Stage::TrajInactiveJoint)
    }

    /// Code 19: `1e8(4 + FR)`, first violation at trajectory sample `sample` of `n_samples`.
    pub fn traj_leg_singularity(sample: usize, n_samples: usize) -> Self {
        Self::banded(Stage::TrajLegSingularity, 1e8 * (4.0 + fail_ratio(sample, n_samples)))
    }

    /// Code 20: constant 5e8.
    pub fn traj_ik_singularity() -> Self {
        Self::constant(Stage::TrajIkSingularity)
    }

    /// Code 21: `1e8(5 + FR)` in the open band `(5e8, 6e8)`, first violation at trajectory sample
    /// `sample` of `n_samples`.
    pub fn traj_actuation_singularity(sample: usize, n_samples: usize) -> Self {
        Self::banded(Stage::TrajActuationSingularity, 1e8 * (5.0 + fail_ratio(sample, n_samples)))
    }

    /// Code 22: `1e8(6 + 4FR)`, IK failed first at trajectory sample `sample` of `n_samples`.
    pub fn traj_ik_failed(sample: usize, n_samples: usize) -> Self {
        Self::banded(Stage::TrajIkFailed, 1e8 * (6.0 + 4.0 * fail_ratio(sample, n_samples)))
    }

    /// Code 23: `1e9(1 + sat(depth))`, `depth` = largest obstacle penetration (m).
    pub fn ref_obstacle(depth: f64) -> Self {
        Self::banded(Stage::RefObstacle, 1e9 * (1.0 + sat(depth)))
    }

    /// Code 24: `1e9(2 + sat(d_out))`, `d_out` = largest installation-space excess (m).
    pub fn ref_installation_space(d_out: f64) -> Self {
        Self::banded(Stage::RefInstallationSpace, 1e9 * (2.0 + sat(d_out)))
    }

    /// Code 25: `3e9 + 5e8·sat(100c)`, `c` = §6.3 collision measure.
    pub fn ref_self_collision(c: f64) -> Self {
        Self::banded(Stage::RefSelfCollision, 3e9 + 5e8 * sat(100.0 * c))
    }

    /// Code 26: `5.4e9 + 1e8·n_mismatch/6`, `n_mismatch` = legs whose elbow sign does not match.
    pub fn ref_assembly_mode(n_mismatch: usize) -> Self {
        Self::banded(Stage::RefAssemblyMode, 5.4e9 + 1e8 * n_mismatch as f64 / 6.0)
    }

    /// Code 27: `1e9(6 + sat(ρ/0.3))`, `ρ = worst_ratio − 1`, `worst_ratio = max_j span_j/allowed_j`
    /// (circular spans).
    pub fn ref_joint_range(worst_ratio: f64) -> Self {
        Self::banded(Stage::RefJointRange, 1e9 * (6.0 + sat((worst_ratio - 1.0) / 0.3)))
    }

    /// Code 28: `1e9(7 + 0.5ν_pe)`, `ν_pe = sat(e_max/1.5e-4)`, `e_max` = position error (m).
    pub fn ref_position_error(e_max: f64) -> Self {
        Self::banded(Stage::RefPositionError, 1e9 * (7.0 + 0.5 * sat(e_max / 1.5e-4)))
    }

    /// Code 29: `1e9(7.5 + 0.5n/N)`, `n_violating` of `n_points` IK points over the limit.
    pub fn ref_condition(n_violating: usize, n_points: usize) -> Self {
        Self::banded(Stage::RefCondition, 1e9 * (7.5 + 0.5 * fraction(n_violating, n_points)))
    }

    /// Code 30: `1e9(8 + n/N)`, `n_violating` of `n_points` IK points with `cond(J_qa_x) > 1e12`.
    pub fn ref_actuation_singularity(n_violating: usize, n_points: usize) -> Self {
        Self::banded(Stage::RefActuationSingularity, 1e9 * (8.0 + fraction(n_violating, n_points)))
    }

    /// Code 31: `1e9(9 + n/N)`, `n_violating` of `n_points` IK points with `cond(Φ_q,i) > 1e5`.
    pub fn ref_leg_singularity(n_violating: usize, n_points: usize) -> Self {
        Self::banded(Stage::RefLegSingularity, 1e9 * (9.0 + fraction(n_violating, n_points)))
    }

    /// Code 32: `1e10 + 8.5e10·n_fail/N`, IK failed at `n_fail` of `n_points` IK points.
    pub fn ref_ik_failed(n_fail: usize, n_points: usize) -> Self {
        Self::banded(Stage::RefIkFailed, 1e10 + 8.5e10 * fraction(n_fail, n_points))
    }

    /// Code 33: constant 9.9e10.
    pub fn ref_ik_all_singular() -> Self {
        Self::constant(Stage::RefIkAllSingular)
    }

    /// Code 34: `1e11(1 + 9sat(ρ))`, `rho = max_{i,k}(‖B_i(x_k) − A_i‖ − L_leg)/L_leg`.
    pub fn ref_coupling_unreachable(rho: f64) -> Self {
        Self::banded(Stage::RefCouplingUnreachable, 1e11 * (1.0 + 9.0 * sat(rho)))
    }

    /// Code 35: `1e12(1 + 9sat(ρ))`, `rho = (|r_b − r_p| − L_leg)/L_leg`.
    pub fn ref_leg_too_short(rho: f64) -> Self {
        Self::banded(Stage::RefLegTooShort, 1e12 * (1.0 + 9.0 * sat(rho)))
    }

    /// Code 36: `1e13(1 + 0.5ρ)`, `ρ = 1 − δ/5°`, δ = distance of the conic base elevation `gamma`
    /// (rad) to {0, 90°, 180°}.
    pub fn param_conic_base_near_axis(gamma: f64) -> Self {
        let delta = gamma.abs().min((gamma - FRAC_PI_2).abs()).min((gamma - PI).abs());
        let rho = 1.0 - delta / 5f64.to_radians();
        Self::banded(Stage::ParamConicBaseNearAxis, 1e13 * (1.0 + 0.5 * rho))
    }

    /// Code 37: `1e13(1.5 + 0.5sat(γ_h/γ_max − 1))` (rad).
    pub fn param_conic_base_elevation(gamma_h: f64, gamma_max: f64) -> Self {
        Self::banded(Stage::ParamConicBaseElevation, 1e13 * (1.5 + 0.5 * sat(gamma_h / gamma_max - 1.0)))
    }

    /// Code 38: `1e13(3 + sat(ρ))`, `rho` = relative excess of `r_b,eff` over its absolute limits.
    pub fn param_base_size(rho: f64) -> Self {
        Self::banded(Stage::ParamBaseSize, 1e13 * (3.0 + sat(rho)))
    }

    /// Code 39: `1e13(4 + sat(ρ))`, `rho` = relative excess of `r_p,eff` over its absolute limits.
    pub fn param_platform_size(rho: f64) -> Self {
        Self::banded(Stage::ParamPlatformSize, 1e13 * (4.0 + sat(rho)))
    }

    /// Code 40: `1e13(6 − min_k L_k/L_min)` from the shortest segment `min_length` and the limit
    /// `l_min` (m).
    pub fn param_min_joint_distance(min_length: f64, l_min: f64) -> Self {
        Self::banded(Stage::ParamMinJointDistance, 1e13 * (6.0 - min_length / l_min))
    }

    /// Code 41: `1e13(6 + sat(φ/φ_max − 1))` from the base tilt `phi` and its limit (rad).
    pub fn param_base_tilt(phi: f64, phi_max: f64) -> Self {
        Self::banded(Stage::ParamBaseTilt, 1e13 * (6.0 + sat(phi / phi_max - 1.0)))
    }

    /// Code 42: `1e13(7 + sat(L_leg/L_max − 1))` (m).
    pub fn param_chain_length(l_leg: f64, l_max: f64) -> Self {
        Self::banded(Stage::ParamChainLength, 1e13 * (7.0 + sat(l_leg / l_max - 1.0)))
    }

    /// Code 43: `1e13(8 + sat(ratio/limit − 1))`, `ratio` = platform/base radius ratio.
    pub fn param_platform_base_ratio(ratio: f64, limit: f64) -> Self {
        Self::banded(Stage::ParamPlatformBaseRatio, 1e13 * (8.0 + sat(ratio / limit - 1.0)))
    }

    /// Code 44: `1e13(9 + sat(0.05 − r))`, `r = Σ|d|/Σ|a|` of the mirrored legs.
    pub fn param_mirror_ratio(r: f64) -> Self {
        Self::banded(Stage::ParamMirrorRatio, 1e13 * (9.0 + sat(0.05 - r)))
    }

    /// Code 45: constant 1e14.
    pub fn invalid_input() -> Self {
        Self::constant(Stage::InvalidInput)
    }

    /// Code 46: the top of `group`'s bands (1e14 / 1e13 / 1e9 / 1e7).
    pub fn numeric_error(group: NumericErrorGroup) -> Self {
        Self { stage: Stage::NumericError, value: group.fval() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every constructor except `valid` and `numeric_error`, fed with one scalar (counts and
    /// ratios derived from it), in code order.
    fn all_penalties(x: f64) -> Vec<Penalty> {
        // Sample index and counts from x: 0, small, equal to N and beyond N (N = 561).
        let n = 561usize;
        let k = if x.is_finite() && x >= 0.0 { (x.min(1e6)) as usize } else { 0 };
        let c = k.min(n);
        let scalar: [fn(f64) -> Penalty; 24] = [
            Penalty::actuator_torque,
            Penalty::design_yield_strength,
            Penalty::design_self_collision,
            Penalty::detection_torque,
            Penalty::clamping_angle,
            Penalty::clamping_distance,
            Penalty::position_error,
            Penalty::condition,
            Penalty::traj_obstacle,
            Penalty::traj_installation_space,
            Penalty::traj_self_collision,
            Penalty::traj_joint_acceleration,
            Penalty::traj_joint_velocity,
            Penalty::traj_joint_range,
            Penalty::ref_obstacle,
            Penalty::ref_installation_space,
            Penalty::ref_self_collision,
            Penalty::ref_joint_range,
            Penalty::ref_position_error,
            Penalty::ref_coupling_unreachable,
            Penalty::ref_leg_too_short,
            Penalty::param_conic_base_near_axis,
            Penalty::param_base_size,
            Penalty::param_platform_size,
        ];
        // Trajectory fail ratios (sample k of n) and reference-point fractions (c of n).
        let sampled: [fn(usize, usize) -> Penalty; 4] = [
            Penalty::traj_configuration_jump,
            Penalty::traj_leg_singularity,
            Penalty::traj_actuation_singularity,
            Penalty::traj_ik_failed,
        ];
        let counted: [fn(usize, usize) -> Penalty; 4] = [
            Penalty::ref_condition,
            Penalty::ref_actuation_singularity,
            Penalty::ref_leg_singularity,
            Penalty::ref_ik_failed,
        ];
        let constants: [fn() -> Penalty; 5] = [
            Penalty::design_error,
            Penalty::traj_inactive_joint,
            Penalty::traj_ik_singularity,
            Penalty::ref_ik_all_singular,
            Penalty::invalid_input,
        ];
        // Ratios against a limit, the mirror ratio, the count of wrong assembly modes.
        let others = [
            Penalty::material_stress(x, 0.5),
            Penalty::param_conic_base_elevation(x, 0.5),
            Penalty::param_min_joint_distance(x, 0.05),
            Penalty::param_base_tilt(x, 0.3),
            Penalty::param_chain_length(x, 2.0),
            Penalty::param_platform_base_ratio(x, 0.8),
            Penalty::param_mirror_ratio(x),
            Penalty::ref_assembly_mode(k),
        ];
        let mut all: Vec<Penalty> = (scalar.map(|f| f(x)).into_iter())
            .chain(sampled.map(|f| f(k, n)))
            .chain(counted.map(|f| f(c, n)))
            .chain(constants.map(|f| f()))
            .chain(others)
            .collect();
        all.sort_by_key(|p| p.stage().code());
        all
    }

    #[test]
    fn every_value_stays_in_its_band() {
        let inputs = [
            0.0,
            -0.0,
            1e-300,
            1e-9,
            0.02,
            0.5,
            0.999,
            1.0,
            1.5,
            2.0,
            5.0,
            100.0,
            560.0,
            561.0,
            600.0,
            1e12,
            1e300,
            f64::INFINITY,
            -1.0,
            -1e300,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for x in inputs {
            let ps = all_penalties(x);
            assert_eq!(ps.len(), 45);
            for (p, code) in ps.iter().zip(1u8..) {
                assert_eq!(p.stage().code(), code, "input {x}");
                assert!(p.stage().band().contains(p.value()), "{} = {} for input {x}", p.stage(), p.value());
            }
        }
        for x in [0.0, 500.0, 999.999, 1e3, f64::INFINITY, -1.0, f64::NAN] {
            assert!(Stage::Valid.band().contains(Penalty::valid(x).value()), "{x}");
        }
        assert_eq!(Penalty::valid(123.5).value(), 123.5);
        // Zero samples / points: the undefined fraction goes to the band top.
        assert_eq!(Penalty::ref_ik_failed(0, 0).value(), 9.5e10);
        assert_eq!(Penalty::traj_ik_failed(0, 0).value(), Stage::TrajIkFailed.band().max_value());
    }

    #[test]
    fn values_grow_with_severity_inside_bands() {
        assert!(Penalty::traj_ik_failed(10, 561).value() > Penalty::traj_ik_failed(500, 561).value());
        assert!(Penalty::ref_ik_failed(3, 24).value() < Penalty::ref_ik_failed(4, 24).value());
        assert!(Penalty::condition(600.0).value() < Penalty::condition(6000.0).value());
        assert!(Penalty::detection_torque(4.0).value() > Penalty::detection_torque(4.5).value());
        assert!(Penalty::clamping_distance(-0.01).value() > Penalty::clamping_distance(0.01).value());
        assert!(
            Penalty::param_min_joint_distance(0.01, 0.05).value()
                > Penalty::param_min_joint_distance(0.04, 0.05).value()
        );
        // Last trajectory sample: FR = 1/N_t > 0, strictly above traj_ik_singularity.
        let last = Penalty::traj_actuation_singularity(560, 561).value();
        assert!(last > 5e8 && (last - (5e8 + 1e8 / 561.0)).abs() < 1e-6);
    }

    #[test]
    fn hand_computed_values() {
        // sat(1) = 0.5 (atan(1) = π/4).
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
        assert!(close(Penalty::actuator_torque(100.0).value(), 5500.0));
        assert!(close(Penalty::material_stress(1.0, 0.5).value(), 3.5e5));
        assert!(close(Penalty::design_yield_strength(2.0).value(), 2.5e5));
        assert!(close(Penalty::design_self_collision(0.01).value(), 6e5));
        assert_eq!(Penalty::design_error().value(), 9.9e5);
        // f1 = 2 Nm: ν_f1 = sat(5) = 0.874334.
        assert!((Penalty::detection_torque(2.0).value() - 2.874334e6).abs() < 1.0);
        assert!(close(Penalty::clamping_angle(FRAC_PI_2).value(), 3.5e6));
        assert!(close(Penalty::clamping_distance(0.1).value(), 4.05e6));
        assert!(close(Penalty::position_error(1.5e-4).value(), 5.5e6));
        assert!(close(Penalty::condition(20f64.exp()).value(), 8e6));
        assert!(close(Penalty::traj_obstacle(1.0).value(), 1.6e7));
        assert!(close(Penalty::traj_self_collision(0.01).value(), 3.5e7));
        assert!(close(Penalty::traj_configuration_jump(5, 10).value(), 4.5e7));
        // k = 0 gives FR = 1, i.e. the excluded upper end: the largest value below it.
        assert_eq!(
            Penalty::traj_configuration_jump(0, 10).value(),
            Stage::TrajConfigurationJump.band().max_value()
        );
        assert!(close(Penalty::traj_joint_velocity(2.0).value(), 6.5e7));
        assert!(close(Penalty::traj_joint_range(1.3).value(), 8.5e7));
        assert!(close(Penalty::traj_leg_singularity(140, 560).value(), 4.75e8));
        assert!(close(Penalty::traj_ik_failed(140, 560).value(), 9e8));
        assert_eq!(Penalty::traj_inactive_joint().value(), 1e8);
        assert_eq!(Penalty::traj_ik_singularity().value(), 5e8);
        assert!(close(Penalty::ref_assembly_mode(3).value(), 5.45e9));
        assert!(close(Penalty::ref_joint_range(1.3).value(), 6.5e9));
        assert!(close(Penalty::ref_condition(6, 24).value(), 7.625e9));
        assert!(close(Penalty::ref_leg_singularity(12, 24).value(), 9.5e9));
        assert!(close(Penalty::ref_ik_failed(3, 24).value(), 1e10 + 8.5e10 / 8.0));
        assert_eq!(Penalty::ref_ik_failed(24, 24).value(), 9.5e10);
        assert_eq!(Penalty::ref_ik_all_singular().value(), 9.9e10);
        assert!(close(Penalty::ref_coupling_unreachable(1.0).value(), 5.5e11));
        assert!(close(Penalty::ref_leg_too_short(1.0).value(), 5.5e12));
        assert!(close(Penalty::param_conic_base_near_axis(87.5f64.to_radians()).value(), 1.25e13));
        assert!(close(Penalty::param_conic_base_near_axis(181f64.to_radians()).value(), 1.4e13));
        assert!(close(Penalty::param_base_size(1.0).value(), 3.5e13));
        assert!(close(Penalty::param_min_joint_distance(0.025, 0.05).value(), 5.5e13));
        assert!(close(Penalty::param_chain_length(4.0, 2.0).value(), 7.5e13));
        assert_eq!(Penalty::invalid_input().value(), 1e14);
        let groups = [
            NumericErrorGroup::InputOrParameters,
            NumericErrorGroup::ReferencePoints,
            NumericErrorGroup::Trajectory,
            NumericErrorGroup::PostTrajectory,
        ];
        let values: Vec<f64> = groups.iter().map(|&g| Penalty::numeric_error(g).value()).collect();
        assert_eq!(values, [1e14, 1e13, 1e9, 1e7]);
        assert!(groups.iter().all(|&g| Penalty::numeric_error(g).stage() == Stage::NumericError));
    }
}
