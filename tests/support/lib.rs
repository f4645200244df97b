//! Shared helpers of the prfit integration tests and benches.

pub mod alloc_counter;
pub mod robots;
pub mod sample;
pub mod server;
pub mod valid;
