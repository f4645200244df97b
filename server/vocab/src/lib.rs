//! The vocabulary shared by the prfit evaluation core and its wire format, defined once.
//!
//! Transport-free and dependency-free apart from `serde`: `prfit-core` computes with these
//! types and `prfit-schema` puts them on the wire, so both sides agree by construction.
//!
//! * [`stage`] — the 47 stage codes, their names and penalty bands (docs/model.md §5.2).
//! * [`record`] — the flat per-particle record: head fields, extras, widths and offsets as a
//!   function of the objective and constraint counts (docs/model.md §5.7, §9.3).
//! * [`hash`] — FNV-1a-64 and the model identifier with its JSON spelling (docs/model.md §2.2, §9.3).

pub mod hash;
pub mod record;
pub mod stage;

pub use hash::{Fnv1a64, fnv1a64, format_model_id, model_id, model_id_of, parse_model_id};
pub use record::{
    RECORD_EXTRA_UNITS, RECORD_EXTRAS, RECORD_HEAD, Record, RecordLayout, fill_invalid_input_record,
};
pub use stage::{
    Band, FVAL_INVALID_INPUT, N_STAGES, NumericErrorGroup, STAGE_INVALID_INPUT, STAGE_NAMES,
    STAGE_NUMERIC_ERROR, STAGE_VALID, Stage, UnknownStage, stage_code, stage_name,
};
