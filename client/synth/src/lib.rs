//! `prfit-synth`: the combined structural and dimensional synthesis of `prfit synth`
//! (docs/interfaces.md §5, docs/model.md §5.8).
//!
//! Data flows one way: [`run`] drives one [`mopso`] swarm per structure, evaluating the swarms'
//! positions of an iteration as one batch through a [`prfit_client::BatchEvaluator`] (the server
//! over shared memory, or in-process), and collects a [`data::SynthResult`]; [`checkpoint`] persists it between
//! iterations; then [`figures`] draws the diagrams and [`artifacts`] writes the results folder
//! and the report, both from the same [`data::select_designs`] and [`convergence`] data.
//! [`shard`] splits a run into parts by structure and merges their results into the whole
//! run's [`data::SynthResult`], which the same writers turn into the same files.

pub mod artifacts;
pub mod checkpoint;
pub mod convergence;
pub mod data;
pub mod figures;
mod markup;
pub mod mopso;
pub mod run;
pub mod shard;
mod units;
