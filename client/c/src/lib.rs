//! C ABI of the prfit client (docs/model.md §9.5, docs/interfaces.md §4).
//!
//! A thin layer over the Rust client [`prfit_client::Client`]: an opaque connection handle, model
//! loading, batch evaluation into caller-owned buffers, and a thread-local error message. The C
//! header `include/prfit.h` is generated from this file by cbindgen (configuration
//! `cbindgen.toml`); it is committed, and the test `tests/header.rs` fails when it is stale
//! (`PRFIT_UPDATE_HEADER=1 cargo test -p prfit-c --test header` rewrites it). `cargo build` never
//! runs cbindgen, so building stays offline and deterministic.
//!
//! # Contract of every entry point
//!
//! * No Rust allocation is visible to C except the handle of `prfit_client_new` (released by
//!   `prfit_client_free`) and the layout strings of `prfit_model_name`, which the handle owns and
//!   keeps unchanged until it is freed; strings returned by `prfit_status_name`/`prfit_stage_name`
//!   are static.
//! * Every pointer argument is checked for NULL and alignment; slices passed to `prfit_evaluate`
//!   must not overlap. Violations return `PRFIT_STATUS_INVALID_ARGUMENT` instead of reading or
//!   writing. What cannot be checked (dangling pointers, buffers shorter than their stated
//!   length, strings without a terminating NUL, one handle used by two threads at once) remains
//!   the caller's responsibility, as in any C API.
//! * Panics never cross the boundary: every entry point runs inside `catch_unwind` and reports
//!   `PRFIT_STATUS_PANIC`; a handle whose call panicked is poisoned and refuses further calls.
//! * Failures store their status and message in thread-local storage (`prfit_last_status`,
//!   `prfit_last_error`); successful calls leave them unchanged (like `errno`).
//!
//! `unsafe` is confined to this crate (the workspace denies it): each block states why it is sound.
#![allow(unsafe_code)]

use std::any::Any;
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::ffi::{CStr, CString, c_char, c_int};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::ptr;
use std::sync::OnceLock;
use std::time::Duration;

use prfit_client::prfit_schema::{self, BatchStatus, RecordLayout};
use prfit_client::{Client, ClientError, MAX_IN_FLIGHT, ModelHandle, Pending};
use serde_json::Value;

// ---------------------------------------------------------------------------------------------
// Constants exported to C
// ---------------------------------------------------------------------------------------------

/// Wire protocol version this library speaks (schema/README.md §7).
pub const PRFIT_PROTOCOL_VERSION: u32 = 2;
/// Per-call deadline used when `prfit_client_new` gets `deadline_s <= 0` or NaN, in s (docs/model.md §9.4).
pub const PRFIT_DEFAULT_DEADLINE_S: f64 = 600.0;
/// Largest accepted per-call deadline, s (one year).
pub const PRFIT_MAX_DEADLINE_S: f64 = 31_536_000.0;
/// Record index of `fval` (docs/model.md §9.3).
pub const PRFIT_RECORD_FVAL: u32 = 0;
/// Record index of `stage_code` (an exact integer, see `prfit_stage_name`).
pub const PRFIT_RECORD_STAGE_CODE: u32 = 1;
/// Record index of `assembly_mode` (an exact integer; NaN = none).
pub const PRFIT_RECORD_ASSEMBLY_MODE: u32 = 2;
/// Record index of `eval_us`, the evaluation time of the particle in µs (not reproducible).
pub const PRFIT_RECORD_EVAL_US: u32 = 3;
/// Record index of `obj_norm[0]`; `obj_phys` starts at `PRFIT_RECORD_OBJ_NORM + n_objectives`,
/// `g` at `PRFIT_RECORD_OBJ_NORM + 2 * n_objectives`.
pub const PRFIT_RECORD_OBJ_NORM: u32 = 4;
/// Stage code of a valid particle (docs/model.md §5.2).
pub const PRFIT_STAGE_VALID: u32 = 0;
/// Stage code `invalid_input` (non-finite parameters; `fval` = 1e14), docs/model.md §5.2.
pub const PRFIT_STAGE_INVALID_INPUT: u32 = 45;

/// Which text of a model layout `prfit_model_name` returns (its `int kind` argument): the names
/// and units of `prfit layout --json` (docs/interfaces.md §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(i32)]
pub enum PrfitName {
    /// Name of parameter `index` (`0 .. dim`), e.g. `"scale"`; wire and CSV order.
    Parameter = 0,
    /// SI unit of the physical value parameter `index` sets (`"m"`, `"rad"`; `""` = none). The
    /// parameter itself is the normalized value of docs/model.md §1.7, inside the bounds of
    /// `prfit_model_bounds`.
    ParameterUnit = 1,
    /// Name of objective `index` (`0 .. n_objectives`), e.g. `"f1"`; record order of `obj_norm`
    /// and `obj_phys`.
    Objective = 2,
    /// SI unit of the physical value `obj_phys` of objective `index` (`""` = none).
    ObjectiveUnit = 3,
    /// Name of constraint `index` (`0 .. n_constraints`); record order of `g`.
    Constraint = 4,
    /// Unit of the raw value `g` of constraint `index` (`""` = none).
    ConstraintUnit = 5,
}

impl PrfitName {
    /// Every kind, in code order.
    const ALL: [PrfitName; 6] = [
        Self::Parameter,
        Self::ParameterUnit,
        Self::Objective,
        Self::ObjectiveUnit,
        Self::Constraint,
        Self::ConstraintUnit,
    ];

    /// Kind of a C `int`, `None` for codes this library does not define.
    fn from_code(code: c_int) -> Option<Self> {
        Self::ALL.iter().copied().find(|k| *k as c_int == code)
    }
}

// ---------------------------------------------------------------------------------------------
// Status codes
// ---------------------------------------------------------------------------------------------

