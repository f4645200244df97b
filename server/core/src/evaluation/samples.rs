//! The stored samples of the current mode (trajectory samples, or the IK points of a
//! points-only task) as configurations: end-effector motion, leg frames and collision points of
//! one sample, and its dynamics (docs/model.md §3.1–§3.5) with the totals over the samples that f4, f5,
//! the energy and the material stress need.

use nalgebra::{Matrix6, Vector6};

use super::particle::Particle;
use super::workspace::Workspace;
use crate::collision::CollisionPoints;
use crate::dynamics::{
    DynamicsError, Factored6, LegKinematics, LegState, RobotInertia, Wrench, actuation_factor,
    coupling_factor, coupling_wrench_factored, effective_mass, leg_cut_wrenches_with, leg_kinematics,
    pkm_inverse_dynamics_with, pkm_mass_matrix_with,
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

/// The kinematics one sample's dynamics needs for any inertial parameters, formed once per
/// sample (docs/model.md §3.1, §10.2): the platform motion, `J_P`, the factored `J_qa_x,Pᵀ` and
/// `Φ_q,iᵀ` (actuator torques and coupling wrenches) and the legs' outward Newton–Euler passes
/// ([`crate::dynamics::pkm_leg_kinematics`]), written in place for every sample.
pub(super) struct SampleKinematics {
    /// Platform motion (frame 0).
    pub platform: FrameMotion,
    /// Leg blocks of `J_P` ([`PkmJacobians::platform_blocks`]).
    pub j_p: [Matrix6<f64>; 6],
    /// `J_qa_x,Pᵀ` factored ([`actuation_factor`]).
    pub actuation: Factored6,
    /// `Φ_q,iᵀ` factored per leg ([`coupling_factor`]).
    pub coupling: [Factored6; 6],
    /// Outward Newton–Euler pass per leg.
    pub kin: [LegKinematics; 6],
}

impl SampleKinematics {
    /// Scratch for [`Self::set`], reused over the samples (values of no sample: the legs at
    /// rest at zero joint angles, identity factors).
    pub(super) fn new(pt: &Particle<'_>) -> Self {
        let robot = &pt.robot;
        let identity = Factored6::new(&Matrix6::identity(), DynamicsError::SingularLeg);
        let rest = LegState::default();
        Self {
            platform: FrameMotion::default(),
            j_p: [Matrix6::zeros(); 6],
            actuation: identity.clone(),
            coupling: std::array::from_fn(|_| identity.clone()),
            kin: std::array::from_fn(|i| leg_kinematics(&robot.legs[i], &rest, &robot.gravity_legs[i])),
        }
    }

    /// Sets the kinematics of the sample with the Jacobians `jac` of the end-effector motion `ee`
    /// and the leg states, in place; false if the platform motion has no regular Euler angles.
    pub(super) fn set(
        &mut self,
        pt: &Particle<'_>,
        jac: &PkmJacobians,
        ee: &FrameMotion,
        states: &[LegState; 6],
    ) -> bool {
        let robot = &pt.robot;
        let Some(platform) = platform_motion(robot, ee) else { return false };
        self.platform = platform;
        self.j_p = jac.platform_blocks(robot, &platform.x);
        self.actuation = actuation_factor(&self.j_p);
        for i in 0..6 {
            self.coupling[i] = coupling_factor(&jac.phi_q[i]);
            self.kin[i] = leg_kinematics(&robot.legs[i], &states[i], &robot.gravity_legs[i]);
        }
        true
    }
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
    let mut sk = SampleKinematics::new(pt);
    sk.set(pt, jac, ee, states).then(|| dynamics_with(pt, inertia, &sk))?
}

/// [`sample_dynamics`] from the sample's kinematics `sk`: one set of leg passes and
/// factorizations serves the free-leg torques, the mass matrix and the cut wrenches of any
/// inertial parameters.
pub(super) fn dynamics_with(
    pt: &Particle<'_>,
    inertia: &RobotInertia,
    sk: &SampleKinematics,
) -> Option<SampleDynamics> {
    let robot = &pt.robot;
    let (j_p, kin) = (&sk.j_p, &sk.kin);
    let d = pkm_inverse_dynamics_with(robot, inertia, j_p, &sk.actuation, kin, &sk.platform).ok()?;
    let m_x = pkm_mass_matrix_with(inertia, j_p, kin, &sk.platform.x).ok()?;
    let mut cuts = [[Wrench::ZERO; 6]; 6];
    for i in 0..6 {
        let w = coupling_wrench_factored(&sk.coupling[i], &d.tau_leg[i], d.tau_a[i]).ok()?;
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
    use crate::dynamics::{coupling_wrench, leg_cut_wrenches, pkm_inverse_dynamics, pkm_mass_matrix};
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
