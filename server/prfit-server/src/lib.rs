//! `prfit-server`: long-lived evaluation server on iceoryx2 shared memory (SPEC.md §9,
//! INTERFACES.md §4).
//!
//! * [`server::run`] owns every iceoryx2 port on the calling (I/O) thread and evaluates batches
//!   inside a rayon pool;
//! * [`model`] is the seam for models: the [`model::Evaluator`] trait object per loaded model and
//!   the [`model::ModelFactory`] hook ([`CoreFactory`] for the `prfit-core` fitness models,
//!   [`model::NullFactory`] for the `null:<d>` transport dummy, which [`state::ServerState`]
//!   serves only with `null_model` / `--null-model`);
//! * [`batch`], [`registry`], [`state`], [`stats`] are transport-independent and unit-tested;
//! * the wire format lives in `prfit-schema`.

pub mod batch;
pub mod config;
pub mod core_model;
pub mod model;
pub mod registry;
pub mod server;
pub mod state;
pub mod stats;

pub use config::ServerConfig;
pub use core_model::{CoreFactory, CoreModel};
pub use model::{Evaluator, FactoryContext, ModelError, ModelFactory, NullFactory, NullModel, PerThread};
pub use server::{ServerError, Shutdown, run};