/// Status of a `prfit_*` call (`int` return value). 0 is success; -1 ..= -13 mirror the wire
/// status codes of the server (schema/README.md §3), -100 and below come from this library.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(i32)]
pub enum PrfitStatus {
    /// Success.
    Ok = 0,
    /// Server: inconsistent request (sizes, reserved fields, non-UTF-8 text).
    Malformed = -1,
    /// Server: the model id is not loaded. Models loaded through the same handle are reloaded
    /// automatically once (server restart, LRU eviction) before this is reported.
    UnknownModel = -2,
    /// Server: protocol version mismatch between this library and the server.
    ProtocolMismatch = -3,
    /// Server: the batch arrived after its deadline and was not evaluated.
    DeadlineExpired = -4,
    /// Server: the server is shutting down.
    ShuttingDown = -5,
    /// Server: more particles than the server accepts per batch (`max_batch_particles`).
    OversizedBatch = -6,
    /// Server: `d` differs from the model dimension.
    DimensionMismatch = -7,
    /// Server: internal failure while building the response (e.g. shared memory exhausted).
    Internal = -8,
    /// Server: control command rejected (invalid JSON, unknown command or fields).
    BadCommand = -9,
    /// Server: `prfit_load_model` failed (unknown structure, invalid task or options).
    ModelError = -10,
    /// Server: evaluation stopped because the deadline passed during compute (checked before every
    /// particle); the records of the particles finished first were returned.
    Cancelled = -11,
    /// Server: a per-client limit (queued particles, client ports per process) was exceeded.
    ClientLimit = -12,
    /// Server: the control payload exceeds the server's `max_control_bytes`.
    PayloadTooLarge = -13,
    /// NULL or misaligned pointer, overlapping buffers, zero sizes, invalid UTF-8 or deadline.
    InvalidArgument = -100,
    /// `out_len` is smaller than `n * record_width`; nothing was sent.
    BufferTooSmall = -101,
    /// No server on the service (none appeared before the deadline, or none received the request).
    NoServer = -102,
    /// The server disconnected (died) before answering.
    ServerGone = -103,
    /// No response within the deadline; the request was abandoned.
    Timeout = -104,
    /// A shared-memory (iceoryx2) operation failed.
    IpcError = -105,
    /// The server's answer violates the protocol (sizes, ids, unknown status code, JSON).
    ProtocolError = -106,
    /// Internal error of this library (caught panic); the handle is unusable afterwards.
    Panic = -107,
}

impl PrfitStatus {
    /// Every status, success first.
    const ALL: [PrfitStatus; 22] = [
        Self::Ok,
        Self::Malformed,
        Self::UnknownModel,
        Self::ProtocolMismatch,
        Self::DeadlineExpired,
        Self::ShuttingDown,
        Self::OversizedBatch,
        Self::DimensionMismatch,
        Self::Internal,
        Self::BadCommand,
        Self::ModelError,
        Self::Cancelled,
        Self::ClientLimit,
        Self::PayloadTooLarge,
        Self::InvalidArgument,
        Self::BufferTooSmall,
        Self::NoServer,
        Self::ServerGone,
        Self::Timeout,
        Self::IpcError,
        Self::ProtocolError,
        Self::Panic,
    ];

    /// The C `int` of this status.
    pub const fn code(self) -> c_int {
        self as c_int
    }

    /// Status of a C `int`, `None` for codes this library does not define.
    pub fn from_code(code: c_int) -> Option<Self> {
        Self::ALL.iter().copied().find(|s| s.code() == code)
    }

    /// Status mirroring a wire status code of the server: [`PrfitStatus::ALL`] starts with
    /// [`BatchStatus::ALL`] (code 0, −1, …), checked at compile time below.
    pub const fn from_batch(status: BatchStatus) -> Self {
        Self::ALL[status.code().unsigned_abs() as usize]
    }

    /// snake_case name (the wire name [`BatchStatus::name`] for server statuses, schema/README.md §3).
    pub fn name(self) -> &'static CStr {
        match self {
            Self::InvalidArgument => c"invalid_argument",
            Self::BufferTooSmall => c"buffer_too_small",
            Self::NoServer => c"no_server",
            Self::ServerGone => c"server_gone",
            Self::Timeout => c"timeout",
            Self::IpcError => c"ipc_error",
            Self::ProtocolError => c"protocol_error",
            Self::Panic => c"panic",
            wire => WIRE_STATUS_NAMES
                .get(wire.code().unsigned_abs() as usize)
                .and_then(|bytes| CStr::from_bytes_until_nul(bytes).ok())
                .unwrap_or(c"unknown"),
        }
    }
}

/// Room for the longest wire status name and its NUL.
const STATUS_NAME_BYTES: usize = 24;

/// [`BatchStatus::name`] of every [`BatchStatus::ALL`] entry as a NUL-terminated C string, built at
/// compile time (a name that does not fit fails the build).
static WIRE_STATUS_NAMES: [[u8; STATUS_NAME_BYTES]; BatchStatus::ALL.len()] = {
    let mut table = [[0; STATUS_NAME_BYTES]; BatchStatus::ALL.len()];
    let mut i = 0;
    while i < table.len() {
        let name = BatchStatus::ALL[i].name().as_bytes();
        assert!(name.len() < STATUS_NAME_BYTES);
        let mut j = 0;
        while j < name.len() {
            table[i][j] = name[j];
            j += 1;
        }
        i += 1;
    }
    table
};

// The wire statuses are mirrored code for code, and the exported record indices match the schema.
const _: () = {
    let mut i = 0;
    while i < BatchStatus::ALL.len() {
        assert!(PrfitStatus::ALL[i].code() == BatchStatus::ALL[i].code());
        i += 1;
    }
    assert!(PRFIT_PROTOCOL_VERSION == prfit_schema::PROTOCOL_VERSION);
    assert!(PRFIT_RECORD_FVAL as usize == RecordLayout::FVAL);
    assert!(PRFIT_RECORD_STAGE_CODE as usize == RecordLayout::STAGE_CODE);
    assert!(PRFIT_RECORD_ASSEMBLY_MODE as usize == RecordLayout::ASSEMBLY_MODE);
    assert!(PRFIT_RECORD_EVAL_US as usize == RecordLayout::EVAL_US);
    assert!(PRFIT_RECORD_OBJ_NORM as usize == RecordLayout::FIXED);
    assert!(PRFIT_STAGE_VALID == prfit_schema::STAGE_VALID);
    assert!(PRFIT_STAGE_INVALID_INPUT == prfit_schema::STAGE_INVALID_INPUT);
};

// ---------------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------------

/// A failed call: status and message for the thread-local error slot.
#[derive(Debug, Clone, PartialEq)]
struct Failure {
    status: PrfitStatus,
    message: String,
}

impl Failure {
    fn new(status: PrfitStatus, message: impl Into<String>) -> Self {
        Self { status, message: message.into() }
    }

    fn invalid(message: impl Into<String>) -> Self {
        Self::new(PrfitStatus::InvalidArgument, message)
    }

    fn panic(payload: &(dyn Any + Send)) -> Self {
        let what = payload
            .downcast_ref::<&str>()
            .copied()
            .or_else(|| payload.downcast_ref::<String>().map(String::as_str))
            .unwrap_or("non-string payload");
        Self::new(PrfitStatus::Panic, format!("internal error (panic): {what}"))
    }
}

impl From<ClientError> for Failure {
    fn from(e: ClientError) -> Self {
        let status = match &e {
            ClientError::InvalidServiceName(_) | ClientError::InvalidArgument(_) => {
                PrfitStatus::InvalidArgument
            }
            ClientError::ServiceNotFound { .. } | ClientError::NoServer => PrfitStatus::NoServer,
            ClientError::Ipc { .. } | ClientError::IpcRoot(_) => PrfitStatus::IpcError,
            ClientError::ServerGone => PrfitStatus::ServerGone,
            ClientError::Timeout(_) => PrfitStatus::Timeout,
            ClientError::Batch(s) => PrfitStatus::from_batch(*s),
            ClientError::Cancelled { .. } => PrfitStatus::Cancelled,
            ClientError::Command(body) => {
                BatchStatus::from_code(body.code).map_or(PrfitStatus::ProtocolError, PrfitStatus::from_batch)
            }
            ClientError::UnknownStatus(_) | ClientError::Protocol(_) => PrfitStatus::ProtocolError,
        };
        Self::new(status, e.to_string())
    }
}

