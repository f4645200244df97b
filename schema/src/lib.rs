//! Wire format of the prfit iceoryx2 transport (docs/model.md §9.2, §9.3).
//!
//! This crate is the single source of truth for the bytes that cross the shared memory between
//! `prfit-server` and its clients: the `#[repr(C)]` user headers of the eval and control services,
//! the status codes, the per-particle result record, the service names and QoS, and the JSON
//! commands of the control plane. `schema/README.md` documents the same layout for clients written
//! in other languages; the compile-time assertions at the bottom of this file keep both in sync.
//! The record layout, the stage codes and names and the model identifier are defined once in
//! `prfit-vocab` (shared with `prfit-core`) and re-exported here under their wire names.
//!
//! Every header derives [`ZeroCopySend`] with an explicit, language-neutral type name, is
//! `Default`, and has only fixed-size fields with explicit padding (`reserved*` fields must be zero).

use core::fmt;

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

pub mod control;
pub mod ipc;

/// Version of the wire layout; bumped on every change of a header, record or command (docs/model.md §9.3).
pub const PROTOCOL_VERSION: u32 = 2;

/// iceoryx2 version the services are created with; peers must use exactly this one (docs/model.md §9.1).
pub const ICEORYX2_VERSION: &str = "0.10.0";

/// Default service-name prefix (docs/interfaces.md §4).
pub const DEFAULT_SERVICE_PREFIX: &str = "prfit";

/// Environment variable that overrides the service-name prefix in every client (docs/interfaces.md §4).
pub const SERVICE_ENV: &str = "PRFIT_SERVICE";

/// Element type of the eval request and response slices (`[f64]`, iceoryx2 type name `f64`).
pub type EvalElement = f64;

/// Element type of the control request and response slices (`[u8]`, UTF-8 JSON, type name `u8`).
pub type ControlElement = u8;

// ---------------------------------------------------------------------------------------------
// Headers
// ---------------------------------------------------------------------------------------------

/// User header of an eval request (`<prefix>/eval`, docs/model.md §9.3); 40 bytes, alignment 8.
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

/// User header of an eval response (docs/model.md §9.3); 48 bytes, alignment 8.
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

/// Defines [`BatchStatus`] from one row per status: variant, wire code, snake_case name (JSON,
/// logs) and description.
macro_rules! batch_statuses {
    ($($variant:ident = $code:literal, $name:literal, $doc:literal;)+) => {
        /// Status of an eval batch or control command (`batch_status`, `ControlHeader::status`),
        /// docs/model.md §9.3.
        ///
        /// 0 is success; every failure is negative and comes with an empty eval payload (control: a
        /// JSON error object). Per-particle problems (NaN input, numeric failures) are *not* batch
        /// errors: they are reported in the particle's record (`stage_code`).
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
        #[serde(rename_all = "snake_case")]
        #[repr(i32)]
        pub enum BatchStatus {
            $(#[doc = $doc] $variant = $code,)+
        }

        impl BatchStatus {
            /// All status values in code order (0, −1, −2, …).
            pub const ALL: [BatchStatus; 14] = [$(BatchStatus::$variant,)+];

            /// snake_case name used in JSON and logs.
            pub const fn name(self) -> &'static str {
                match self {
                    $(BatchStatus::$variant => $name,)+
                }
            }
        }
    };
}

batch_statuses! {
    Ok = 0, "ok", "Success.";
    Malformed = -1, "malformed", "Inconsistent request: `n_particles·n_params` ≠ slice length, nonzero \
        reserved fields or flags, `payload_len` ≠ slice length, payload not UTF-8.";
    UnknownModel = -2, "unknown_model", "`model_id` is not loaded (never loaded, unloaded, evicted from the \
        LRU cache, server restart).";
    ProtocolMismatch = -3, "protocol_mismatch", "`protocol_version` differs from the server's \
        [`PROTOCOL_VERSION`].";
    DeadlineExpired = -4, "deadline_expired", "The request arrived after `deadline_unix_ns`.";
    ShuttingDown = -5, "shutting_down", "The server is shutting down.";
    OversizedBatch = -6, "oversized_batch", "`n_particles` exceeds the server's batch limit \
        (`server_info.max_batch_particles`).";
    DimensionMismatch = -7, "dimension_mismatch", "`n_params` differs from the dimension of the model.";
    Internal = -8, "internal", "The server could not build the response (e.g. shared-memory allocation \
        failed).";
    BadCommand = -9, "bad_command", "Control: invalid JSON, unknown `cmd`, missing or ill-typed fields.";
    ModelError = -10, "model_error", "Control: `load_model` failed (unknown structure or model, invalid \
        task or options, a task whose evaluation would exceed the server's memory budget).";
    Cancelled = -11, "cancelled", "Evaluation stopped because the deadline passed during compute \
        (checked before every particle); the payload holds the records of the first `n_particles` \
        particles (request order), the rest were not evaluated.";
    ClientLimit = -12, "client_limit", "The request exceeds a per-client limit: the particles this client \
        has queued or in flight (`server_info.max_client_particles`) or the client ports of its process \
        (`server_info.max_clients_per_process`); nothing was evaluated.";
    PayloadTooLarge = -13, "payload_too_large", "Control: the payload is larger than \
        `server_info.max_control_bytes`; it was not parsed.";
}

