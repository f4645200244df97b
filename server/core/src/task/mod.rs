//! The task (SPEC.md §4): reference points, trajectory, spaces and limits.

pub mod trajectory;