thread_local! {
    /// Status and message of the last failed call on this thread.
    static LAST_ERROR: RefCell<(PrfitStatus, String)> = const { RefCell::new((PrfitStatus::Ok, String::new())) };
}

/// Stores `failure` as this thread's last error and returns its status code.
fn fail(failure: Failure) -> c_int {
    let code = failure.status.code();
    let mut message = failure.message;
    if message.contains('\0') {
        message = message.replace('\0', "\u{fffd}");
    }
    // `try_with`/`try_borrow_mut`: never panic, even during thread teardown.
    let _ = LAST_ERROR.try_with(|slot| {
        if let Ok(mut slot) = slot.try_borrow_mut() {
            *slot = (failure.status, message);
        }
    });
    code
}

/// Runs `f`, converting its error or a panic into a stored failure and a status code.
fn guard(f: impl FnOnce() -> Result<(), Failure>) -> c_int {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => PrfitStatus::Ok.code(),
        Ok(Err(e)) => fail(e),
        Err(payload) => fail(Failure::panic(&*payload)),
    }
}

// ---------------------------------------------------------------------------------------------
// Handle and argument checks
// ---------------------------------------------------------------------------------------------

/// Opaque connection to one `prfit-server` (`prfit_client` in C). Not thread-safe: use one
/// handle per thread, or serialize calls; a handle may move between threads.
pub struct PrfitClient {
    client: Client,
    /// Shape and layout of every model loaded through this handle (buffer-size checks and the
    /// `prfit_model_*` queries). An entry is never replaced or removed while the handle lives, so
    /// the strings handed out by `prfit_model_name` stay valid.
    models: BTreeMap<u64, LoadedModel>,
    /// Batches of `prfit_submit` not yet collected by `prfit_poll`.
    submitted: Vec<Submitted>,
    /// Set when a call panicked: the client state is unknown, further calls are refused.
    poisoned: bool,
}

/// A batch of `prfit_submit` in flight: its ticket and the size of its records, in `f64`.
#[derive(Debug)]
struct Submitted {
    pending: Pending,
    records_len: usize,
}

/// What a handle knows about a model it loaded: the reply of `load_model` (schema/README.md §5)
/// with the layout (`prfit layout --json`, docs/interfaces.md §3) in C form.
#[derive(Debug, Clone, PartialEq)]
struct LoadedModel {
    /// Parameters per particle.
    dim: u32,
    /// `f64` per record.
    width: u32,
    /// Objectives per record.
    n_objectives: u32,
    /// Constraints per record.
    n_constraints: u32,
    /// Lower bounds of the normalized parameters (docs/model.md §1.7), `dim` entries.
    lower: Box<[f64]>,
    /// Upper bounds of the normalized parameters, `dim` entries.
    upper: Box<[f64]>,
    /// The texts of every [`PrfitName`] kind, indexed by its code.
    names: [Box<[CString]>; PrfitName::ALL.len()],
}

impl LoadedModel {
    /// Checks the reply of `load_model` and converts its layout; a layout that does not match
    /// the record shape or lacks a field is a protocol error of the server.
    fn new(model: &ModelHandle) -> Result<Self, Failure> {
        let bad = |why: String| {
            Failure::new(
                PrfitStatus::ProtocolError,
                format!("layout of model {:016x}: {why}", model.model_id),
            )
        };
        let dim = u32::try_from(model.dim).map_err(|_| bad("dimension exceeds u32".into()))?;
        let list = |key: &str, want: usize| -> Result<&[Value], Failure> {
            let items = model
                .layout
                .get(key)
                .and_then(Value::as_array)
                .ok_or_else(|| bad(format!("no {key} array")))?;
            if items.len() != want {
                return Err(bad(format!("{} {key}, expected {want}", items.len())));
            }
            Ok(items)
        };
        let texts = |items: &[Value], key: &str| -> Result<Box<[CString]>, Failure> {
            items
                .iter()
                .map(|item| {
                    let text = item
                        .get(key)
                        .and_then(Value::as_str)
                        .ok_or_else(|| bad(format!("entry without string {key}")))?;
                    CString::new(text).map_err(|_| bad(format!("{key} {text:?} contains NUL")))
                })
                .collect()
        };
        let numbers = |items: &[Value], key: &str| -> Result<Box<[f64]>, Failure> {
            items
                .iter()
                .map(|item| {
                    item.get(key)
                        .and_then(Value::as_f64)
                        .ok_or_else(|| bad(format!("parameter without number {key}")))
                })
                .collect()
        };
        let parameters = list("parameters", model.dim)?;
        let objectives = list("objectives", model.record.n_objectives as usize)?;
        let constraints = list("constraints", model.record.n_constraints as usize)?;
        let (lower, upper) = (numbers(parameters, "lower")?, numbers(parameters, "upper")?);
        if let Some(j) = (0..lower.len()).find(|&j| !(lower[j] <= upper[j])) {
            return Err(bad(format!("parameter {j} has bounds [{}, {}]", lower[j], upper[j])));
        }
        Ok(Self {
            dim,
            width: model.record.width,
            n_objectives: model.record.n_objectives,
            n_constraints: model.record.n_constraints,
            lower,
            upper,
            names: [
                texts(parameters, "name")?,
                texts(parameters, "unit")?,
                texts(objectives, "name")?,
                texts(objectives, "unit")?,
                texts(constraints, "name")?,
                texts(constraints, "unit")?,
            ],
        })
    }
}

impl PrfitClient {
    /// The model `model_id` as loaded through this handle, else `PRFIT_STATUS_UNKNOWN_MODEL`.
    fn model(&self, model_id: u64) -> Result<&LoadedModel, Failure> {
        self.models.get(&model_id).ok_or_else(|| {
            Failure::new(
                PrfitStatus::UnknownModel,
                format!("model {model_id:016x} was not loaded through this handle (prfit_load_model)"),
            )
        })
    }
}

/// Runs `f` on the handle behind `client` under [`guard`] semantics, poisoning it on panic.
///
/// # Safety
/// `client` is NULL or a live handle from `prfit_client_new` that no other thread uses meanwhile.
unsafe fn with_client(
    client: *mut PrfitClient,
    f: impl FnOnce(&mut PrfitClient) -> Result<(), Failure>,
) -> c_int {
    // SAFETY: by the caller's contract the pointer is NULL or points to a live, exclusively used
    // `PrfitClient` created by `Box::into_raw` (hence aligned and initialized).
    let Some(handle) = (unsafe { client.as_mut() }) else {
        return fail(Failure::invalid("client is NULL"));
    };
    if handle.poisoned {
        return fail(Failure::new(
            PrfitStatus::Panic,
            "the client is unusable after an internal error; free it and connect again",
        ));
    }
    match catch_unwind(AssertUnwindSafe(|| f(&mut *handle))) {
        Ok(Ok(())) => PrfitStatus::Ok.code(),
        Ok(Err(e)) => fail(e),
        Err(payload) => {
            handle.poisoned = true;
            fail(Failure::panic(&*payload))
        }
    }
}

