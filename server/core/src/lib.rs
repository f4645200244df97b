//! # prfit-core
//!
//! The pure evaluation core of prfit: kinematics, dynamics and fitness of
//! 6-DoF fully parallel robots for the combined structural and dimensional
//! synthesis of human-robot-collaboration designs (conventions: `docs/model.md`).
//!
//! No I/O, no global state: every function reads immutable models and writes
//! only into the scratch it is handed, so threads share models freely.
//!
//! Data flows one way: task → model → evaluation → result.
//!
//! ## Layers
//!
//! The modules form layers, listed bottom → top; a module uses only the modules listed
//! before it (checked by `tests/layers.rs`, which also prints the module graph):
//!
//! 1. [`math`] — rotations, Euler angles, deterministic random streams.
//! 2. [`memory`] — fallible allocation of task-sized buffers, the per-model memory budget.
//! 3. [`pareto`] — Pareto dominance, non-dominated filtering, 2-D hypervolume.
//! 4. [`robot`] — leg chains, couplings, structures, the catalog, concrete robot geometry,
//!    the parameter layout (types only).
//! 5. [`kinematics`] — leg forward/inverse kinematics, closure, Jacobians, assembly modes,
//!    trajectory IK, the world → base frame change and the numeric rank check.
//! 6. [`dynamics`] — inertial model, inverse dynamics, projection, stress.
//! 7. [`collision`] — capsule bodies, pair list, self-collision measure, f3 distances.
//! 8. [`task`] — reference points, trajectory, spaces, limits, objectives, options, the HRC task.
//! 9. [`evaluation`] — model compilation, stages and penalty bands, the pipeline, batches.
//! 10. [`analysis`] — single-pose analysis of a concrete robot.
//! 11. [`report`] — per-sample detail report of one evaluated particle.
//! 12. [`input`] — the robot-file and task-file parsers (above the types they build).
//!
//! `fixtures` (test robots, Case A tables, valid particles) is compiled for tests and with
//! the `fixtures` cargo feature only; any module's `#[cfg(test)]` code may use it.

pub mod math;

pub mod memory;

pub mod pareto;

pub mod robot;

pub mod kinematics;

pub mod dynamics;

pub mod collision;

pub mod task;

pub mod evaluation;

pub mod analysis;

pub mod report;

pub mod input;

#[cfg(any(test, feature = "fixtures"))]
pub mod fixtures;
