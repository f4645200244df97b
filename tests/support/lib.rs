//! Shared helpers of the prfit integration tests and benches.
