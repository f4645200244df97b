//! Shared helpers of the prfit integration tests and benches. The test data (Case A, test
//! robots, valid particles) lives once in `prfit_core::fixtures` and is re-exported here.

pub mod alloc_counter;
pub mod sample;
pub mod server;

pub use prfit_core::fixtures::{case_a, robots, valid};