/// Reads an optional UTF-8 C string.
///
/// # Safety
/// `p` is NULL or points to a NUL-terminated string that stays valid and unmodified for `'a`.
unsafe fn c_str<'a>(p: *const c_char, what: &str) -> Result<Option<&'a str>, Failure> {
    if p.is_null() {
        return Ok(None);
    }
    // SAFETY: non-NULL, NUL-terminated and valid for `'a` by the caller's contract; `c_char` has
    // alignment 1.
    let s = unsafe { CStr::from_ptr(p) };
    s.to_str().map(Some).map_err(|_| Failure::invalid(format!("{what} is not valid UTF-8")))
}

/// Fails unless `p` is aligned (and non-NULL if `required`).
fn check_ptr<T>(p: *const T, what: &str, required: bool) -> Result<(), Failure> {
    if p.is_null() {
        return if required { Err(Failure::invalid(format!("{what} is NULL"))) } else { Ok(()) };
    }
    if !p.is_aligned() {
        return Err(Failure::invalid(format!("{what} is not aligned for its type")));
    }
    Ok(())
}

/// Writes `v` through `p` unless it is NULL.
///
/// # Safety
/// `p` is NULL or aligned and valid for a write of `T`.
unsafe fn put<T>(p: *mut T, v: T) {
    if !p.is_null() {
        // SAFETY: non-NULL, aligned (checked by `check_ptr`) and writable by the caller's contract.
        unsafe { p.write(v) }
    }
}

/// Per-call deadline of a `deadline_s` argument (≤ 0 or NaN: the default).
fn deadline_from_seconds(deadline_s: f64) -> Result<Duration, Failure> {
    if deadline_s.is_nan() || deadline_s <= 0.0 {
        return Ok(Duration::from_secs_f64(PRFIT_DEFAULT_DEADLINE_S));
    }
    if deadline_s > PRFIT_MAX_DEADLINE_S {
        return Err(Failure::invalid(format!(
            "deadline_s = {deadline_s} exceeds the maximum of {PRFIT_MAX_DEADLINE_S} s"
        )));
    }
    Ok(Duration::from_secs_f64(deadline_s))
}

/// Number of `f64` elements `a × b` if it is a valid slice length (at most `isize::MAX` bytes).
fn elements(a: usize, b: usize, what: &str) -> Result<usize, Failure> {
    a.checked_mul(b)
        .filter(|&n| n <= isize::MAX as usize / size_of::<f64>())
        .ok_or_else(|| Failure::invalid(format!("{what} is too large")))
}

/// Whether `[a, a + a_len)` and `[b, b + b_len)` (in `f64`) share memory.
fn overlaps(a: *const f64, a_len: usize, b: *const f64, b_len: usize) -> bool {
    let (a0, b0) = (a.addr(), b.addr());
    let (a1, b1) = (a0 + a_len * size_of::<f64>(), b0 + b_len * size_of::<f64>());
    a0 < b1 && b0 < a1
}

// ---------------------------------------------------------------------------------------------
// Entry points
// ---------------------------------------------------------------------------------------------

/// Connects to a prfit-server and returns a new handle, or NULL on failure (then
/// `prfit_last_status`/`prfit_last_error` tell why, e.g. `PRFIT_STATUS_NO_SERVER`).
///
/// `service`: service-name prefix (NUL-terminated UTF-8); NULL = environment variable
/// `PRFIT_SERVICE`, else `"prfit"`. `deadline_s`: deadline of every call on this handle in seconds
/// (`<= 0` or NaN: `PRFIT_DEFAULT_DEADLINE_S`, at most `PRFIT_MAX_DEADLINE_S`); connecting waits
/// up to this long for the server to appear. Release the handle with `prfit_client_free`.
///
/// # Safety
/// `service` is NULL or a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn prfit_client_new(service: *const c_char, deadline_s: f64) -> *mut PrfitClient {
    let mut handle = ptr::null_mut();
    guard(|| {
        // The library reports failures through its status codes: iceoryx2's own diagnostics
        // on stderr are limited to errors unless `IOX2_LOG_LEVEL` is set.
        prfit_client::quiet_ipc_logging();
        // SAFETY: `service` is NULL or NUL-terminated by the caller's contract; it is only read
        // during this call.
        let service = unsafe { c_str(service, "service") }?;
        let mut builder = Client::builder().deadline(deadline_from_seconds(deadline_s)?);
        if let Some(s) = service {
            builder = builder.service(s);
        }
        let client = builder.connect()?;
        handle = Box::into_raw(Box::new(PrfitClient {
            client,
            models: BTreeMap::new(),
            submitted: Vec::new(),
            poisoned: false,
        }));
        Ok(())
    });
    handle
}

/// Closes the connection and frees the handle. NULL is ignored. The handle must not be used
/// afterwards.
///
/// # Safety
/// `client` is NULL or a handle from `prfit_client_new` that is not freed yet and not in use by
/// another thread.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn prfit_client_free(client: *mut PrfitClient) {
    if client.is_null() {
        return;
    }
    guard(|| {
        // SAFETY: `client` came from `Box::into_raw` in `prfit_client_new` and is freed exactly
        // once (caller's contract).
        drop(unsafe { Box::from_raw(client) });
        Ok(())
    });
}

/// Loads (compiles, or finds in the server's cache) a model and reports its shape.
///
/// `structure`: e.g. `"6-RUS:G6P4"` or `"null:17"`. `task`: `"hrc"` (also when NULL) or the text
/// of a task TOML file. On success writes the model id (for `prfit_evaluate`) and, for each
/// non-NULL pointer, the parameter count `dim`, the record width (`double`s per particle), and the
/// numbers of objectives and constraints; on failure nothing is written. Model ids are stable
/// across server restarts.
///
/// # Safety
/// `client` is a live handle (or NULL); `structure` and `task` are NULL or NUL-terminated
/// strings; every non-NULL output pointer is valid for one write of its type.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn prfit_load_model(
    client: *mut PrfitClient,
    structure: *const c_char,
    task: *const c_char,
    model_id: *mut u64,
    dim: *mut u32,
    record_width: *mut u32,
    n_objectives: *mut u32,
    n_constraints: *mut u32,
) -> c_int {
    let run = |c: &mut PrfitClient| {
        // SAFETY: NULL or NUL-terminated strings, only read during this call.
        let structure =
            unsafe { c_str(structure, "structure") }?.ok_or_else(|| Failure::invalid("structure is NULL"))?;
        // SAFETY: as above.
        let task = unsafe { c_str(task, "task") }?.unwrap_or("hrc");
        check_ptr(model_id, "model_id", true)?;
        check_ptr(dim, "dim", false)?;
        check_ptr(record_width, "record_width", false)?;
        check_ptr(n_objectives, "n_objectives", false)?;
        check_ptr(n_constraints, "n_constraints", false)?;

        let model = c.client.load_model(structure, task, Default::default())?;
        let loaded = LoadedModel::new(&model)?;
        // An id names one model (docs/model.md §9.3): a reload keeps the first entry, whose
        // strings callers may still hold.
        let loaded = c.models.entry(model.model_id).or_insert(loaded);
        // SAFETY: each pointer is NULL (skipped) or aligned (checked above) and writable by
        // the caller's contract; `model_id` is non-NULL (checked above).
        unsafe {
            put(model_id, model.model_id);
            put(dim, loaded.dim);
            put(record_width, loaded.width);
            put(n_objectives, loaded.n_objectives);
            put(n_constraints, loaded.n_constraints);
        }
        Ok(())
    };
    // SAFETY: `client` is NULL or a live, exclusively used handle (caller's contract).
    unsafe { with_client(client, run) }
}

