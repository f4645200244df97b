//! Wire format of the prfit iceoryx2 transport (SPEC.md §9.2, §9.3).
//!
//! This crate is the single source of truth for the bytes that cross the shared memory between
//! `prfit-server` and its clients: the `#[repr(C)]` user headers of the eval and control services,
//! the status codes, the per-particle result record, the service names and QoS, and the JSON
//! commands of the control plane. `schema/README.md` documents the same layout for clients written
//! in other languages; the compile-time assertions at the bottom of this file keep both in sync.
//!
//! Every header derives [`ZeroCopySend`] with an explicit, language-neutral type name, is
//! `Default`, and has only fixed-size fields with explicit padding (`reserved*` fields must be zero).

use core::fmt;

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

pub mod control;
pub mod ipc;

/// Version of the wire layout; bumped on every change of a header, record or command (SPEC.md §9.3).
pub const PROTOCOL_VERSION: u32 = 2;

/// iceoryx2 version the services are created with; peers must use exactly this one (SPEC.md §9.1).
pub const ICEORYX2_VERSION: &str = "0.10.0";

/// Default service-name prefix (INTERFACES.md §4).
pub const DEFAULT_SERVICE_PREFIX: &str = "prfit";

/// Environment variable that overrides the service-name prefix in every client (INTERFACES.md §4).
pub const SERVICE_ENV: &str = "PRFIT_SERVICE";

/// Element type of the eval request and response slices (`[f64]`, iceoryx2 type name `f64`).
pub type EvalElement = f64;

/// Element type of the control request and response slices (`[u8]`, UTF-8 JSON, type name `u8`).
pub type ControlElement = u8;

// ---------------------------------------------------------------------------------------------
// Headers
// ---------------------------------------------------------------------------------------------

/// User header of an eval request (`<prefix>/eval`, SPEC.md §9.3); 40 bytes, alignment 8.
///
/// The payload is `n_particles × n_params` `f64`, row-major (one particle per row, parameters in
/// the order of the model layout).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("prfit::EvalRequestHeader")]
#[repr(C)]
pub struct EvalRequestHeader {
    /// Must equal [`PROTOCOL_VERSION`]; otherwise the batch fails with [`BatchStatus::ProtocolMismatch`].
    pub protocol_version: u32,
    /// Reserved request flags; must be 0 (else [`BatchStatus::Malformed`]).
    pub flags: u32,
    /// Caller-chosen batch identifier, echoed in the response.
    pub batch_id: u64,
    /// Model identifier returned by the control command `load_model` (FNV-1a-64, see [`model_id_of`]).
    pub model_id: u64,
    /// Number of particles (rows) in the payload.
    pub n_particles: u32,
    /// Number of parameters per particle (columns); must equal the model dimension.
    pub n_params: u32,
    /// Absolute deadline in ns since the UNIX epoch (CLOCK_REALTIME); 0 = none. A batch received
    /// after its deadline fails with [`BatchStatus::DeadlineExpired`] without evaluation. At
    /// receipt the server converts the time left into a monotonic deadline once (realtime is
    /// compared only then, clock steps later do not matter); when that passes before the batch is
    /// finished, it stops after the current chunk with [`BatchStatus::Cancelled`].
    pub deadline_unix_ns: u64,
}

/// User header of an eval response (SPEC.md §9.3); 48 bytes, alignment 8.
///
/// On success the payload holds `n_particles × record_width` `f64` (one [`RecordLayout`] record per
/// particle, in request order); on error the payload is empty and `n_particles = record_width = 0`.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("prfit::EvalResponseHeader")]
#[repr(C)]
pub struct EvalResponseHeader {
    /// Protocol version of the server ([`PROTOCOL_VERSION`]).
    pub protocol_version: u32,
    /// [`BatchStatus`] code: 0 = ok, negative = error.
    pub batch_status: i32,
    /// `batch_id` of the request.
    pub batch_id: u64,
    /// `model_id` of the request.
    pub model_id: u64,
    /// Number of records in the payload.
    pub n_particles: u32,
    /// `f64` per record: `4 + 2·n_objectives + n_constraints + n_extras` ([`RecordLayout::width`]);
    /// the number of trailing extras is what remains after the constraints.
    pub record_width: u32,
    /// Number of objectives in each record.
    pub n_objectives: u32,
    /// Number of raw constraint values in each record.
    pub n_constraints: u32,
    /// Wall time the server spent on the batch (validation to last record), ns.
    pub compute_ns: u64,
}

