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
//! * [`collision`] — capsule bodies, pair list, self-collision measure, f3 distances.
//! * [`evaluation`] — stages and penalty bands, objective normalization, constraint values, f1/f2 kernels.
//! * [`memory`] — fallible allocation of task-sized buffers, the per-model memory budget.
//! * [`pareto`] — Pareto dominance, non-dominated filtering, 2-D hypervolume.

pub mod analysis;
pub mod collision;
pub mod dynamics;
pub mod evaluation;
pub mod kinematics;
pub mod math;
pub mod memory;
pub mod pareto;
pub mod report;
pub mod robot;
pub mod task;
mod toml_input;