/// Evaluates `n` particles of `d` normalized parameters and writes one record per particle.
///
/// `x`: `n * d` doubles, row-major (particle `i`, parameter `j` at `x[i * d + j]`), parameter order
/// of the model layout. `out`: room for `out_len` doubles, at least `n * record_width`; record `i`
/// is written to `out[i * record_width ...]`, nothing beyond. `x` and `out` must not overlap.
/// Invalid particles (e.g. non-finite parameters) are not errors: their record says so
/// (`stage_code`). Blocks until the records arrive or the handle's deadline passes.
///
/// # Safety
/// `client` is a live handle (or NULL); `x` is valid for reading `n * d` doubles and `out` for
/// writing `out_len` doubles (both may be NULL, which is reported as an invalid argument).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn prfit_evaluate(
    client: *mut PrfitClient,
    model_id: u64,
    x: *const f64,
    n: u32,
    d: u32,
    out: *mut f64,
    out_len: usize,
) -> c_int {
    let run = |c: &mut PrfitClient| {
        if n == 0 || d == 0 {
            return Err(Failure::invalid(format!("empty batch (n = {n}, d = {d})")));
        }
        check_ptr(x, "x", true)?;
        check_ptr(out, "out", true)?;
        let n = n as usize;
        let x_len = elements(n, d as usize, "n * d")?;
        let out_used = match c.models.get(&model_id).map(|m| m.width as usize) {
            Some(width) => {
                let need = elements(n, width, "n * record_width")?;
                if out_len < need {
                    return Err(Failure::new(
                        PrfitStatus::BufferTooSmall,
                        format!("out has {out_len} doubles, {n} records of width {width} need {need}"),
                    ));
                }
                need
            }
            // A model this handle did not load: the client checks the size on arrival.
            None => elements(out_len, 1, "out_len")?,
        };
        if overlaps(x, x_len, out, out_used) {
            return Err(Failure::invalid("x and out overlap"));
        }
        // SAFETY: `x` is non-NULL and aligned (checked), readable for `n * d` doubles by the
        // caller's contract, and `x_len` bytes fit in `isize`. It does not overlap `out`
        // (checked), so no `&mut` aliases it.
        let xs = unsafe { std::slice::from_raw_parts(x, x_len) };
        // SAFETY: `out` is non-NULL and aligned (checked), writable for `out_len ≥ out_used`
        // doubles by the caller's contract, and disjoint from `xs` (checked).
        let outs = unsafe { std::slice::from_raw_parts_mut(out, out_used) };
        c.client.evaluate_into(model_id, xs, n, outs)?;
        Ok(())
    };
    // SAFETY: `client` is NULL or a live, exclusively used handle (caller's contract).
    unsafe { with_client(client, run) }
}

/// Most batches in flight per handle (`prfit_submit`), the QoS of schema/README.md §1.
pub const PRFIT_MAX_IN_FLIGHT: u32 = 2;
const _: () = assert!(PRFIT_MAX_IN_FLIGHT as usize == MAX_IN_FLIGHT);

/// Sends `n` particles of `d` parameters (`x` as in `prfit_evaluate`, copied before the call
/// returns) of a model this handle loaded and returns at once; `*ticket` identifies the batch
/// for `prfit_poll`. At most `PRFIT_MAX_IN_FLIGHT` batches of one handle are in flight at a
/// time (another is `PRFIT_STATUS_INVALID_ARGUMENT`); while the server evaluates one, the caller
/// prepares and sends the next. Each batch has the handle's deadline from submission, and its
/// records are matched to it, never mixed. On failure `*ticket` is not written.
///
/// # Safety
/// `client` is a live handle (or NULL); `x` is valid for reading `n * d` doubles; `ticket` is
/// valid for one write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn prfit_submit(
    client: *mut PrfitClient,
    model_id: u64,
    x: *const f64,
    n: u32,
    d: u32,
    ticket: *mut u64,
) -> c_int {
    let run = |c: &mut PrfitClient| {
        if n == 0 || d == 0 {
            return Err(Failure::invalid(format!("empty batch (n = {n}, d = {d})")));
        }
        check_ptr(x, "x", true)?;
        check_ptr(ticket, "ticket", true)?;
        let records_len = elements(n as usize, c.model(model_id)?.width as usize, "n * record_width")?;
        let x_len = elements(n as usize, d as usize, "n * d")?;
        // SAFETY: `x` is non-NULL and aligned (checked), readable for `n * d` doubles by the
        // caller's contract, and `x_len` bytes fit in `isize`; it is only read during this call.
        let xs = unsafe { std::slice::from_raw_parts(x, x_len) };
        let pending = c.client.submit(model_id, xs, n as usize)?;
        // SAFETY: non-NULL, aligned (checked) and writable by the caller's contract.
        unsafe { ticket.write(pending.batch_id()) };
        c.submitted.push(Submitted { pending, records_len });
        Ok(())
    };
    // SAFETY: `client` is NULL or a live, exclusively used handle (caller's contract).
    unsafe { with_client(client, run) }
}