/// User header of a control request and of its response (`<prefix>/control`); 24 bytes, alignment 8.
///
/// The payload is `payload_len` bytes of UTF-8 JSON ([`control`]).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("prfit::ControlHeader")]
#[repr(C)]
pub struct ControlHeader {
    /// Must equal [`PROTOCOL_VERSION`].
    pub protocol_version: u32,
    /// Request: 0. Response: [`BatchStatus`] code of the command (0 = ok).
    pub status: i32,
    /// Caller-chosen request identifier, echoed in the response.
    pub request_id: u64,
    /// Length of the JSON payload in bytes; must equal the slice length.
    pub payload_len: u32,
    /// Explicit padding; must be 0.
    pub reserved0: u32,
}

impl EvalRequestHeader {
    /// Header for a batch of `n_particles × n_params` with the current protocol version.
    pub fn new(batch_id: u64, model_id: u64, n_particles: u32, n_params: u32, deadline_unix_ns: u64) -> Self {
        Self {
            protocol_version: PROTOCOL_VERSION,
            flags: 0,
            batch_id,
            model_id,
            n_particles,
            n_params,
            deadline_unix_ns,
        }
    }
}

impl EvalResponseHeader {
    /// Record layout announced by this header; `n_extras` is `record_width − (4 + 2·n_objectives +
    /// n_constraints)` (0 if `record_width` is smaller, which the client then rejects as a width
    /// mismatch).
    pub fn record_layout(&self) -> RecordLayout {
        let base = RecordLayout::new(self.n_objectives, self.n_constraints);
        let n_extras = (self.record_width as usize).saturating_sub(base.width());
        base.with_extras(u32::try_from(n_extras).unwrap_or(0))
    }

    /// Status of the batch; unknown codes map to `Err(code)`.
    pub fn status(&self) -> Result<BatchStatus, i32> {
        BatchStatus::from_code(self.batch_status)
    }
}

// ---------------------------------------------------------------------------------------------
// Status codes
// ---------------------------------------------------------------------------------------------

/// Status of an eval batch or control command (`batch_status`, `ControlHeader::status`), SPEC.md §9.3.
///
/// 0 is success; every failure is negative and comes with an empty eval payload (control: a JSON
/// error object). Per-particle problems (NaN input, numeric failures) are *not* batch errors: they
/// are reported in the particle's record (`stage_code`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(i32)]
pub enum BatchStatus {
    /// Success.
    Ok = 0,
    /// Inconsistent request: `n_particles·n_params` ≠ slice length, nonzero reserved fields or flags,
    /// `payload_len` ≠ slice length, payload not UTF-8.
    Malformed = -1,
    /// `model_id` is not loaded (never loaded, unloaded, evicted from the LRU cache, server restart).
    UnknownModel = -2,
    /// `protocol_version` differs from the server's [`PROTOCOL_VERSION`].
    ProtocolMismatch = -3,
    /// The request arrived after `deadline_unix_ns`.
    DeadlineExpired = -4,
    /// The server is shutting down.
    ShuttingDown = -5,
    /// `n_particles` exceeds the server's batch limit (`server_info.max_batch_particles`).
    OversizedBatch = -6,
    /// `n_params` differs from the dimension of the model.
    DimensionMismatch = -7,
    /// The server could not build the response (e.g. shared-memory allocation failed).
    Internal = -8,
    /// Control: invalid JSON, unknown `cmd`, missing or ill-typed fields.
    BadCommand = -9,
    /// Control: `load_model` failed (unknown structure or model, invalid task or options, a task
    /// whose evaluation would exceed the server's memory budget).
    ModelError = -10,
    /// Evaluation stopped between chunks because the deadline passed during compute or the
    /// client disconnected; the payload holds the records of the first `n_particles` particles
    /// (request order), the rest were not evaluated.
    Cancelled = -11,
    /// The request exceeds a per-client limit: the particles this client has queued or in flight
    /// (`server_info.max_client_particles`) or the client ports of its process
    /// (`server_info.max_clients_per_process`); nothing was evaluated.
    ClientLimit = -12,
    /// Control: the payload is larger than `server_info.max_control_bytes`; it was not parsed.
    PayloadTooLarge = -13,
}

