//! One robot at one pose: everything `prfit robot` reports (docs/interfaces.md §2).

use nalgebra::Matrix6;

use crate::dynamics::{
    DynamicsError, InertialModel, LegState, RobotInertia, effective_mass, pkm_inverse_dynamics,
    pkm_mass_matrix,
};
use crate::kinematics::leg_ik::PURPOSE_LEG_IK_RESTART;
use crate::kinematics::motion::MIN_COS_PHI2;
use crate::kinematics::{
    FrameMotion, IkRestarts, LEG_IK_MAX_ITER, LegFrames, PkmJacobians, RestartSeed, closure_residual,
    particle_seed, pkm_ik, pkm_joint_motion, platform_motion,
};
use crate::math::{Pose, wrap_angle};
use crate::robot::{JointLimits, Robot, RobotDescription};

/// A concrete robot with its inertial model and optional joint limits (a parsed robot file).
#[derive(Clone, Debug, PartialEq)]
pub struct RobotSpec {
    /// Geometry and mounting.
    pub description: RobotDescription,
    /// Links, platform and payload.
    pub inertia: InertialModel,
    /// Joint limits for every leg, if given.
    pub joint_limits: Option<JointLimits>,
    /// IK start angles `[leg][joint]` (rad), if given (`[robot.assembly]` of the robot file):
    /// each leg's IK starts there instead of at [`PoseQuery::start`], which picks the assembly
    /// mode (docs/model.md §2.3).
    pub ik_start: Option<[[f64; 6]; 6]>,
}

/// The pose and motion to analyse, all in the base frame (SI, Euler-angle rates).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PoseQuery {
    /// End-effector pose `x = [r; φ]` (m; rad).
    pub pose: [f64; 6],
    /// `ẋ` (m/s; rad/s Euler rates).
    pub velocity: [f64; 6],
    /// `ẍ` (m/s²; rad/s² Euler accelerations).
    pub acceleration: [f64; 6],
    /// IK start angles for every leg (rad), unless the robot has per-leg ones
    /// ([`RobotSpec::ik_start`]).
    pub start: [f64; 6],
}

/// Kinematic and dynamic state of the robot at the queried pose (docs/interfaces.md §2).
#[derive(Clone, Debug, PartialEq)]
pub struct PoseAnalysis {
    /// IK converged for all legs.
    pub converged: bool,
    /// Max abs closure residual (m, rad).
    pub residual: f64,
    /// Joint angles `[leg][joint]` (rad), wrapped to (−π, π].
    pub q: [[f64; 6]; 6],
    /// Joint velocities (rad/s).
    pub qd: [[f64; 6]; 6],
    /// Joint accelerations (rad/s²).
    pub qdd: [[f64; 6]; 6],
    /// `J_qa_x` (rows = legs).
    pub j_qa_x: Matrix6<f64>,
    /// `J_x_qa = J_qa_x⁻¹`.
    pub j_x_qa: Matrix6<f64>,
    /// 2-norm condition number of `J_qa_x`.
    pub cond_j: f64,
    /// Actuator torques from gravity and payload only (Nm).
    pub tau_static: [f64; 6],
    /// Actuator torques for the queried motion (Nm).
    pub tau: [f64; 6],
    /// Platform wrench (N; Nm about P; base frame).
    pub f_x: [f64; 6],
    /// Platform mass matrix (docs/model.md §3.1).
    pub m_x: Matrix6<f64>,
    /// Largest eigenvalue of the translational block of `M_x` (kg).
    pub effective_mass: f64,
    /// Masses of leg bodies 1..6 and of the platform incl. payload (kg).
    pub body_masses: [f64; 7],
    /// Per leg the 7 frame origins (leg base + 6 joint frames) in the base frame (m).
    pub joint_positions: [[[f64; 3]; 7]; 6],
}

/// Why a pose could not be analysed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PoseError {
    /// Invalid pose input (non-finite or `|cos φ2| < 1e-3`).
    #[error("invalid pose: {0}")]
    InvalidPose(String),
    /// A Jacobian or the dynamics is numerically singular at the solution.
    #[error("singular configuration: {0}")]
    Singular(String),
    /// The IK of a leg did not converge.
    #[error("pose not reachable: inverse kinematics of leg {leg} did not converge")]
    Unreachable {
        /// 1-based leg index.
        leg: usize,
    },
}

