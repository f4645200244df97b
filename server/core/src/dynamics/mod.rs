//! Dynamics (SPEC.md §3): inertial model, leg inverse dynamics, platform
//! dynamics in Euler coordinates, subsystem projection and material stress.

pub mod inertia;

pub use inertia::{InertialModel, Payload, TubeSection};