impl BatchStatus {
    /// All status values in code order (0, −1, −2, …).
    pub const ALL: [BatchStatus; 14] = [
        BatchStatus::Ok,
        BatchStatus::Malformed,
        BatchStatus::UnknownModel,
        BatchStatus::ProtocolMismatch,
        BatchStatus::DeadlineExpired,
        BatchStatus::ShuttingDown,
        BatchStatus::OversizedBatch,
        BatchStatus::DimensionMismatch,
        BatchStatus::Internal,
        BatchStatus::BadCommand,
        BatchStatus::ModelError,
        BatchStatus::Cancelled,
        BatchStatus::ClientLimit,
        BatchStatus::PayloadTooLarge,
    ];

    /// Wire integer.
    pub const fn code(self) -> i32 {
        self as i32
    }

    /// Status for a wire integer; unknown codes are returned as `Err(code)`.
    pub fn from_code(code: i32) -> Result<Self, i32> {
        Self::ALL.iter().copied().find(|s| s.code() == code).ok_or(code)
    }

    /// snake_case name used in JSON and logs.
    pub const fn name(self) -> &'static str {
        match self {
            BatchStatus::Ok => "ok",
            BatchStatus::Malformed => "malformed",
            BatchStatus::UnknownModel => "unknown_model",
            BatchStatus::ProtocolMismatch => "protocol_mismatch",
            BatchStatus::DeadlineExpired => "deadline_expired",
            BatchStatus::ShuttingDown => "shutting_down",
            BatchStatus::OversizedBatch => "oversized_batch",
            BatchStatus::DimensionMismatch => "dimension_mismatch",
            BatchStatus::Internal => "internal",
            BatchStatus::BadCommand => "bad_command",
            BatchStatus::ModelError => "model_error",
            BatchStatus::Cancelled => "cancelled",
            BatchStatus::ClientLimit => "client_limit",
            BatchStatus::PayloadTooLarge => "payload_too_large",
        }
    }
}

impl fmt::Display for BatchStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({})", self.name(), self.code())
    }
}

// ---------------------------------------------------------------------------------------------
// Records and stage codes
// ---------------------------------------------------------------------------------------------

/// Stage names by wire code (`stage_code` of a record), SPEC.md §5.2; the index is the code.
pub const STAGE_NAMES: [&str; 47] = [
    "valid",
    "actuator_torque",
    "design_yield_strength",
    "material_stress",
    "design_self_collision",
    "design_error",
    "detection_torque",
    "clamping_angle",
    "clamping_distance",
    "position_error",
    "condition",
    "traj_obstacle",
    "traj_installation_space",
    "traj_self_collision",
    "traj_configuration_jump",
    "traj_joint_acceleration",
    "traj_joint_velocity",
    "traj_joint_range",
    "traj_inactive_joint",
    "traj_leg_singularity",
    "traj_ik_singularity",
    "traj_actuation_singularity",
    "traj_ik_failed",
    "ref_obstacle",
    "ref_installation_space",
    "ref_self_collision",
    "ref_assembly_mode",
    "ref_joint_range",
    "ref_position_error",
    "ref_condition",
    "ref_actuation_singularity",
    "ref_leg_singularity",
    "ref_ik_failed",
    "ref_ik_all_singular",
    "ref_coupling_unreachable",
    "ref_leg_too_short",
    "param_conic_base_near_axis",
    "param_conic_base_elevation",
    "param_base_size",
    "param_platform_size",
    "param_min_joint_distance",
    "param_base_tilt",
    "param_chain_length",
    "param_platform_base_ratio",
    "param_mirror_ratio",
    "invalid_input",
    "numeric_error",
];

/// Stage code of a valid particle (SPEC.md §5.2).
pub const STAGE_VALID: u32 = 0;
/// Stage code `invalid_input` (SPEC.md §5.2): wrong length or non-finite parameters.
pub const STAGE_INVALID_INPUT: u32 = 45;
/// Stage code `numeric_error` (SPEC.md §5.2).
pub const STAGE_NUMERIC_ERROR: u32 = 46;
/// Number of stage codes (0 ..= 46).
pub const N_STAGES: usize = STAGE_NAMES.len();
/// Penalty `fval` of the stage `invalid_input` (SPEC.md §5.2).
pub const FVAL_INVALID_INPUT: f64 = 1e14;

