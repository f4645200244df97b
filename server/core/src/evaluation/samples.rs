//! The stored samples of the current mode (trajectory samples, or the IK points of a
//! points-only task) as configurations: end-effector motion, leg frames and collision points of
//! one sample, and its dynamics (docs/model.md §3.1–§3.5) with the totals over the samples that f4, f5,
//! the energy and the material stress need.

use nalgebra::{Matrix6, Vector6};

use super::particle::Particle;
use super::workspace::Workspace;
use crate::collision::CollisionPoints;
use crate::dynamics::{
    LegKinematics, LegState, RobotInertia, Wrench, coupling_wrench, effective_mass, leg_cut_wrenches_with,
    pkm_inverse_dynamics_with, pkm_leg_kinematics, pkm_mass_matrix_with,
};
use crate::kinematics::{FrameMotion, LegFrames, PkmJacobians, platform_motion};
use crate::math::Pose;
use crate::math::fold::max_propagating_nan;

/// The end-effector motion of sample `k` in frame 0 (a points-only task: IK point k at rest).
#[inline]
pub(super) fn sample_motion(pt: &Particle<'_>, ws: &Workspace, k: usize) -> FrameMotion {
    if pt.task.is_points_only() {
        FrameMotion { x: ws.ik_x[k], ..FrameMotion::default() }
    } else {
        ws.trajectory[k]
    }
}

/// The end-effector motion of stored sample `k` and the leg frames of its joint angles (leg base
/// frames, as stored by the trajectory group).
pub(super) fn sample_frames(
    pt: &Particle<'_>,
    ws: &Workspace,
    k: usize,
    frames: &mut [LegFrames; 6],
) -> FrameMotion {
    *frames = ws.samples.frames[k];
    sample_motion(pt, ws, k)
}

/// The configuration of stored sample `k`: leg frames (leg base frames) and the collision points
/// in frame 0.
pub(super) fn sample_geometry(
    pt: &Particle<'_>,
    ws: &Workspace,
    k: usize,
    frames: &mut [LegFrames; 6],
    points: &mut CollisionPoints,
) -> FrameMotion {
    let motion = sample_frames(pt, ws, k, frames);
    let t_0_p = pt.robot.platform_pose(&Pose::from_xyz_euler(&motion.x));
    points.set(&pt.robot, frames, &t_0_p);
    motion
}

/// Dynamics of one sample (docs/model.md §3.1–§3.5).
pub(super) struct SampleDynamics {
    /// Actuator torques `τ_a` (Nm).
    pub tau_a: Vector6<f64>,
    /// Cartesian mass matrix `M_x` (docs/model.md §3.1).
    pub m_x: Matrix6<f64>,
    /// Cut wrenches per leg (`[k − 1]` at `O_k`, frame k, docs/model.md §3.5).
    pub cuts: [[Wrench; 6]; 6],
}

/// Inverse dynamics, `M_x` and cut wrenches of one sample with the inertial parameters `inertia`,
/// from the Jacobians of the end-effector pose of `ee` and the leg states; `None` on a singular
/// or non-finite result.
pub(super) fn sample_dynamics(
    pt: &Particle<'_>,
    inertia: &RobotInertia,
    jac: &PkmJacobians,
    ee: &FrameMotion,
    states: &[LegState; 6],
) -> Option<SampleDynamics> {
    let robot = &pt.robot;
    let platform = platform_motion(robot, ee)?;
    let j_p = jac.platform_blocks(robot, &platform.x);
    dynamics_with(pt, inertia, jac, &platform, &j_p, &pkm_leg_kinematics(robot, states))
}

/// [`sample_dynamics`] with the platform motion, `J_P` and the legs' outward Newton–Euler passes
/// ([`pkm_leg_kinematics`]) given: one pass per leg serves the free-leg torques, the mass matrix
/// and the cut wrenches of any inertial parameters.
pub(super) fn dynamics_with(
    pt: &Particle<'_>,
    inertia: &RobotInertia,
    jac: &PkmJacobians,
    platform: &FrameMotion,
    j_p: &[Matrix6<f64>; 6],
    kin: &[LegKinematics; 6],
) -> Option<SampleDynamics> {
    let robot = &pt.robot;
    let d = pkm_inverse_dynamics_with(robot, inertia, j_p, kin, platform).ok()?;
    let m_x = pkm_mass_matrix_with(inertia, j_p, kin, &platform.x).ok()?;
    let mut cuts = [[Wrench::ZERO; 6]; 6];
    for i in 0..6 {
        let w = coupling_wrench(&jac.phi_q[i], &d.tau_leg[i], d.tau_a[i]).ok()?;
        let rot_0_a = &robot.base_frames[i].rot;
        leg_cut_wrenches_with(&kin[i], &inertia.legs[i], rot_0_a, &w, &mut cuts[i]);
    }
    Some(SampleDynamics { tau_a: d.tau_a, m_x, cuts })
}