/// Collects the records of a batch of `prfit_submit`, waiting up to `timeout_s` seconds (0: do
/// not wait; `<= 0` and NaN count as 0; at most `PRFIT_MAX_DEADLINE_S`). If they arrived,
/// writes `n * record_width` doubles to `out` (room for `out_len`, as in `prfit_evaluate`),
/// sets `*ready = 1` and the ticket is used up; if not yet, sets `*ready = 0` and the batch stays
/// in flight (poll again). Past the batch's deadline it is `PRFIT_STATUS_TIMEOUT`, and a batch the
/// server cancelled is `PRFIT_STATUS_CANCELLED` (its records are not returned). A failure of the
/// batch itself (timeout, cancelled, a server status) uses the ticket up; argument errors
/// (`PRFIT_STATUS_INVALID_ARGUMENT` for NULL pointers or a ticket not in flight,
/// `PRFIT_STATUS_BUFFER_TOO_SMALL`) leave it in flight.
///
/// # Safety
/// `client` is a live handle (or NULL); `out` is valid for writing `out_len` doubles; `ready` is
/// valid for one write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn prfit_poll(
    client: *mut PrfitClient,
    ticket: u64,
    timeout_s: f64,
    out: *mut f64,
    out_len: usize,
    ready: *mut c_int,
) -> c_int {
    let run = |c: &mut PrfitClient| {
        check_ptr(out, "out", true)?;
        check_ptr(ready, "ready", true)?;
        let timeout = if timeout_s.is_nan() || timeout_s <= 0.0 {
            Duration::ZERO
        } else if timeout_s > PRFIT_MAX_DEADLINE_S {
            return Err(Failure::invalid(format!(
                "timeout_s = {timeout_s} exceeds {PRFIT_MAX_DEADLINE_S} s"
            )));
        } else {
            Duration::from_secs_f64(timeout_s)
        };
        let i =
            c.submitted.iter().position(|s| s.pending.batch_id() == ticket).ok_or_else(|| {
                Failure::invalid(format!("ticket {ticket} is not in flight on this handle"))
            })?;
        let need = c.submitted[i].records_len;
        if out_len < need {
            return Err(Failure::new(
                PrfitStatus::BufferTooSmall,
                format!("out has {out_len} doubles, the records of the batch need {need}"),
            ));
        }
        let got = c.client.poll_for(&c.submitted[i].pending, timeout);
        let result = match got {
            Ok(None) => {
                // SAFETY: non-NULL, aligned (checked) and writable by the caller's contract.
                unsafe { ready.write(0) };
                return Ok(());
            }
            Ok(Some(result)) => {
                c.submitted.swap_remove(i);
                result
            }
            Err(e) => {
                c.submitted.swap_remove(i);
                return Err(e.into());
            }
        };
        if result.records.len() > need {
            return Err(Failure::new(PrfitStatus::ProtocolError, "more records than requested"));
        }
        // SAFETY: `out` is non-NULL, aligned (checked) and writable for `out_len >= need >=
        // records.len()` doubles by the caller's contract; the source is a Rust allocation.
        unsafe {
            ptr::copy_nonoverlapping(result.records.as_ptr(), out, result.records.len());
            ready.write(1);
        }
        Ok(())
    };
    // SAFETY: `client` is NULL or a live, exclusively used handle (caller's contract).
    unsafe { with_client(client, run) }
}

/// Reports the shape of a model loaded through this handle: for each non-NULL pointer the
/// parameter count `dim`, the record width (`double`s per particle) and the numbers of objectives
/// and constraints, as `prfit_load_model` did. `PRFIT_STATUS_UNKNOWN_MODEL` if this handle did not
/// load `model_id`; on failure nothing is written.
///
/// # Safety
/// `client` is a live handle (or NULL); every non-NULL output pointer is valid for one write of
/// its type.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn prfit_model_shape(
    client: *mut PrfitClient,
    model_id: u64,
    dim: *mut u32,
    record_width: *mut u32,
    n_objectives: *mut u32,
    n_constraints: *mut u32,
) -> c_int {
    let run = |c: &mut PrfitClient| {
        check_ptr(dim, "dim", false)?;
        check_ptr(record_width, "record_width", false)?;
        check_ptr(n_objectives, "n_objectives", false)?;
        check_ptr(n_constraints, "n_constraints", false)?;
        let m = c.model(model_id)?;
        // SAFETY: each pointer is NULL (skipped) or aligned (checked above) and writable by the
        // caller's contract.
        unsafe {
            put(dim, m.dim);
            put(record_width, m.width);
            put(n_objectives, m.n_objectives);
            put(n_constraints, m.n_constraints);
        }
        Ok(())
    };
    // SAFETY: `client` is NULL or a live, exclusively used handle (caller's contract).
    unsafe { with_client(client, run) }
}

/// Copies the bounds of the normalized parameters of a model loaded through this handle
/// (docs/model.md §1.7, `prfit layout`): `lower[j] <= x[j] <= upper[j]` for `j < dim`, parameter
/// order of `prfit_evaluate`. Particles outside the bounds by more than `1e-9·(upper − lower)` are
/// evaluated as stage `invalid_input`. `len` is the room of each buffer in doubles, at least
/// `dim`; exactly `dim` entries are written. Either buffer may be NULL (not written), not both.
/// `PRFIT_STATUS_BUFFER_TOO_SMALL` if `len < dim`, `PRFIT_STATUS_UNKNOWN_MODEL` if this handle did
/// not load `model_id`; on failure nothing is written.
///
/// # Safety
/// `client` is a live handle (or NULL); `lower` and `upper` are NULL or valid for writing `len`
/// doubles, and do not overlap.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn prfit_model_bounds(
    client: *mut PrfitClient,
    model_id: u64,
    lower: *mut f64,
    upper: *mut f64,
    len: usize,
) -> c_int {
    let run = |c: &mut PrfitClient| {
        check_ptr(lower, "lower", false)?;
        check_ptr(upper, "upper", false)?;
        if lower.is_null() && upper.is_null() {
            return Err(Failure::invalid("lower and upper are NULL"));
        }
        let m = c.model(model_id)?;
        let dim = m.lower.len();
        if len < dim {
            return Err(Failure::new(
                PrfitStatus::BufferTooSmall,
                format!("bounds buffers have {len} doubles, the model has dimension {dim}"),
            ));
        }
        if !lower.is_null() && !upper.is_null() && overlaps(lower, dim, upper, dim) {
            return Err(Failure::invalid("lower and upper overlap"));
        }
        for (dst, src) in [(lower, &m.lower), (upper, &m.upper)] {
            if !dst.is_null() {
                // SAFETY: `dst` is non-NULL, aligned (checked) and writable for `len >= dim`
                // doubles by the caller's contract; the source is owned by the handle, so the
                // ranges cannot overlap, and the two destinations are disjoint (checked).
                unsafe { ptr::copy_nonoverlapping(src.as_ptr(), dst, dim) };
            }
        }
        Ok(())
    };
    // SAFETY: `client` is NULL or a live, exclusively used handle (caller's contract).
    unsafe { with_client(client, run) }
}

