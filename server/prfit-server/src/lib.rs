//! `prfit-server`: long-lived evaluation server on iceoryx2 shared memory (docs/model.md §9,
//! docs/interfaces.md §4).
//!
//! * [`server::run`] owns every iceoryx2 port on the calling (I/O) thread and evaluates batches
//!   inside a rayon pool; [`ipc`] sets up the services and ports;
//! * [`protocol`] (request validation, response headers, control exchange) and [`scheduler`]
//!   (queue, round robin, per-client limits, chunking, cancellation) are the transport seam: they
//!   work on plain headers and slices, the iceoryx2 side only moves them between ports;
//! * [`model`] is the seam for models: the [`model::ServedModel`] trait object per loaded model
//!   and the [`model::ModelFactory`] hook; [`cli::run`] (the command line, shared by the binary and
//!   the Python wheel's `prfit-server` command) passes [`CoreFactory`] (the `prfit-core`
//!   fitness models, which delegates `null:<d>` to [`model::NullFactory`]); the `null:<d>`
//!   transport dummy is served only with `null_model` / `--null-model` ([`state::ServerState`]);
//! * [`batch`], [`registry`], [`state`], [`stats`], [`group_times`] (time per stage group) are
//!   transport-independent and unit-tested;
//! * the wire format lives in `prfit-schema`.

pub mod batch;
pub mod cli;
pub mod config;
pub mod core_model;
pub mod group_times;
pub mod ipc;
pub mod model;
pub mod protocol;
pub mod registry;
pub mod scheduler;
pub mod server;
pub mod state;
pub mod stats;

pub use config::ServerConfig;
pub use core_model::{CoreFactory, CoreModel};
pub use ipc::ServerError;
pub use model::{FactoryContext, LoadError, ModelFactory, NullFactory, NullModel, PerThread, ServedModel};
pub use server::{Shutdown, run};
