//! One trajectory sample of the per-sample kinematics/dynamics path, as the fitness evaluation
//! runs it (docs/model.md §2.4, §2.5, §3): warm-started IK, Jacobians, joint motion, dynamics, stress.
//! Shared by the allocation test and the benches so both measure the same work.

use nalgebra::Matrix6;
use prfit_core::dynamics::{
    LegState, RobotInertia, Wrench, coupling_wrench, effective_mass, leg_cut_wrenches, leg_stress_ratio,
    pkm_inverse_dynamics, pkm_mass_matrix,
};
use prfit_core::kinematics::{
    FrameMotion, IkRestarts, LegFrames, PkmJacobians, TRAJ_IK_MAX_ITER, pkm_ik, pkm_joint_motion,
    platform_motion,
};
use prfit_core::math::Pose;
use prfit_core::robot::Robot;

/// Results of one sample that callers inspect (and benches feed to `black_box`).
#[derive(Clone, Copy, Debug)]
pub struct SampleOutput {
    /// Joint angles (rad).
    pub q: [[f64; 6]; 6],
    /// `cond(J_qa_x)`.
    pub cond: f64,
    /// Actuator torques (Nm).
    pub tau_a: [f64; 6],
    /// Effective mass (kg).
    pub effective_mass: f64,
    /// Largest material-stress ratio over the legs.
    pub stress_ratio: f64,
}

/// IK (warm-started from `q_prev`), Jacobians, joint motion, dynamics, `M_x` and stress at the
/// end-effector motion `ee` (frame 0). `None` if the IK fails or a matrix is singular.
pub fn evaluate_sample(
    robot: &Robot,
    inertia: &RobotInertia,
    yield_strength: f64,
    section: &prfit_core::dynamics::TubeSection,
    ee: &FrameMotion,
    q_prev: &[[f64; 6]; 6],
    frames: &mut [LegFrames; 6],
) -> Option<SampleOutput> {
    let t_0_e = Pose::from_xyz_euler(&ee.x);
    let q = pkm_ik(robot, &t_0_e, q_prev, TRAJ_IK_MAX_ITER, &IkRestarts::NONE, frames).ok()?.q;
    let jac = PkmJacobians::new(robot, &ee.x, frames).ok()?;
    let legs = pkm_joint_motion(robot, &jac, frames, &ee.xd, &ee.xdd);
    let platform = platform_motion(robot, ee)?;
    let j_p: [Matrix6<f64>; 6] = jac.platform_blocks(robot, &platform.x);
    let states: [LegState; 6] =
        std::array::from_fn(|i| LegState { q: q[i], qd: legs[i].qd.into(), qdd: legs[i].qdd.into() });
    let dynamics = pkm_inverse_dynamics(robot, inertia, &j_p, &states, &platform).ok()?;
    let m_x = pkm_mass_matrix(robot, inertia, &j_p, &q, &platform.x).ok()?;
    let mut stress_ratio = 0.0_f64;
    for i in 0..6 {
        let w = coupling_wrench(&jac.phi_q[i], &dynamics.tau_leg[i], dynamics.tau_a[i]).ok()?;
        let mut cuts = [Wrench::ZERO; 6];
        let rot = &robot.base_frames[i].rot;
        leg_cut_wrenches(
            &robot.legs[i],
            &inertia.legs[i],
            &states[i],
            &robot.gravity_legs[i],
            rot,
            &w,
            &mut cuts,
        );
        stress_ratio = stress_ratio.max(leg_stress_ratio(&robot.legs[i], &cuts, section, yield_strength));
    }
    Some(SampleOutput {
        q,
        cond: jac.cond(),
        tau_a: dynamics.tau_a.into(),
        effective_mass: effective_mass(&m_x),
        stress_ratio,
    })
}
