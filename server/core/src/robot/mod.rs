//! The robot model (docs/model.md §1): leg chains, couplings, structure names, the
//! catalog, concrete robot geometry and the normalized parameter vector — types only (the
//! robot file is read in `input::robot_file`, the rank check of §1.6 runs in
//! `kinematics::rank_check`).

pub mod catalog;
pub mod chain;
pub mod coupling;
pub mod geometry;
pub mod params;
pub mod structure;

pub use chain::{DhKind, DhParam, JointKind, LegChain, LegDh};
pub use coupling::{BaseCoupling, CouplingParams, PlatformCoupling};
pub use geometry::{GRAVITY_WORLD, JointLimits, Mounting, Robot, RobotDescription};
pub use structure::Structure;