/// Name of a stage code, `None` outside 0 ..= 46.
pub fn stage_name(code: u32) -> Option<&'static str> {
    STAGE_NAMES.get(code as usize).copied()
}

/// Stage code of a name of SPEC.md §5.2.
pub fn stage_code(name: &str) -> Option<u32> {
    STAGE_NAMES.iter().position(|&n| n == name).map(|i| i as u32)
}

/// Layout of one per-particle record (SPEC.md §5.7, §9.3):
/// `[fval, stage_code, assembly_mode, eval_us, obj_norm[n_obj], obj_phys[n_obj], g[n_con], extras[n_extras]]`.
///
/// All entries are `f64`; integers (`stage_code`, `assembly_mode`) are exact small integers;
/// `null` (not reached / not applicable) is NaN. Objective and constraint order is the model layout.
/// The extras are further physical values of the model ([`RECORD_EXTRAS`] for the fitness
/// models, none for `null:<d>`).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct RecordLayout {
    /// Number of objectives (`obj_norm` and `obj_phys` each have this many entries).
    pub n_objectives: u32,
    /// Number of raw constraint values `g` (≤ 0 feasible).
    pub n_constraints: u32,
    /// Number of trailing physical extras after the constraints (SPEC.md §5.7).
    #[serde(default)]
    pub n_extras: u32,
}

/// Names of the record extras of the fitness models, in record order: the link tube section
/// chosen by the design optimization, outer diameter and wall thickness in m, NaN when it did not
/// run (SPEC.md §5.7, §7).
pub const RECORD_EXTRAS: [&str; 2] = ["link_outer_diameter", "link_wall_thickness"];

impl RecordLayout {
    /// Number of leading scalar fields (`fval`, `stage_code`, `assembly_mode`, `eval_us`).
    pub const FIXED: usize = 4;
    /// Offset of `fval`.
    pub const FVAL: usize = 0;
    /// Offset of `stage_code`.
    pub const STAGE_CODE: usize = 1;
    /// Offset of `assembly_mode`.
    pub const ASSEMBLY_MODE: usize = 2;
    /// Offset of `eval_us` (µs; the only entry excluded from bitwise determinism, SPEC.md §5.6).
    pub const EVAL_US: usize = 3;

    /// Layout with `n_objectives` objectives, `n_constraints` constraints and no extras.
    pub const fn new(n_objectives: u32, n_constraints: u32) -> Self {
        Self { n_objectives, n_constraints, n_extras: 0 }
    }

    /// The same layout with `n_extras` trailing extras.
    pub const fn with_extras(self, n_extras: u32) -> Self {
        Self { n_extras, ..self }
    }

    /// Record width in `f64`: `4 + 2·n_objectives + n_constraints + n_extras`.
    pub const fn width(&self) -> usize {
        self.extras_offset() + self.n_extras as usize
    }

    /// Offset of the first normalized objective.
    pub const fn obj_norm_offset(&self) -> usize {
        Self::FIXED
    }

    /// Offset of the first physical objective value.
    pub const fn obj_phys_offset(&self) -> usize {
        Self::FIXED + self.n_objectives as usize
    }

    /// Offset of the first raw constraint value.
    pub const fn constraints_offset(&self) -> usize {
        Self::FIXED + 2 * self.n_objectives as usize
    }

    /// Offset of the first extra (one past the last constraint value).
    pub const fn extras_offset(&self) -> usize {
        self.constraints_offset() + self.n_constraints as usize
    }

    /// View of record `i` of a response payload (`None` if out of range).
    pub fn record<'a>(&self, payload: &'a [f64], i: usize) -> Option<Record<'a>> {
        let w = self.width();
        payload.get(i * w..(i + 1) * w).map(|values| Record { layout: *self, values })
    }
}

/// Borrowed view of one record (SPEC.md §9.3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Record<'a> {
    layout: RecordLayout,
    values: &'a [f64],
}

impl<'a> Record<'a> {
    /// View of `values` (`values.len()` must equal `layout.width()`).
    pub fn new(layout: RecordLayout, values: &'a [f64]) -> Option<Self> {
        (values.len() == layout.width()).then_some(Self { layout, values })
    }

