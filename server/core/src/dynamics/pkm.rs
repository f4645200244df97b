//! Inverse dynamics and mass matrix of the closed robot at one sample (docs/model.md §3.1): the six
//! open legs and the free platform, projected onto the platform coordinates `x_P`.

use nalgebra::{Matrix6, Vector6};

use super::crba::{leg_mass_matrix, leg_mass_matrix_with};
use super::inertia::RobotInertia;
use super::platform::{platform_inverse_dynamics, platform_mass_matrix};
use super::projection::{
    actuation_factor, cartesian_mass_matrix, generalized_platform_force, platform_wrench,
};
use super::rnea::{LegKinematics, LegState, Wrench, leg_kinematics, leg_rnea_with};
use super::{DynamicsError, Factored6};
use crate::kinematics::FrameMotion;
use crate::robot::Robot;

/// Inverse-dynamics results of one sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PkmDynamics {
    /// Joint torques of each open leg `τ_leg,i` (Nm), leg base frame.
    pub tau_leg: [Vector6<f64>; 6],
    /// Generalized platform force `τ_x = R1ᵀτ_sub` (N; Nm per Euler rad).
    pub tau_x: Vector6<f64>,
    /// Platform wrench `F_x = H(φ_P)⁻ᵀτ_x` (N; Nm about P; frame 0).
    pub f_x: Vector6<f64>,
    /// Actuator torques `τ_a = J_qa_x,P⁻ᵀτ_x` (Nm).
    pub tau_a: Vector6<f64>,
}

/// `τ_a`, `F_x` and the leg torques for the legs' joint states `legs` (consistent with the
/// platform motion `platform`, i.e. `q̇ = J_P ẋ_P`) and the platform Jacobian blocks `j_p`
/// (docs/model.md §3.1–§3.3).
pub fn pkm_inverse_dynamics(
    robot: &Robot,
    inertia: &RobotInertia,
    j_p: &[Matrix6<f64>; 6],
    legs: &[LegState; 6],
    platform: &FrameMotion,
) -> Result<PkmDynamics, DynamicsError> {
    let kin = pkm_leg_kinematics(robot, legs);
    pkm_inverse_dynamics_with(robot, inertia, j_p, &actuation_factor(j_p), &kin, platform)
}

/// The outward Newton–Euler pass of every leg ([`leg_kinematics`], gravity `g_i`), shared by
/// [`pkm_inverse_dynamics_with`], [`pkm_mass_matrix_with`] and the cut wrenches of any inertial
/// parameters.
pub fn pkm_leg_kinematics(robot: &Robot, legs: &[LegState; 6]) -> [LegKinematics; 6] {
    std::array::from_fn(|i| leg_kinematics(&robot.legs[i], &legs[i], &robot.gravity_legs[i]))
}

/// [`pkm_inverse_dynamics`] over the legs' outward passes `kin` ([`pkm_leg_kinematics`]) and the
/// factored `J_qa_x,Pᵀ` (`actuation`, [`actuation_factor`] of `j_p`), both formed once per sample
/// for any inertial parameters.
pub fn pkm_inverse_dynamics_with(
    robot: &Robot,
    inertia: &RobotInertia,
    j_p: &[Matrix6<f64>; 6],
    actuation: &Factored6,
    kin: &[LegKinematics; 6],
    platform: &FrameMotion,
) -> Result<PkmDynamics, DynamicsError> {
    let mut cuts = [Wrench::ZERO; 6];
    let tau_leg: [Vector6<f64>; 6] =
        std::array::from_fn(|i| leg_rnea_with(&kin[i], &inertia.legs[i], &Wrench::ZERO, &mut cuts));
    let tau_plf = platform_inverse_dynamics(
        &inertia.platform,
        &platform.x,
        &platform.xd,
        &platform.xdd,
        &robot.gravity_base,
    );
    let tau_x = generalized_platform_force(j_p, &tau_leg, &tau_plf);
    let f_x = platform_wrench(&tau_x, &platform.x)?;
    let tau_a = actuation.solve(&tau_x)?;
    Ok(PkmDynamics { tau_leg, tau_x, f_x, tau_a })
}

/// Platform mass matrix `M_x = H⁻ᵀ(Σ J_P,iᵀ M_leg,i J_P,i + M_plf)` at joint angles `q` and
/// platform pose `x_p` (docs/model.md §3.1; not symmetric).
pub fn pkm_mass_matrix(
    robot: &Robot,
    inertia: &RobotInertia,
    j_p: &[Matrix6<f64>; 6],
    q: &[[f64; 6]; 6],
    x_p: &[f64; 6],
) -> Result<Matrix6<f64>, DynamicsError> {
    let m_leg: [Matrix6<f64>; 6] =
        std::array::from_fn(|i| leg_mass_matrix(&robot.legs[i], &inertia.legs[i], &q[i]));
    projected_mass_matrix(inertia, j_p, &m_leg, x_p)
}

/// [`pkm_mass_matrix`] from the MDH steps of the legs' outward passes `kin`.
pub fn pkm_mass_matrix_with(
    inertia: &RobotInertia,
    j_p: &[Matrix6<f64>; 6],
    kin: &[LegKinematics; 6],
    x_p: &[f64; 6],
) -> Result<Matrix6<f64>, DynamicsError> {
    let m_leg: [Matrix6<f64>; 6] =
        std::array::from_fn(|i| leg_mass_matrix_with(&kin[i].rot, &kin[i].pos, &inertia.legs[i]));
    projected_mass_matrix(inertia, j_p, &m_leg, x_p)
}

/// `M_x` from the leg mass matrices `m_leg` and the platform's at `x_p`.
fn projected_mass_matrix(
    inertia: &RobotInertia,
    j_p: &[Matrix6<f64>; 6],
    m_leg: &[Matrix6<f64>; 6],
    x_p: &[f64; 6],
) -> Result<Matrix6<f64>, DynamicsError> {
    let m_plf = platform_mass_matrix(&inertia.platform, x_p);
    cartesian_mass_matrix(j_p, m_leg, &m_plf, x_p)
}
