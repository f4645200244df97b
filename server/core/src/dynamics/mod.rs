//! Dynamics (docs/model.md §3): inertial model, leg inverse dynamics, platform
//! dynamics in Euler coordinates, subsystem projection and material stress.
//!
//! Composition per sample (legs i = 1..6, all inputs from the kinematics):
//! 1. `τ_leg,i` = [`leg_inverse_dynamics`] and `M_leg,i` = [`leg_mass_matrix`] of the open leg
//!    (leg base frame, gravity `g_i`);
//! 2. `τ_plf` = [`platform_inverse_dynamics`], `M_plf` = [`platform_mass_matrix`] (frame 0);
//! 3. `τ_x` = [`generalized_platform_force`], then [`platform_wrench`], [`actuator_torques`],
//!    [`cartesian_mass_matrix`] and [`effective_mass`];
//!    ([`pkm_inverse_dynamics`] and [`pkm_mass_matrix`] compose steps 1–3);
//! 4. stress: [`coupling_wrench`] → [`leg_cut_wrenches`] → [`cuts_consistent`],
//!    [`leg_stress_ratio`].

pub mod crba;
pub mod inertia;
pub mod pkm;
pub mod platform;
pub mod projection;
pub mod rnea;
pub mod stress;

use nalgebra::{Matrix6, Vector6};

use crate::kinematics::jacobian::Lu6;

pub use crba::{leg_mass_matrix, leg_mass_matrix_with};
pub use inertia::{
    BodyInertia, InertialModel, Payload, RobotInertia, TubeCoefficients, TubeSection, leg_inertia,
    platform_inertia, tube_inertia,
};
pub use pkm::{
    PkmDynamics, pkm_inverse_dynamics, pkm_inverse_dynamics_with, pkm_leg_kinematics, pkm_mass_matrix,
    pkm_mass_matrix_with,
};
pub use platform::{platform_inverse_dynamics, platform_mass_matrix};
pub use projection::{
    actuation_factor, actuation_jacobian, actuator_torques, cartesian_mass_matrix, effective_mass,
    generalized_platform_force, platform_wrench, reduced_mass_matrix,
};
pub use rnea::{
    LegKinematics, LegState, Wrench, leg_inverse_dynamics, leg_kinematics, leg_rnea, leg_rnea_with,
};
pub use stress::{
    coupling_factor, coupling_wrench, coupling_wrench_factored, cut_consistency_residual, cuts_consistent,
    leg_cut_wrenches, leg_cut_wrenches_with, leg_max_stress, leg_stress_ratio,
};

/// Failure of a dynamics computation on numerically singular or non-finite input.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DynamicsError {
    /// `|cos φ2| < 1e-3`: the Euler-rate map `T(φ)` is singular (docs/model.md §1.1).
    #[error("Euler-angle singularity: |cos φ2| < 1e-3")]
    EulerSingularity,
    /// The actuation Jacobian `J_qa_x,P` is singular.
    #[error("singular actuation Jacobian J_qa_x")]
    SingularActuation,
    /// A leg Jacobian `Φ_q,i` is singular.
    #[error("singular leg Jacobian Φ_q")]
    SingularLeg,
    /// A result is NaN or infinite.
    #[error("non-finite dynamics result")]
    NonFinite,
}

/// A 6×6 matrix `m` factored once (partial-pivot LU) for any number of solves `m·x = rhs`, with
/// its checks done once (docs/model.md §10.2: every factorization once per sample): a non-finite
/// `m` is [`DynamicsError::NonFinite`], a pivot below `1e-15` times the largest one (numerically
/// singular) the given `singular` error.
#[derive(Clone, Debug)]
pub struct Factored6 {
    lu: Lu6,
    /// `m` is finite.
    finite: bool,
    /// The error of a numerically singular `m`, `None` if regular.
    singular: Option<DynamicsError>,
    /// The error a failed solve reports.
    error: DynamicsError,
}

impl Factored6 {
    /// Factors `m`; `singular` is the error of a numerically singular `m`.
    pub fn new(m: &Matrix6<f64>, singular: DynamicsError) -> Self {
        let lu = m.lu();
        let finite = m.iter().all(|x| x.is_finite());
        let pivots = lu.u().diagonal().abs();
        let regular = finite && !(pivots.min() <= 1e-15 * pivots.max());
        Self { lu, finite, singular: (!regular).then_some(singular), error: singular }
    }