/// Stores in `*name` a text of the layout of a model loaded through this handle: `kind` is a
/// `prfit_name` (`PRFIT_NAME_PARAMETER`, `PRFIT_NAME_PARAMETER_UNIT`, `PRFIT_NAME_OBJECTIVE`,
/// `PRFIT_NAME_OBJECTIVE_UNIT`, `PRFIT_NAME_CONSTRAINT`, `PRFIT_NAME_CONSTRAINT_UNIT`) and `index`
/// counts up to `dim`, `n_objectives` or `n_constraints` (`prfit_model_shape`), in record order.
///
/// The string is NUL-terminated UTF-8 owned by the handle: it stays valid and unchanged until
/// `prfit_client_free` (loading the same model again keeps it); do not free or modify it, copy
/// it to keep it longer. `PRFIT_STATUS_INVALID_ARGUMENT` for an unknown `kind` or an `index` out of
/// range, `PRFIT_STATUS_UNKNOWN_MODEL` if this handle did not load `model_id`; on failure `*name`
/// is not written.
///
/// # Safety
/// `client` is a live handle (or NULL); `name` is valid for one write of a pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn prfit_model_name(
    client: *mut PrfitClient,
    model_id: u64,
    kind: c_int,
    index: u32,
    name: *mut *const c_char,
) -> c_int {
    let run = |c: &mut PrfitClient| {
        check_ptr(name, "name", true)?;
        let kind = PrfitName::from_code(kind)
            .ok_or_else(|| Failure::invalid(format!("unknown name kind {kind}")))?;
        let texts = &c.model(model_id)?.names[kind as usize];
        let text = texts.get(index as usize).ok_or_else(|| {
            Failure::invalid(format!("{kind:?} index {index} out of range (the model has {})", texts.len()))
        })?;
        // SAFETY: `name` is non-NULL, aligned (checked above) and writable by the caller's
        // contract; the string lives in the handle's model table, whose entries are never
        // replaced or removed before the handle is freed.
        unsafe { name.write(text.as_ptr()) };
        Ok(())
    };
    // SAFETY: `client` is NULL or a live, exclusively used handle (caller's contract).
    unsafe { with_client(client, run) }
}

/// Copies the message of the last failed call on this thread into `buf` and returns its full
/// length in bytes (excluding the terminating NUL; 0 if no call failed yet).
///
/// At most `len - 1` bytes are copied (cut at a UTF-8 character boundary) and a NUL is always
/// appended when `len > 0`. With `buf == NULL` or `len == 0` nothing is written, which queries the
/// size: allocate the return value + 1 bytes for the whole message.
///
/// # Safety
/// `buf` is NULL or valid for writing `len` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn prfit_last_error(buf: *mut c_char, len: usize) -> usize {
    catch_unwind(AssertUnwindSafe(|| {
        LAST_ERROR
            .try_with(|slot| {
                let Ok(slot) = slot.try_borrow() else { return 0 };
                let msg = slot.1.as_str();
                if !buf.is_null() && len > 0 {
                    let mut n = msg.len().min(len - 1);
                    while !msg.is_char_boundary(n) {
                        n -= 1;
                    }
                    // SAFETY: `buf` is writable for `len > n` bytes by the caller's contract; the
                    // source is a live `String` that cannot overlap caller memory; `c_char` and `u8`
                    // have the same size and alignment 1.
                    unsafe {
                        ptr::copy_nonoverlapping(msg.as_ptr(), buf.cast::<u8>(), n);
                        buf.add(n).write(0);
                    }
                }
                msg.len()
            })
            .unwrap_or(0)
    }))
    .unwrap_or(0)
}

/// Status of the last failed call on this thread (`PRFIT_STATUS_OK` if none failed yet); useful
/// after `prfit_client_new` returned NULL.
#[unsafe(no_mangle)]
pub extern "C" fn prfit_last_status() -> c_int {
    LAST_ERROR
        .try_with(|slot| slot.try_borrow().map_or(PrfitStatus::Panic, |s| s.0))
        .unwrap_or(PrfitStatus::Panic)
        .code()
}

/// Static NUL-terminated snake_case name of a status code (`"ok"`, `"dimension_mismatch"`,
/// `"timeout"`, ...), `"unknown"` for codes not in `prfit_status`. Never NULL; do not free.
#[unsafe(no_mangle)]
pub extern "C" fn prfit_status_name(status: c_int) -> *const c_char {
    PrfitStatus::from_code(status).map_or(c"unknown", PrfitStatus::name).as_ptr()
}