/// Solves the IK from the robot's per-leg start angles, else the query's (with the robot's joint
/// limits, if any, a converged solution outside them is retried from seeded random starts,
/// docs/model.md §2.2) and computes Jacobians (§2.5), joint motion (§2.4) and dynamics (§3) at the
/// queried pose.
pub fn analyze_pose(spec: &RobotSpec, query: &PoseQuery) -> Result<PoseAnalysis, PoseError> {
    let x = query.pose;
    let motion = FrameMotion { x, xd: query.velocity, xdd: query.acceleration };
    let starts = spec.ik_start.unwrap_or([query.start; 6]);
    if let Some(v) =
        x.iter().chain(&motion.xd).chain(&motion.xdd).chain(starts.as_flattened()).find(|v| !v.is_finite())
    {
        return Err(PoseError::InvalidPose(format!("non-finite value {v}")));
    }
    if x[4].cos().abs() < MIN_COS_PHI2 {
        return Err(PoseError::InvalidPose("|cos φ2| < 1e-3 (Euler-angle singularity)".into()));
    }
    let robot = Robot::new(&spec.description);
    let t_0_e = Pose::from_xyz_euler(&x);
    let restarts = match spec.joint_limits {
        None => IkRestarts::NONE,
        Some(limits) => IkRestarts {
            count: ROBOT_IK_RESTARTS,
            limits: Some(limits),
            seed: RestartSeed {
                seed: particle_seed(&spec.description.structure.short_name(), &x),
                purpose: PURPOSE_LEG_IK_RESTART,
                start: 0,
                point: 0,
            },
        },
    };
    let mut frames = [LegFrames::default(); 6];
    let ik = pkm_ik(&robot, &t_0_e, &starts, LEG_IK_MAX_ITER, &restarts, &mut frames)
        .map_err(|f| PoseError::Unreachable { leg: f.leg })?;
    let q = ik.q;
    let residual = closure_residual(&robot, &t_0_e, &frames);
    let jac = PkmJacobians::new(&robot, &x, &frames).map_err(|e| PoseError::Singular(e.to_string()))?;
    let legs = pkm_joint_motion(&robot, &jac, &frames, &motion.xd, &motion.xdd);
    let platform = platform_motion(&robot, &motion)
        .ok_or_else(|| PoseError::InvalidPose("platform orientation at an Euler-angle singularity".into()))?;
    let j_p = jac.platform_blocks(&robot, &platform.x);
    let inertia = RobotInertia::new(&robot, &spec.inertia);
    let states: [LegState; 6] =
        std::array::from_fn(|i| LegState { q: q[i], qd: legs[i].qd.into(), qdd: legs[i].qdd.into() });
    let singular = |e: DynamicsError| PoseError::Singular(e.to_string());
    let dynamic = pkm_inverse_dynamics(&robot, &inertia, &j_p, &states, &platform).map_err(singular)?;
    let at_rest = FrameMotion { x: platform.x, ..FrameMotion::default() };
    let static_states = q.map(|qi| LegState::at_rest(&qi));
    let stat = pkm_inverse_dynamics(&robot, &inertia, &j_p, &static_states, &at_rest).map_err(singular)?;
    let m_x = pkm_mass_matrix(&robot, &inertia, &j_p, &q, &platform.x).map_err(singular)?;
    let j_x_qa = jac.j_x_qa.unwrap_or_else(|| Matrix6::repeat(f64::NAN));
    let joint_positions = std::array::from_fn(|i| {
        std::array::from_fn(|j| robot.base_frames[i].transform_point(&frames[i].pos[j]).into())
    });
    Ok(PoseAnalysis {
        converged: true,
        residual,
        q: q.map(|leg| leg.map(wrap_angle)),
        qd: legs.map(|m| m.qd.into()),
        qdd: legs.map(|m| m.qdd.into()),
        j_qa_x: jac.j_qa_x,
        j_x_qa,
        cond_j: jac.cond(),
        tau_static: stat.tau_a.into(),
        tau: dynamic.tau_a.into(),
        f_x: dynamic.f_x.into(),
        m_x,
        effective_mass: effective_mass(&m_x),
        body_masses: inertia.body_masses(),
        joint_positions,
    })
}

/// Random restarts per leg of `prfit robot` when joint limits reject a solution (docs/model.md §2.2).
const ROBOT_IK_RESTARTS: usize = 20;
