//! # prfit-core
//!
//! The pure evaluation core of prfit: kinematics, dynamics and fitness of
//! 6-DoF fully parallel robots for the combined structural and dimensional
//! synthesis of human-robot-collaboration designs (see `SPEC.md`).
//!
//! No I/O, no global state: every function reads immutable models and writes
//! only into the scratch it is handed, so threads share models freely.
//!
//! Data flows one way: task → model → evaluation → result.
//!
//! * [`math`] — rotations, Euler angles, deterministic random streams.
//! * [`robot`] — leg chains, couplings, structures, concrete robot geometry.
//! * [`kinematics`] — leg forward/inverse kinematics, closure, Jacobians.
//! * [`dynamics`] — inertial model, inverse dynamics, projection, stress.

pub mod analysis;
pub mod dynamics;
pub mod kinematics;
pub mod math;
pub mod robot;
pub mod task;