/// Static NUL-terminated name of a stage code (record entry `PRFIT_RECORD_STAGE_CODE`, docs/model.md
/// §5.2: 0 `"valid"`, ..., 45 `"invalid_input"`, 46 `"numeric_error"`), NULL for unknown codes.
/// Do not free.
#[unsafe(no_mangle)]
pub extern "C" fn prfit_stage_name(code: u32) -> *const c_char {
    static NAMES: OnceLock<Option<Box<[CString]>>> = OnceLock::new();
    catch_unwind(|| {
        let names = NAMES.get_or_init(|| {
            prfit_schema::STAGE_NAMES.iter().map(|n| CString::new(*n).ok()).collect::<Option<Box<[_]>>>()
        });
        names.as_ref().and_then(|n| n.get(code as usize)).map_or(ptr::null(), |s| s.as_ptr())
    })
    .unwrap_or(ptr::null())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn last_error() -> String {
        // SAFETY: querying the length only (NULL buffer).
        let len = unsafe { prfit_last_error(ptr::null_mut(), 0) };
        let mut buf = vec![0 as c_char; len + 1];
        // SAFETY: `buf` is writable for `buf.len()` bytes.
        let n = unsafe { prfit_last_error(buf.as_mut_ptr(), buf.len()) };
        assert_eq!(n, len);
        // SAFETY: `prfit_last_error` NUL-terminated the buffer.
        unsafe { CStr::from_ptr(buf.as_ptr()) }.to_str().unwrap().to_owned()
    }

    fn static_str(p: *const c_char) -> &'static str {
        assert!(!p.is_null());
        // SAFETY: the library returns static NUL-terminated strings.
        unsafe { CStr::from_ptr(p) }.to_str().unwrap()
    }

    #[test]
    fn wire_statuses_are_mirrored_by_code_and_name() {
        for s in BatchStatus::ALL {
            let p = PrfitStatus::from_batch(s);
            assert_eq!(p.code(), s.code());
            assert_eq!(p.name().to_str().unwrap(), s.name());
            assert_eq!(PrfitStatus::from_code(s.code()), Some(p));
        }
        for p in PrfitStatus::ALL {
            assert_eq!(PrfitStatus::from_code(p.code()), Some(p));
            assert_eq!(static_str(prfit_status_name(p.code())), p.name().to_str().unwrap());
            if !matches!(p, PrfitStatus::Ok) && BatchStatus::from_code(p.code()).is_err() {
                assert!(p.code() <= -100, "client-side {p:?} collides with the wire range");
            }
        }
        assert_eq!(static_str(prfit_status_name(-14)), "unknown");
        assert_eq!(static_str(prfit_status_name(1)), "unknown");
    }

    #[test]
    fn stage_names_follow_the_schema() {
        assert_eq!(static_str(prfit_stage_name(PRFIT_STAGE_VALID)), "valid");
        assert_eq!(static_str(prfit_stage_name(PRFIT_STAGE_INVALID_INPUT)), "invalid_input");
        assert_eq!(static_str(prfit_stage_name(46)), "numeric_error");
        assert!(prfit_stage_name(47).is_null());
        assert!(prfit_stage_name(u32::MAX).is_null());
        // Static: the same pointer every call.
        assert_eq!(prfit_stage_name(3), prfit_stage_name(3));
    }

    #[test]
    fn null_pointers_are_invalid_arguments() {
        let invalid = PrfitStatus::InvalidArgument.code();
        let mut id = 0u64;
        let mut x = [0.0; 4];
        let mut out = [0.0; 16];
        // SAFETY: all pointers are NULL or point to live locals of sufficient size.
        unsafe {
            let s = prfit_load_model(
                ptr::null_mut(),
                c"null:2".as_ptr(),
                ptr::null(),
                &mut id,
                ptr::null_mut(),
                ptr::null_mut(),
                ptr::null_mut(),
                ptr::null_mut(),
            );
            assert_eq!(s, invalid);
            assert_eq!(prfit_last_status(), invalid);
            assert_eq!(last_error(), "client is NULL");
            let s = prfit_evaluate(ptr::null_mut(), 1, x.as_ptr(), 2, 2, out.as_mut_ptr(), 16);
            assert_eq!(s, invalid);
            prfit_client_free(ptr::null_mut());
            // Misaligned pointers are caught before any access (the client is checked first, so
            // exercise the helper directly).
            let misaligned = x.as_mut_ptr().cast::<u8>().add(1).cast::<f64>();
            assert!(check_ptr(misaligned.cast_const(), "x", true).is_err());
            assert!(check_ptr(ptr::null::<f64>(), "x", false).is_ok());
            assert!(check_ptr(ptr::null::<f64>(), "x", true).is_err());
        }
        assert_eq!(id, 0, "nothing is written on failure");
    }

    #[test]
    fn last_error_truncates_at_character_boundaries_and_terminates() {
        assert_eq!(fail(Failure::invalid("äbc")), PrfitStatus::InvalidArgument.code());
        assert_eq!(last_error(), "äbc");
        let mut buf = [0x55 as c_char; 3];
        // SAFETY: `buf` is writable for 3 bytes.
        let n = unsafe { prfit_last_error(buf.as_mut_ptr(), 2) };
        assert_eq!(n, 4, "full length in bytes ('ä' is 2 bytes)");
        // Room for 1 byte: 'ä' does not fit, so the message is cut to "" and terminated.
        assert_eq!(buf[0], 0);
        assert_eq!(buf[2], 0x55, "nothing written beyond len");
        // SAFETY: as above.
        let _ = unsafe { prfit_last_error(buf.as_mut_ptr(), 3) };
        // SAFETY: NUL-terminated by the call.
        assert_eq!(unsafe { CStr::from_ptr(buf.as_ptr()) }.to_str().unwrap(), "ä");
        // Embedded NUL bytes cannot truncate the C string unexpectedly.
        fail(Failure::invalid("a\0b"));
        assert_eq!(last_error(), "a\u{fffd}b");
    }

    #[test]
    fn last_error_is_per_thread() {
        fail(Failure::new(PrfitStatus::Timeout, "main thread"));
        let other = std::thread::spawn(|| (prfit_last_status(), last_error())).join().unwrap();
        assert_eq!(other, (PrfitStatus::Ok.code(), String::new()));
        assert_eq!(prfit_last_status(), PrfitStatus::Timeout.code());
        assert_eq!(last_error(), "main thread");
    }

    #[test]
    fn panics_become_status_codes() {
        let s = guard(|| panic!("boom"));
        assert_eq!(s, PrfitStatus::Panic.code());
        assert_eq!(last_error(), "internal error (panic): boom");
        assert_eq!(guard(|| Ok(())), PrfitStatus::Ok.code());
        assert_eq!(last_error(), "internal error (panic): boom", "success leaves the error unchanged");
    }

    #[test]
    fn client_errors_map_to_statuses() {
        use prfit_schema::control::ErrorBody;
        let cases = [
            (ClientError::NoServer, PrfitStatus::NoServer),
            (ClientError::ServerGone, PrfitStatus::ServerGone),
            (ClientError::Timeout(Duration::from_secs(1)), PrfitStatus::Timeout),
            (ClientError::Batch(BatchStatus::DimensionMismatch), PrfitStatus::DimensionMismatch),
            (ClientError::UnknownStatus(-77), PrfitStatus::ProtocolError),
            (ClientError::Command(ErrorBody::new(BatchStatus::ModelError, "x")), PrfitStatus::ModelError),
            (
                ClientError::Command(ErrorBody { code: -99, status: "?".into(), message: "?".into() }),
                PrfitStatus::ProtocolError,
            ),
            (ClientError::InvalidServiceName(String::new()), PrfitStatus::InvalidArgument),
        ];
        for (e, want) in cases {
            let msg = e.to_string();
            assert_eq!(Failure::from(e), Failure::new(want, msg));
        }
    }

    #[test]
    fn deadlines_default_and_are_bounded() {
        let default = Duration::from_secs_f64(PRFIT_DEFAULT_DEADLINE_S);
        assert_eq!(deadline_from_seconds(0.0).unwrap(), default);
        assert_eq!(deadline_from_seconds(-3.0).unwrap(), default);
        assert_eq!(deadline_from_seconds(f64::NAN).unwrap(), default);
        assert_eq!(deadline_from_seconds(2.5).unwrap(), Duration::from_millis(2500));
        assert!(deadline_from_seconds(f64::INFINITY).is_err());
        assert!(deadline_from_seconds(PRFIT_MAX_DEADLINE_S * 2.0).is_err());
    }

    #[test]
    fn size_and_overlap_checks() {
        assert!(elements(usize::MAX, 2, "n").is_err());
        assert!(elements(isize::MAX as usize / 8 + 1, 1, "n").is_err());
        assert_eq!(elements(3, 4, "n").unwrap(), 12);
        let buf = [0.0f64; 8];
        let p = buf.as_ptr();
        // SAFETY: offsets within `buf`.
        let (p2, p4) = unsafe { (p.add(2), p.add(4)) };
        assert!(overlaps(p, 4, p2, 4));
        assert!(!overlaps(p, 4, p4, 4), "adjacent ranges do not overlap");
        assert!(!overlaps(p, 2, p4, 4));
    }

    #[test]
    fn connecting_to_an_absent_service_returns_null_with_no_server() {
        let service = CString::new(format!("prfit-c-unit-absent-{}", std::process::id())).unwrap();
        let t = std::time::Instant::now();
        // SAFETY: `service` is NUL-terminated.
        let c = unsafe { prfit_client_new(service.as_ptr(), 0.1) };
        assert!(c.is_null());
        assert!(t.elapsed() < Duration::from_secs(5));
        assert_eq!(prfit_last_status(), PrfitStatus::NoServer.code());
        assert!(last_error().contains("no prfit-server"), "{}", last_error());
        // An invalid deadline is rejected before connecting.
        // SAFETY: as above.
        let c = unsafe { prfit_client_new(service.as_ptr(), f64::INFINITY) };
        assert!(c.is_null());
        assert_eq!(prfit_last_status(), PrfitStatus::InvalidArgument.code());
        // Non-UTF-8 service names are invalid arguments.
        let bad = [0xffu8 as c_char, 0];
        // SAFETY: `bad` is NUL-terminated.
        let c = unsafe { prfit_client_new(bad.as_ptr(), 0.1) };
        assert!(c.is_null());
        assert_eq!(prfit_last_status(), PrfitStatus::InvalidArgument.code());
    }
}