    /// Raw record values.
    pub fn values(&self) -> &'a [f64] {
        self.values
    }

    /// Scalar fitness (penalty for invalid particles).
    pub fn fval(&self) -> f64 {
        self.values[RecordLayout::FVAL]
    }

    /// Stage code (SPEC.md §5.2); `None` if the entry is not an integer in 0 ..= 46.
    pub fn stage_code(&self) -> Option<u32> {
        let v = self.values[RecordLayout::STAGE_CODE];
        (v >= 0.0 && v < N_STAGES as f64 && v.fract() == 0.0).then_some(v as u32)
    }

    /// Stage name (SPEC.md §5.2).
    pub fn stage(&self) -> Option<&'static str> {
        self.stage_code().and_then(stage_name)
    }

    /// Index of the chosen assembly mode; `None` if null (NaN) or not a non-negative integer.
    pub fn assembly_mode(&self) -> Option<u32> {
        let v = self.values[RecordLayout::ASSEMBLY_MODE];
        (v >= 0.0 && v.fract() == 0.0 && v <= u32::MAX as f64).then_some(v as u32)
    }

    /// Evaluation time of this particle, µs.
    pub fn eval_us(&self) -> f64 {
        self.values[RecordLayout::EVAL_US]
    }

    /// Normalized objectives (to minimize).
    pub fn obj_norm(&self) -> &'a [f64] {
        let o = self.layout.obj_norm_offset();
        &self.values[o..o + self.layout.n_objectives as usize]
    }

    /// Physical objective values (SI units, NaN = not reached).
    pub fn obj_phys(&self) -> &'a [f64] {
        let o = self.layout.obj_phys_offset();
        &self.values[o..o + self.layout.n_objectives as usize]
    }

    /// Raw constraint values (≤ 0 feasible, NaN = not reached).
    pub fn constraints(&self) -> &'a [f64] {
        &self.values[self.layout.constraints_offset()..self.layout.extras_offset()]
    }

    /// Trailing physical extras (SI units, NaN = not reached), e.g. [`RECORD_EXTRAS`].
    pub fn extras(&self) -> &'a [f64] {
        &self.values[self.layout.extras_offset()..]
    }
}

/// Fills `out` (one record of `layout`) with the `invalid_input` result (SPEC.md §5.2, §5.7):
/// `fval` = 1e14, stage 45, assembly mode null, every normalized objective = the penalty, physical
/// values, constraints and extras null. `eval_us` is left unchanged.
pub fn fill_invalid_input_record(layout: RecordLayout, out: &mut [f64]) {
    out[RecordLayout::FVAL] = FVAL_INVALID_INPUT;
    out[RecordLayout::STAGE_CODE] = f64::from(STAGE_INVALID_INPUT);
    out[RecordLayout::ASSEMBLY_MODE] = f64::NAN;
    let (o, p) = (layout.obj_norm_offset(), layout.obj_phys_offset());
    out[o..p].fill(FVAL_INVALID_INPUT);
    out[p..].fill(f64::NAN);
}

// ---------------------------------------------------------------------------------------------
// Model identifiers
// ---------------------------------------------------------------------------------------------

/// FNV-1a-64 of `bytes` (offset basis 0xcbf29ce484222325, prime 0x100000001b3).
pub const fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut i = 0;
    while i < bytes.len() {
        h ^= bytes[i] as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
        i += 1;
    }
    h
}

/// Model identifier of a canonical model description: FNV-1a-64 of its UTF-8 bytes (SPEC.md §9.3);
/// stable across server restarts.
pub fn model_id_of(canonical_description: &str) -> u64 {
    fnv1a64(canonical_description.as_bytes())
}

/// JSON spelling of a model identifier: 16 lower-case hex digits.
pub fn format_model_id(id: u64) -> String {
    format!("{id:016x}")
}

/// Parses the JSON spelling of a model identifier: exactly 16 lower-case hex digits, the output of
/// [`format_model_id`] (README §5). Everything else (fewer or more digits, upper case, a sign,
/// `0x`, whitespace) is `None`, so every identifier has exactly one spelling.
pub fn parse_model_id(s: &str) -> Option<u64> {
    if s.len() != 16 || !s.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f')) {
        return None;
    }
    u64::from_str_radix(s, 16).ok()
}

// ---------------------------------------------------------------------------------------------
// Service names and QoS
// ---------------------------------------------------------------------------------------------