impl BatchStatus {
    /// Wire integer.
    pub const fn code(self) -> i32 {
        self as i32
    }

    /// Status for a wire integer; unknown codes are returned as `Err(code)`.
    pub fn from_code(code: i32) -> Result<Self, i32> {
        Self::ALL.iter().copied().find(|s| s.code() == code).ok_or(code)
    }
}

impl fmt::Display for BatchStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({})", self.name(), self.code())
    }
}

// ---------------------------------------------------------------------------------------------
// Records, stage codes and model identifiers (defined in `prfit-vocab`, shared with the core)
// ---------------------------------------------------------------------------------------------

pub use prfit_vocab::{
    FVAL_INVALID_INPUT, N_STAGES, RECORD_EXTRAS, RECORD_HEAD, Record, RecordLayout, STAGE_INVALID_INPUT,
    STAGE_NAMES, STAGE_NUMERIC_ERROR, STAGE_VALID, Stage, fill_invalid_input_record, fnv1a64,
    format_model_id, model_id, model_id_of, parse_model_id, stage_code, stage_name,
};

// ---------------------------------------------------------------------------------------------
// Service names and QoS
// ---------------------------------------------------------------------------------------------

/// Names of the four iceoryx2 services of one server instance (docs/model.md §9.2).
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

/// Quality of service the server creates the services with (docs/model.md §9.4). Clients open the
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

/// Asserts the size (alignment 8) and the field offsets of a header, in bytes.
macro_rules! assert_layout {
    ($header:ty, $size:literal bytes { $($field:ident: $offset:literal),+ $(,)? }) => {
        assert!(size_of::<$header>() == $size && align_of::<$header>() == 8);
        $(assert!(offset_of!($header, $field) == $offset);)+
    };
}

const _: () = {
    use core::mem::{align_of, offset_of, size_of};
    assert_layout!(EvalRequestHeader, 40 bytes {
        protocol_version: 0, flags: 4, batch_id: 8, model_id: 16, n_particles: 24, n_params: 28,
        deadline_unix_ns: 32,
    });
    assert_layout!(EvalResponseHeader, 48 bytes {
        protocol_version: 0, batch_status: 4, batch_id: 8, model_id: 16, n_particles: 24,
        record_width: 28, n_objectives: 32, n_constraints: 36, compute_ns: 40,
    });
    assert_layout!(ControlHeader, 24 bytes {
        protocol_version: 0, status: 4, request_id: 8, payload_len: 16, reserved0: 20,
    });
    assert!(size_of::<EvalElement>() == 8 && size_of::<ControlElement>() == 1);
    assert!(STAGE_INVALID_INPUT as usize == 45 && N_STAGES == 47);
};

#[cfg(test)]
mod tests {
    use iceoryx2::service::static_config::message_type_details::MessageTypeDetails;

    use super::*;

    /// Request and response message type details of a request-response service `name` with
    /// slice element `$element` and the user headers `$request`, `$response`.
    macro_rules! message_types {
        ($node:expr, $name:literal, [$element:ty], $request:ty, $response:ty) => {{
            let name: ServiceName = $name.try_into().unwrap();
            let svc = $node
                .service_builder(&name)
                .request_response::<[$element], [$element]>()
                .request_user_header::<$request>()
                .response_user_header::<$response>()
                .create()
                .unwrap();
            let cfg = svc.static_config();
            (*cfg.request_message_type_details(), *cfg.response_message_type_details())
        }};
    }

    #[test]
    fn type_names_sizes_and_alignments_as_documented() {
        use iceoryx2::prelude::*;
        let node = NodeBuilder::new().create::<local::Service>().unwrap();
        let header = |d: &MessageTypeDetails| {
            (d.user_header.type_name().to_string(), d.user_header.size(), d.user_header.alignment())
        };
        let payload = |d: &MessageTypeDetails| (d.payload.type_name().to_string(), d.payload.size());
        let (rq, rs) = message_types!(
            node,
            "prfit-schema-test/eval",
            [EvalElement],
            EvalRequestHeader,
            EvalResponseHeader
        );
        assert_eq!(header(&rq), ("prfit::EvalRequestHeader".into(), 40, 8));
        assert_eq!(header(&rs), ("prfit::EvalResponseHeader".into(), 48, 8));
        assert_eq!((payload(&rq), rq.payload.alignment()), (("f64".into(), 8), 8));
        let (rq, rs) =
            message_types!(node, "prfit-schema-test/control", [ControlElement], ControlHeader, ControlHeader);
        assert_eq!((header(&rq), header(&rs)), (("prfit::ControlHeader".into(), 24, 8), header(&rq)));
        assert_eq!(payload(&rq), ("u8".into(), 1));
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
    fn response_header_announces_the_record_layout() {
        let l = RecordLayout::new(1, 2).with_extras(2);
        let h =
            EvalResponseHeader { n_objectives: 1, n_constraints: 2, record_width: 10, ..Default::default() };
        assert_eq!(h.record_layout(), l);
        let h = EvalResponseHeader { record_width: 3, ..h };
        assert_eq!(h.record_layout().n_extras, 0, "a too small width is not wrapped around");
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