/// Dynamics results of a mode over its samples for one link section.
#[derive(Clone, Copy, Debug)]
pub(super) struct DynamicsTotals {
    /// `max_k max_j |τ_a,j|` (Nm, f5).
    pub tau_max: f64,
    /// `max_k` effective mass (kg, f4).
    pub effective_mass: f64,
    /// `f_ms` (dimensionless).
    pub f_ms: f64,
    /// `Σ_k max(0, τ_aᵀq̇_a)·Ts` (J).
    pub energy: f64,
    /// Moved mass (kg).
    pub moved_mass: f64,
}

impl DynamicsTotals {
    pub(super) fn new(moved_mass: f64) -> Self {
        Self { tau_max: 0.0, effective_mass: 0.0, f_ms: 0.0, energy: 0.0, moved_mass }
    }

    pub(super) fn is_finite(&self) -> bool {
        [self.tau_max, self.effective_mass, self.f_ms, self.energy, self.moved_mass]
            .iter()
            .all(|x| x.is_finite())
    }

    /// Adds one sample with actuator torques `tau`, actuator rates `qd_a` and Cartesian mass
    /// matrix `m_x`.
    pub(super) fn add(&mut self, tau: &Vector6<f64>, qd_a: &Vector6<f64>, m_x: &Matrix6<f64>, ts: f64) {
        self.tau_max = max_propagating_nan(
            self.tau_max,
            tau.iter().fold(0.0, |m: f64, t| max_propagating_nan(m, t.abs())),
        );
        self.effective_mass = max_propagating_nan(self.effective_mass, effective_mass(m_x));
        self.energy += tau.dot(qd_a).max(0.0) * ts;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{leg_cut_wrenches, pkm_inverse_dynamics, pkm_mass_matrix};
    use crate::evaluation::testing::{VALID, chosen_mode, hrc_model, mode_after_trajectory};

    /// The dynamics of the stored samples over one outward Newton–Euler pass per leg are bit for
    /// bit the separate compositions: free-leg torques and `τ_a`, `M_x` by the CRBA of `q`, and
    /// the cut wrenches of a second Newton–Euler pass with the coupling wrench.
    #[test]
    fn shared_leg_passes_give_the_separate_dynamics() {
        let model = hrc_model();
        let index = chosen_mode(&model, &VALID[0]);
        let m = mode_after_trajectory(&model, &VALID[0], index).expect("mode passes groups 3-4");
        let (pt, ws) = (&m.pt, &m.ws);
        let robot = &pt.robot;
        for k in (0..ws.samples.len).step_by(37) {
            let ee = sample_motion(pt, ws, k);
            let states = ws.samples.states(k);
            let jac = ws.samples.jac[k].as_ref().unwrap();
            let shared = sample_dynamics(pt, &pt.inertia, jac, &ee, &states).unwrap();
            let platform = platform_motion(robot, &ee).unwrap();
            let j_p = jac.platform_blocks(robot, &platform.x);
            let d = pkm_inverse_dynamics(robot, &pt.inertia, &j_p, &states, &platform).unwrap();
            let m_x = pkm_mass_matrix(robot, &pt.inertia, &j_p, &ws.samples.q[k], &platform.x).unwrap();
            assert_eq!((shared.tau_a, shared.m_x), (d.tau_a, m_x), "sample {k}");
            for i in 0..6 {
                let w = coupling_wrench(&jac.phi_q[i], &d.tau_leg[i], d.tau_a[i]).unwrap();
                let mut cuts = [Wrench::ZERO; 6];
                let (dh, bodies, g) = (&robot.legs[i], &pt.inertia.legs[i], &robot.gravity_legs[i]);
                leg_cut_wrenches(dh, bodies, &states[i], g, &robot.base_frames[i].rot, &w, &mut cuts);
                assert_eq!(shared.cuts[i], cuts, "sample {k} leg {i}");
            }
        }
    }
}
