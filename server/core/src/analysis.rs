//! One robot at one pose: everything `prfit robot` reports (INTERFACES.md §2).

use nalgebra::Matrix6;

use crate::dynamics::InertialModel;
use crate::robot::{JointLimits, RobotDescription};

/// A concrete robot with its inertial model and optional joint limits (a parsed robot file).
#[derive(Clone, Debug, PartialEq)]
pub struct RobotSpec {
    /// Geometry and mounting.
    pub description: RobotDescription,
    /// Links, platform and payload.
    pub inertia: InertialModel,
    /// Joint limits for every leg, if given.
    pub joint_limits: Option<JointLimits>,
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
    /// IK start angles for every leg (rad).
    pub start: [f64; 6],
}

/// Kinematic and dynamic state of the robot at the queried pose (INTERFACES.md §2).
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
    /// Platform mass matrix (SPEC.md §3.1).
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
    /// The IK of a leg did not converge.
    #[error("pose not reachable: inverse kinematics of leg {leg} did not converge")]
    Unreachable {
        /// 1-based leg index.
        leg: usize,
    },
}

/// Solves the IK from the query's start angles and computes Jacobians and dynamics.
pub fn analyze_pose(spec: &RobotSpec, query: &PoseQuery) -> Result<PoseAnalysis, PoseError> {
    let _ = (spec, query);
    todo!("composed from kinematics and dynamics")
}