    /// `m⁻¹·rhs`; non-finite input or output is [`DynamicsError::NonFinite`], a singular `m` its
    /// error.
    pub fn solve(&self, rhs: &Vector6<f64>) -> Result<Vector6<f64>, DynamicsError> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !self.finite || !finite(rhs.as_slice()) {
            return Err(DynamicsError::NonFinite);
        }
        if let Some(e) = self.singular {
            return Err(e);
        }
        let x = self.lu.solve(rhs).ok_or(self.error)?;
        if finite(x.as_slice()) { Ok(x) } else { Err(DynamicsError::NonFinite) }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix6, Vector6};

    use super::*;
    use crate::fixtures::case_a::{
        CASE_A_MOTION, CASE_A_POSE, CASE_A_Q, EFFECTIVE_MASS, F_X, F_X_STATIC, M_X, TAU, TAU_STATIC, case_a,
    };
    use crate::fixtures::robots::{frames_of, polish};
    use crate::kinematics::{PkmJacobians, leg_joint_motion};
    use crate::math::Pose;

    /// docs/model.md §8.3 tolerance `|a − e| ≤ 1e-6·max(1, |e|)`.
    fn assert_close(actual: &[f64], expected: &[f64], what: &str) {
        for (k, (a, e)) in actual.iter().zip(expected).enumerate() {
            assert!((a - e).abs() <= 1e-6 * e.abs().max(1.0), "{what}[{k}]: {a} vs {e}");
        }
    }

    /// Case A (docs/model.md §8.3): the composed dynamics pipeline at the reference pose, dynamic
    /// and static, including the §3.5 consistency test of every leg.
    #[test]
    fn case_a_platform_wrench_and_actuator_torques() {
        let robot = case_a();
        let x = CASE_A_POSE; // T_P_E = I: platform and end-effector coordinates coincide.
        let mut q = CASE_A_Q;
        polish(&robot, &Pose::from_xyz_euler(&x), &mut q);
        let frames = frames_of(&robot, &q);
        let jac = PkmJacobians::new(&robot, &x, &frames).unwrap();
        let j_p = jac.platform_blocks(&robot, &x);
        let model = InertialModel::default();
        let inertia = RobotInertia::new(&robot, &model);
        let expected = [(CASE_A_MOTION, F_X, TAU), (([0.0; 6], [0.0; 6]), F_X_STATIC, TAU_STATIC)];
        for ((xd, xdd), f_x_ref, tau_a_ref) in expected {
            let mut states = [LegState::default(); 6];
            let mut tau_leg = [Vector6::zeros(); 6];
            let mut m_leg = [Matrix6::zeros(); 6];
            for i in 0..6 {
                let m = leg_joint_motion(&robot, &jac, i, &frames[i], &xd, &xdd);
                states[i] = LegState { q: q[i], qd: m.qd.into(), qdd: m.qdd.into() };
                let (dh, bodies) = (&robot.legs[i], &inertia.legs[i]);
                tau_leg[i] = leg_inverse_dynamics(dh, bodies, &states[i], &robot.gravity_legs[i]);
                m_leg[i] = leg_mass_matrix(dh, bodies, &q[i]);
            }
            let tau_plf = platform_inverse_dynamics(&inertia.platform, &x, &xd, &xdd, &robot.gravity_base);
            let tau_x = generalized_platform_force(&j_p, &tau_leg, &tau_plf);
            let f_x = platform_wrench(&tau_x, &x).unwrap();
            let tau_a = actuator_torques(&j_p, &tau_x).unwrap();
            assert_close(f_x.as_slice(), &f_x_ref, "F_x");
            assert_close(tau_a.as_slice(), &tau_a_ref, "tau_a");
            let m_x = cartesian_mass_matrix(&j_p, &m_leg, &platform_mass_matrix(&inertia.platform, &x), &x)
                .unwrap();
            assert_close(&[effective_mass(&m_x)], &[EFFECTIVE_MASS], "m_eff");
            for (r, row) in M_X.iter().enumerate() {
                let actual: [f64; 6] = std::array::from_fn(|c| m_x[(r, c)]);
                assert_close(&actual, row, "M_x row");
            }
            for i in 0..6 {
                let w = coupling_wrench(&jac.phi_q[i], &tau_leg[i], tau_a[i]).unwrap();
                let mut cuts = [Wrench::ZERO; 6];
                let (dh, rot_0_a) = (&robot.legs[i], &robot.base_frames[i].rot);
                leg_cut_wrenches(
                    dh,
                    &inertia.legs[i],
                    &states[i],
                    &robot.gravity_legs[i],
                    rot_0_a,
                    &w,
                    &mut cuts,
                );
                assert!(cuts_consistent(&cuts, tau_a[i]), "leg {}", i + 1);
                let ratio = leg_stress_ratio(dh, &cuts, &model.section, model.yield_strength);
                assert!(ratio > 0.0 && ratio < 0.1, "leg {}: f_ms {ratio}", i + 1);
            }
        }
    }
}
