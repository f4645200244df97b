//! Kinematics (docs/model.md §2): leg forward kinematics, closure, inverse kinematics,
//! Jacobians and their time derivatives, the world → base frame change (§4.1) and the
//! numeric rank check of a structure (§1.6).

pub mod assembly;
pub mod closure;
pub mod frames;
pub mod jacobian;
pub mod leg_fk;
pub mod leg_ik;
pub mod motion;
pub mod pkm_ik;
pub mod rank_check;
pub mod reach;
pub mod trajectory_ik;

pub use assembly::{
    AssemblyError, AssemblyFilter, AssemblyMode, AssemblyOptions, AssemblyWorkspace, DiscoveryFailure, Track,
    TrackFailure, elbow_sign, filter_mismatch, track_id,
};
pub use closure::{closure_residual, ee_coupling_point, leg_closure_residual, phi_q, phi_x};
pub use frames::WorldToBase;
pub use jacobian::{ACTUATOR_RESOLUTION, JacobianError, PkmJacobians, jacobian_qa_x, position_error};
pub use leg_fk::{LegFrames, leg_fk, leg_jacobian};
pub use leg_ik::{
    IK_TOL_POS, IK_TOL_ROT, IkRestarts, LEG_IK_MAX_ITER, LegIkFailure, LegIkFailureKind, LegIkRestartFailure,
    LegIkSolution, PURPOSE_DISCOVERY_START, PURPOSE_LEG_IK_RESTART, PURPOSE_TRACK_RESTART, RestartSeed,
    TRAJ_IK_MAX_ITER, leg_ik, leg_ik_error, leg_ik_restarts, particle_seed, shift_into_limits,
};
pub use motion::{
    FrameMotion, LegMotion, ee_motion, jacobian_dot, leg_joint_motion, phi_q_dot, pkm_joint_motion,
    platform_jacobian_dot, platform_motion, transport, twist, twist_dot,
};
pub use pkm_ik::{PkmIkFailure, PkmIkSolution, pkm_ik};
pub use rank_check::{RankCheckReport, RankVerdict, numeric_rank_check};
pub use reach::LegReach;
pub use trajectory_ik::{TrajEvent, TrajEventLog, TrajEvents, TrajIkLimits, TrajIkState, max_actuation_cond};
