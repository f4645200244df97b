//! Fitness evaluation (docs/model.md §5): a compiled [`Model`] (structure × task), the pipeline
//! [`evaluate`] with its per-thread [`Workspace`], the [`Evaluation`] result, and the pieces the
//! pipeline composes.
//!
//! * [`model`] — model compilation, parameter and record layouts (§1.7, §5.7, §9.3).
//! * [`pipeline`] — stages in band order with early abort (§5.1).
//! * [`result`] — the per-particle result and its flat record.
//! * [`batch`] — many particles across the threads of a rayon pool (§5.6, §9.1).
//! * [`selection`] — assembly-mode selection (§5.5).
//! * [`design`] — link-strength design search (§7).
//! * [`stage`] — stage codes, bands and penalty values (§5.2).
//! * [`objectives`] — normalization of f1..f6 and the reference objectives (§5.3).
//! * [`constraints`] — raw constraint values G (§5.4).
//! * [`detection`] — f1 detection-torque kernel (§5.3, paper Alg. 1).
//! * [`clamping`] — f2 clamping-angle kernel (§5.3).
//! * [`detail`] — per-sample detail of the chosen mode (§5.7).
//! * [`group_clock`] — the observer of the stage groups (`evaluate_with`).
//!
//! # Layers
//!
//! The files import one way only, each from the layers before it (bottom → top):
//!
//! 1. vocabulary and kernels: `stage`, `group_clock`, `objectives`, `constraints`, `selection`, `clamping`,
//!    `detection`, `design`; `model` and `result` (the record layout);
//! 2. per-particle types: `particle` (`Particle`, `ModeValues`, `ModeRecord`);
//! 3. scratch: `workspace` (`Workspace` with its stores and the reference-point tables);
//! 4. shared steps over one configuration or stored sample: `geometry` (installation space,
//!    obstacles, the geometric verdict), `samples` (motion, frames and dynamics of a sample);
//! 5. stage groups, free functions over (particle, workspace, mode): `parameters` (group 2),
//!    `reference` (group 3), `trajectory` (group 4), and group 5 in `objective_values` (§5.3),
//!    `link_design` (§7) and `post_trajectory` (checks 10 … 1, over the two before it);
//! 6. `output` (§5.4, §5.7: the reported evaluation of a mode) and `detail` (the chosen mode's
//!    samples, over group 4);
//! 7. orchestration: `pipeline` (`evaluate`, `evaluate_detail`), then `batch`.
//!
//! NaN folds (`max`/`min` that ignore or propagate NaN) are in [`crate::math::fold`].

pub mod batch;
pub mod clamping;
pub mod constraints;
pub mod design;
pub mod detail;
pub mod detection;
mod geometry;
pub mod group_clock;
mod link_design;
pub mod model;
mod objective_values;
pub mod objectives;
mod output;
mod parameters;
mod particle;
pub mod pipeline;
mod post_trajectory;
mod reference;
pub mod result;
mod samples;
pub mod selection;
pub mod stage;
#[cfg(test)]
pub(crate) mod testing;
mod trajectory;
mod workspace;

pub use batch::{BatchError, evaluate_batch, evaluate_batch_in, evaluate_record};
pub use clamping::{ClampingJoints, F2_NO_POINT, clamping_angle};
pub use constraints::{ConstraintValues, UNREACHED};
pub use detail::{Detail, DetailSample};
pub use detection::DetectionKernel;
pub use group_clock::{GroupClock, NoClock, StageGroup};
pub use model::{Model, ModelError, RecordLayout};
pub use objectives::{MAX_NORMALIZED, normalize, normalize_f1};
pub use parameters::{CONIC_AXIS_MARGIN, MIN_MIRROR_RATIO};
pub use pipeline::{evaluate, evaluate_detail, evaluate_with};
pub use result::Evaluation;
pub use stage::{Band, NumericErrorGroup, Penalty, Stage};
pub use workspace::Workspace;
