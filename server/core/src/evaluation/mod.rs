//! Fitness evaluation (SPEC.md §5): a compiled [`Model`] (structure × task), the pipeline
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
//!
//! The pipeline's groups live in `reference` (group 3), `trajectory` (group 4) and `post`
//! (group 5); its scratch in `workspace`.

pub mod batch;
pub mod clamping;
pub mod constraints;
pub mod design;
pub mod detail;
pub mod detection;
pub mod model;
pub mod objectives;
pub mod pipeline;
mod post;
mod reference;
pub mod result;
pub mod selection;
pub mod stage;
mod trajectory;
mod workspace;

pub use batch::{BatchError, evaluate_batch, evaluate_batch_in, evaluate_record};
pub use clamping::{ClampingJoints, F2_NO_POINT, clamping_angle};
pub use constraints::{ConstraintValues, UNREACHED};
pub use detail::{Detail, DetailSample};
pub use detection::DetectionKernel;
pub use model::{Model, ModelError, RecordLayout};
pub use objectives::{MAX_NORMALIZED, normalize, normalize_f1};
pub use pipeline::{Workspace, evaluate, evaluate_detail};
pub use result::Evaluation;
pub use stage::{Band, NumericErrorGroup, Penalty, Stage};