/// Names of the four iceoryx2 services of one server instance (SPEC.md §9.2).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    /// Prefix (instance name).
    pub prefix: String,
    /// `<prefix>/eval`: request-response, `[f64]` + [`EvalRequestHeader`] → `[f64]` + [`EvalResponseHeader`].
    pub eval: String,
    /// `<prefix>/control`: request-response, `[u8]` JSON + [`ControlHeader`] both ways.
    pub control: String,
    /// `<prefix>/request_ready`: event, client → server after every `send()`.
    pub request_ready: String,
    /// `<prefix>/response_ready`: event, server → the requesting client's node only.
    pub response_ready: String,
}

impl ServiceNames {
    /// Service names for `prefix`.
    pub fn new(prefix: &str) -> Self {
        Self {
            prefix: prefix.to_owned(),
            eval: format!("{prefix}/eval"),
            control: format!("{prefix}/control"),
            request_ready: format!("{prefix}/request_ready"),
            response_ready: format!("{prefix}/response_ready"),
        }
    }

    /// Service names for the prefix of [`SERVICE_ENV`], else [`DEFAULT_SERVICE_PREFIX`].
    pub fn from_env() -> Self {
        Self::new(&service_prefix_from_env())
    }
}

/// Service prefix from [`SERVICE_ENV`] if set and non-empty, else [`DEFAULT_SERVICE_PREFIX`].
pub fn service_prefix_from_env() -> String {
    match std::env::var(SERVICE_ENV) {
        Ok(v) if !v.trim().is_empty() => v.trim().to_owned(),
        _ => DEFAULT_SERVICE_PREFIX.to_owned(),
    }
}

/// Quality of service the server creates the services with (SPEC.md §9.4). Clients open the
/// services without requirements; these values are informative for them.
pub mod qos {
    /// One server per instance: a request reaches every connected server.
    pub const MAX_SERVERS: usize = 1;
    /// Clients per request-response service.
    pub const MAX_CLIENTS: usize = 64;
    /// Nodes per request-response service.
    pub const MAX_NODES: usize = 128;
    /// Requests a client may have in flight.
    pub const MAX_ACTIVE_REQUESTS_PER_CLIENT: usize = 2;
    /// Requests a client may loan at once.
    pub const MAX_LOANED_REQUESTS: usize = 2;
    /// Responses buffered per pending request.
    pub const MAX_RESPONSE_BUFFER_SIZE: usize = 2;
    /// Responses a client may borrow per pending request.
    pub const MAX_BORROWED_RESPONSES_PER_PENDING_RESPONSE: usize = 2;
    /// Safe overflow for requests and responses: stuck peers cannot block the server.
    pub const SAFE_OVERFLOW: bool = true;
    /// Fire-and-forget requests are off: abandoned requests are skipped, never evaluated.
    pub const FIRE_AND_FORGET: bool = false;
    /// Listeners per event service.
    pub const EVENT_MAX_LISTENERS: usize = 128;
    /// Notifiers per event service.
    pub const EVENT_MAX_NOTIFIERS: usize = 128;
    /// Nodes per event service.
    pub const EVENT_MAX_NODES: usize = 128;
}

// ---------------------------------------------------------------------------------------------
// Compile-time layout checks (must match schema/README.md)
// ---------------------------------------------------------------------------------------------

