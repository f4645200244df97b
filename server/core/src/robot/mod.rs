//! The robot model (SPEC.md §1): leg chains, couplings, structure names, the
//! catalog, concrete robot geometry and the normalized parameter vector.

pub mod catalog;
pub mod chain;
pub mod coupling;
pub mod geometry;
pub mod params;
pub mod rank_check;
pub mod robot_file;
pub mod structure;

pub use chain::{DhKind, DhParam, JointKind, LegChain, LegDh};
pub use coupling::{BaseCoupling, CouplingParams, PlatformCoupling};
pub use geometry::{GRAVITY_WORLD, JointLimits, Mounting, Robot, RobotDescription};
pub use rank_check::{RankCheckReport, RankVerdict, numeric_rank_check};
pub use structure::Structure;
