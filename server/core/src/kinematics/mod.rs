//! Kinematics (SPEC.md §2): leg forward kinematics, closure, inverse kinematics,
//! Jacobians and their time derivatives.

pub mod leg_fk;

pub use leg_fk::{LegFrames, leg_fk, leg_jacobian};