const _: () = {
    use core::mem::{align_of, offset_of, size_of};
    assert!(size_of::<EvalRequestHeader>() == 40 && align_of::<EvalRequestHeader>() == 8);
    assert!(offset_of!(EvalRequestHeader, protocol_version) == 0);
    assert!(offset_of!(EvalRequestHeader, flags) == 4);
    assert!(offset_of!(EvalRequestHeader, batch_id) == 8);
    assert!(offset_of!(EvalRequestHeader, model_id) == 16);
    assert!(offset_of!(EvalRequestHeader, n_particles) == 24);
    assert!(offset_of!(EvalRequestHeader, n_params) == 28);
    assert!(offset_of!(EvalRequestHeader, deadline_unix_ns) == 32);

    assert!(size_of::<EvalResponseHeader>() == 48 && align_of::<EvalResponseHeader>() == 8);
    assert!(offset_of!(EvalResponseHeader, protocol_version) == 0);
    assert!(offset_of!(EvalResponseHeader, batch_status) == 4);
    assert!(offset_of!(EvalResponseHeader, batch_id) == 8);
    assert!(offset_of!(EvalResponseHeader, model_id) == 16);
    assert!(offset_of!(EvalResponseHeader, n_particles) == 24);
    assert!(offset_of!(EvalResponseHeader, record_width) == 28);
    assert!(offset_of!(EvalResponseHeader, n_objectives) == 32);
    assert!(offset_of!(EvalResponseHeader, n_constraints) == 36);
    assert!(offset_of!(EvalResponseHeader, compute_ns) == 40);

    assert!(size_of::<ControlHeader>() == 24 && align_of::<ControlHeader>() == 8);
    assert!(offset_of!(ControlHeader, protocol_version) == 0);
    assert!(offset_of!(ControlHeader, status) == 4);
    assert!(offset_of!(ControlHeader, request_id) == 8);
    assert!(offset_of!(ControlHeader, payload_len) == 16);
    assert!(offset_of!(ControlHeader, reserved0) == 20);

    assert!(size_of::<EvalElement>() == 8 && size_of::<ControlElement>() == 1);
    assert!(STAGE_INVALID_INPUT as usize == 45 && N_STAGES == 47);
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_sizes_and_alignments_as_documented() {
        use iceoryx2::prelude::*;
        let node = NodeBuilder::new().create::<local::Service>().unwrap();
        let name: ServiceName = "prfit-schema-test/eval".try_into().unwrap();
        let svc = node
            .service_builder(&name)
            .request_response::<[EvalElement], [EvalElement]>()
            .request_user_header::<EvalRequestHeader>()
            .response_user_header::<EvalResponseHeader>()
            .create()
            .unwrap();
        let cfg = svc.static_config();
        let (rq, rs) = (cfg.request_message_type_details(), cfg.response_message_type_details());
        assert_eq!(rq.user_header.type_name().to_string(), "prfit::EvalRequestHeader");
        assert_eq!((rq.user_header.size(), rq.user_header.alignment()), (40, 8));
        assert_eq!(rs.user_header.type_name().to_string(), "prfit::EvalResponseHeader");
        assert_eq!((rs.user_header.size(), rs.user_header.alignment()), (48, 8));
        assert_eq!(rq.payload.type_name().to_string(), "f64");
        assert_eq!((rq.payload.size(), rq.payload.alignment()), (8, 8));

        let name: ServiceName = "prfit-schema-test/control".try_into().unwrap();
        let svc = node
            .service_builder(&name)
            .request_response::<[ControlElement], [ControlElement]>()
            .request_user_header::<ControlHeader>()
            .response_user_header::<ControlHeader>()
            .create()
            .unwrap();
        let rq = svc.static_config().request_message_type_details();
        assert_eq!(rq.user_header.type_name().to_string(), "prfit::ControlHeader");
        assert_eq!((rq.user_header.size(), rq.user_header.alignment()), (24, 8));
        assert_eq!(rq.payload.type_name().to_string(), "u8");
    }

    #[test]
    fn status_codes_round_trip() {
        for s in BatchStatus::ALL {
            assert_eq!(BatchStatus::from_code(s.code()), Ok(s));
            let json = serde_json::to_string(&s).unwrap();
            assert_eq!(json, format!("\"{}\"", s.name()));
        }
        assert_eq!(BatchStatus::from_code(-99), Err(-99));
        assert_eq!(BatchStatus::Malformed.code(), -1);
        assert_eq!(BatchStatus::ModelError.code(), -10);
    }

    #[test]
    fn stage_table_matches_spec_anchors() {
        assert_eq!(stage_name(0), Some("valid"));
        assert_eq!(stage_name(22), Some("traj_ik_failed"));
        assert_eq!(stage_name(35), Some("ref_leg_too_short"));
        assert_eq!(stage_name(45), Some("invalid_input"));
        assert_eq!(stage_name(47), None);
        assert_eq!(stage_code("numeric_error"), Some(46));
        for (i, n) in STAGE_NAMES.iter().enumerate() {
            assert_eq!(stage_code(n), Some(i as u32), "duplicate stage name {n}");
        }
    }

    #[test]
    fn record_layout_offsets() {
        let l = RecordLayout::new(3, 2);
        assert_eq!(l.width(), 4 + 6 + 2);
        assert_eq!((l.obj_norm_offset(), l.obj_phys_offset(), l.constraints_offset()), (4, 7, 10));
        let payload: Vec<f64> = (0..2 * l.width()).map(|v| v as f64).collect();
        let r = l.record(&payload, 1).unwrap();
        assert_eq!(r.fval(), 12.0);
        assert_eq!(r.obj_norm(), &[16.0, 17.0, 18.0]);
        assert_eq!(r.obj_phys(), &[19.0, 20.0, 21.0]);
        assert_eq!(r.constraints(), &[22.0, 23.0]);
        assert!(l.record(&payload, 2).is_none());
        assert!(r.extras().is_empty());
    }

    #[test]
    fn record_extras_follow_the_constraints() {
        let l = RecordLayout::new(1, 2).with_extras(2);
        assert_eq!((l.width(), l.extras_offset()), (4 + 2 + 2 + 2, 8));
        let payload: Vec<f64> = (0..l.width()).map(|v| v as f64).collect();
        let r = l.record(&payload, 0).unwrap();
        assert_eq!(r.constraints(), &[6.0, 7.0]);
        assert_eq!(r.extras(), &[8.0, 9.0]);
        let h =
            EvalResponseHeader { n_objectives: 1, n_constraints: 2, record_width: 10, ..Default::default() };
        assert_eq!(h.record_layout(), l);
        let h = EvalResponseHeader { record_width: 3, ..h };
        assert_eq!(h.record_layout().n_extras, 0, "a too small width is not wrapped around");
    }

    #[test]
    fn invalid_input_record() {
        let l = RecordLayout::new(2, 1);
        let mut out = vec![0.0; l.width()];
        out[RecordLayout::EVAL_US] = 7.0;
        fill_invalid_input_record(l, &mut out);
        let r = Record::new(l, &out).unwrap();
        assert_eq!(r.fval(), 1e14);
        assert_eq!(r.stage(), Some("invalid_input"));
        assert_eq!(r.assembly_mode(), None);
        assert_eq!(r.eval_us(), 7.0);
        assert_eq!(r.obj_norm(), &[1e14, 1e14]);
        assert!(r.obj_phys().iter().chain(r.constraints()).all(|v| v.is_nan()));
    }

    #[test]
    fn fnv1a64_reference_values() {
        // Published FNV-1a-64 test vectors.
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x8594_4171_f739_67e8);
        let id = model_id_of("null:17");
        assert_eq!(parse_model_id(&format_model_id(id)), Some(id));
        assert_eq!(format_model_id(1), "0000000000000001");
        assert_eq!(parse_model_id(""), None);
        assert_eq!(parse_model_id("12345678901234567"), None);
        assert_eq!(parse_model_id("xyz"), None);
    }

    #[test]
    fn model_ids_have_one_spelling() {
        for id in [0, 1, 0xdead_beef, model_id_of("null:17"), u64::MAX] {
            assert_eq!(parse_model_id(&format_model_id(id)), Some(id), "{id:#x}");
        }
        assert_eq!(parse_model_id("00000000deadbeef"), Some(0xdead_beef));
        for bad in [
            "+1",
            "+000000000000001",
            "-000000000000001",
            "00000000DEADBEEF",
            "00000000DeadBeef",
            "000000000000001",
            "00000000000000001",
            "0x00000000000001",
            "0x0000000000000001",
            " 000000000000001",
            "000000000000001 ",
            "0000000\n00000001",
            "1",
            "",
        ] {
            assert_eq!(parse_model_id(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn service_names() {
        let n = ServiceNames::new("prfit-a");
        assert_eq!(n.eval, "prfit-a/eval");
        assert_eq!(n.control, "prfit-a/control");
        assert_eq!(n.request_ready, "prfit-a/request_ready");
        assert_eq!(n.response_ready, "prfit-a/response_ready");
    }

    #[test]
    fn headers_default_to_zero() {
        let h = EvalRequestHeader::default();
        assert_eq!((h.protocol_version, h.flags, h.n_particles), (0, 0, 0));
        let h = EvalRequestHeader::new(1, 2, 3, 4, 5);
        assert_eq!(h.protocol_version, PROTOCOL_VERSION);
        assert_eq!(ControlHeader::default().reserved0, 0);
    }
}
