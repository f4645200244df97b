//! Python extension module `prfit._native` of the wheel `prfit` (docs/model.md §9.5, docs/interfaces.md §4).
//!
//! A thin layer over the Rust client [`prfit_client::Client`]: the Python package (`prfit`,
//! `client/python/python/prfit/`) wraps [`NativeClient`] into `prfit.Client`, `Model` and
//! `Result`. Design points:
//!
//! * **One copy of the parameters.** [`NativeClient::evaluate_into`] takes a C-contiguous,
//!   aligned `float64` array and hands its memory as `&[f64]` to the Rust client, which copies it
//!   once into the loaned shared-memory request. The records are copied once from the response
//!   into the caller's `float64` output array. Conversions of other inputs happen in Python.
//! * **GIL released** ([`Python::detach`]) for every call that talks to the server, including
//!   the wait for the client mutex, so other Python threads keep running.
//! * **Thread safety.** The Rust client is `Send` and needs `&mut`; it lives in a [`Mutex`], so a
//!   `NativeClient` may be shared by threads (calls are serialized). For parallel requests use
//!   one client per thread.
//! * **Errors** become the exception classes of `prfit._errors` (see [`to_py_err`]).
//!
//! Besides the client: [`local::NativeLocal`], in-process evaluation for `prfit.LocalEvaluator`,
//! and [`entry`], the `prfit` and `prfit-server` commands of the wheel (docs/interfaces.md §6).

mod entry;
mod local;

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Mutex, PoisonError};
use std::time::Duration;

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray2, PyReadwriteArray2, PyUntypedArrayMethods};
use prfit_client::{Client, ClientError, Pending};
use prfit_schema::BatchStatus;
use prfit_schema::control::{RecordInfo, record_json};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use serde_json::{Map, Value};

pyo3::import_exception!(prfit._errors, DeadlineExceeded);
pyo3::import_exception!(prfit._errors, ServerUnavailable);
pyo3::import_exception!(prfit._errors, InvalidInput);
pyo3::import_exception!(prfit._errors, ServerError);
pyo3::import_exception!(prfit._errors, ModelError);
pyo3::import_exception!(prfit._errors, ProtocolError);
pyo3::import_exception!(prfit._errors, IpcError);

/// Arguments of every `prfit._errors` exception: `(message, code, status)`; `code`/`status` are
/// the wire status (schema/README.md §3) where the server reported one.
type ErrArgs = (String, Option<i32>, Option<&'static str>);

/// Maps a client error to the Python exception hierarchy of `prfit._errors`:
///
/// | client error | exception (bases) |
/// |---|---|
/// | `Timeout`, batch `deadline_expired` | `DeadlineExceeded` (`PrfitError`, `TimeoutError`) |
/// | `Cancelled { finished, .. }` | `DeadlineExceeded` with `finished` = leading particles evaluated |
/// | `ServiceNotFound`, `NoServer`, `ServerGone`, batch `shutting_down` | `ServerUnavailable` (`PrfitError`, `ConnectionError`) |
/// | `InvalidArgument`, `InvalidServiceName`, `dimension_mismatch`, `oversized_batch` | `InvalidInput` (`PrfitError`, `ValueError`) |
/// | command `payload_too_large` | `InvalidInput` |
/// | command `model_error` | `ModelError` (`ServerError`) |
/// | other batch or command statuses | `ServerError` (`PrfitError`) |
/// | `Protocol`, `UnknownStatus` | `ProtocolError` (`PrfitError`) |
/// | `Ipc`, `IpcRoot` | `IpcError` (`PrfitError`) |
pub fn to_py_err(e: ClientError) -> PyErr {
    let msg = e.to_string();
    let status = |s: BatchStatus| -> ErrArgs { (msg.clone(), Some(s.code()), Some(s.name())) };
    match &e {
        ClientError::Timeout(_) => DeadlineExceeded::new_err((msg, None::<i32>, None::<&str>)),
        ClientError::Cancelled { finished, .. } => {
            let s = BatchStatus::Cancelled;
            DeadlineExceeded::new_err((msg, Some(s.code()), Some(s.name()), Some(*finished)))
        }
        ClientError::ServiceNotFound { .. } | ClientError::NoServer | ClientError::ServerGone => {
            ServerUnavailable::new_err((msg, None::<i32>, None::<&str>))
        }
        ClientError::InvalidArgument(_) | ClientError::InvalidServiceName(_) => {
            InvalidInput::new_err((msg, None::<i32>, None::<&str>))
        }
        ClientError::Batch(s) => {
            let args = status(*s);
            match s {
                BatchStatus::DeadlineExpired | BatchStatus::Cancelled => DeadlineExceeded::new_err(args),
                BatchStatus::ShuttingDown => ServerUnavailable::new_err(args),
                BatchStatus::DimensionMismatch | BatchStatus::OversizedBatch => InvalidInput::new_err(args),
                _ => ServerError::new_err(args),
            }
        }
        ClientError::Command(body) => {
            let known = BatchStatus::from_code(body.code).ok();
            let args = (msg, Some(body.code), known.map(BatchStatus::name));
            match known {
                Some(BatchStatus::ModelError) => ModelError::new_err(args),
                Some(BatchStatus::DimensionMismatch | BatchStatus::PayloadTooLarge) => {
                    InvalidInput::new_err(args)
                }
                Some(BatchStatus::DeadlineExpired) => DeadlineExceeded::new_err(args),
                Some(BatchStatus::ShuttingDown) => ServerUnavailable::new_err(args),
                _ => ServerError::new_err(args),
            }
        }
        ClientError::UnknownStatus(c) => ProtocolError::new_err((msg, Some(*c), None::<&str>)),
        ClientError::Protocol(_) => ProtocolError::new_err((msg, None::<i32>, None::<&str>)),
        ClientError::Ipc { .. } | ClientError::IpcRoot(_) => {
            IpcError::new_err((msg, None::<i32>, None::<&str>))
        }
    }
}

/// Seconds (Python `float`) as a [`Duration`]; rejects negative, NaN and absurd values.
fn seconds(what: &str, s: f64) -> PyResult<Duration> {
    Duration::try_from_secs_f64(s)
        .map_err(|_| PyValueError::new_err(format!("{what} must be >= 0 s, got {s}")))
}

/// Parses a JSON object passed as text from Python.
fn json_object(what: &str, text: &str) -> PyResult<Map<String, Value>> {
    match serde_json::from_str::<Value>(text) {
        Ok(Value::Object(m)) => Ok(m),
        Ok(_) => Err(PyValueError::new_err(format!("{what} must be a JSON object"))),
        Err(e) => Err(PyValueError::new_err(format!("{what} is not valid JSON: {e}"))),
    }
}

fn to_json_text(v: &Value) -> String {
    // Serializing a `Value` cannot fail (string keys only).
    serde_json::to_string(v).unwrap_or_else(|_| "null".to_owned())
}

/// Connection to one `prfit-server` instance (Python: `prfit._native.NativeClient`; use
/// `prfit.Client`). Every method that talks to the server releases the GIL.
#[pyclass(module = "prfit._native", frozen)]
pub struct NativeClient {
    /// `None` after [`NativeClient::close`].
    inner: Mutex<Option<Client>>,
    service: String,
    /// Mirrors of the client state readable without waiting for a call in progress.
    deadline_bits: AtomicU64,
    closed: AtomicBool,
    /// Set in a child process that inherited this client through `fork()`.
    forked: AtomicBool,
}

impl NativeClient {
    /// Runs `f` on the client; the caller has released the GIL, so waiting for the mutex blocks
    /// only this thread. A poisoned mutex (a panic inside the client) is recovered: the client
    /// holds no invariants across calls that a panic could break.
    fn with<T>(&self, f: impl FnOnce(&mut Client) -> Result<T, ClientError>) -> Result<T, ClientError> {
        if self.forked.load(Ordering::Relaxed) {
            return Err(ClientError::InvalidArgument(
                "this client was inherited through fork(); create a new prfit.Client in the child process"
                    .into(),
            ));
        }
        let mut guard = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        match guard.as_mut() {
            Some(client) => f(client),
            None => Err(ClientError::InvalidArgument("the client is closed".into())),
        }
    }
}

#[pymethods]
impl NativeClient {
    /// Connects to the server on service prefix `service` (`None`: `$PRFIT_SERVICE`, else
    /// `prfit`), waiting up to `connect_timeout` s for it; `deadline` s bounds every call.
    #[new]
    #[pyo3(signature = (service=None, deadline=600.0, connect_timeout=None))]
    fn new(
        py: Python<'_>,
        service: Option<String>,
        deadline: f64,
        connect_timeout: Option<f64>,
    ) -> PyResult<Self> {
        let mut builder = Client::builder().deadline(seconds("deadline", deadline)?);
        if let Some(s) = service {
            builder = builder.service(s);
        }
        if let Some(t) = connect_timeout {
            builder = builder.connect_timeout(seconds("connect_timeout", t)?);
        }
        let client = py.detach(move || builder.connect()).map_err(to_py_err)?;
        Ok(Self {
            service: client.service().to_owned(),
            deadline_bits: AtomicU64::new(client.deadline().as_secs_f64().to_bits()),
            closed: AtomicBool::new(false),
            forked: AtomicBool::new(false),
            inner: Mutex::new(Some(client)),
        })
    }

    /// Service prefix of the server.
    #[getter]
    fn service(&self) -> &str {
        &self.service
    }

    /// Per-call deadline, s.
    #[getter]
    fn deadline(&self) -> f64 {
        f64::from_bits(self.deadline_bits.load(Ordering::Relaxed))
    }

    /// Changes the per-call deadline, s (at least 1 ms); waits for a call in progress.
    #[setter]
    fn set_deadline(&self, py: Python<'_>, deadline: f64) -> PyResult<()> {
        let d = seconds("deadline", deadline)?;
        py.detach(|| {
            self.with(|c| {
                c.set_deadline(d);
                self.deadline_bits.store(c.deadline().as_secs_f64().to_bits(), Ordering::Relaxed);
                Ok(())
            })
        })
        .map_err(to_py_err)
    }

    /// Responses the client discarded because they answered another request (e.g. one of an
    /// earlier client on the same connection slot; schema/README.md §6); waits for a call in
    /// progress. 0 after `close`.
    #[getter]
    fn discarded_responses(&self, py: Python<'_>) -> u64 {
        py.detach(|| self.with(|c| Ok(c.discarded_responses()))).unwrap_or(0)
    }

    /// Whether [`NativeClient::close`] was called.
    #[getter]
    fn closed(&self) -> bool {
        self.closed.load(Ordering::Relaxed)
    }

    /// Drops the connection (ports, node) after a call in progress; later calls raise
    /// `InvalidInput`.
    fn close(&self, py: Python<'_>) {
        self.closed.store(true, Ordering::Relaxed);
        py.detach(|| drop(self.inner.lock().unwrap_or_else(PoisonError::into_inner).take()));
    }

    /// Disowns the connection in a child process after `fork()` (called by `prfit` from an
    /// `os.register_at_fork` hook): the node and ports belong to the parent, so they are leaked,
    /// not dropped (dropping would deregister the parent's ports), and later calls raise.
    fn forget_after_fork(&self) {
        self.forked.store(true, Ordering::Relaxed);
        self.closed.store(true, Ordering::Relaxed);
        // A mutex held by a parent thread that does not exist in the child stays locked: skip it.
        if let Ok(mut guard) = self.inner.try_lock() {
            std::mem::forget(guard.take());
        }
    }

    /// Sends one control command (JSON object text with `"cmd"`) and returns the reply body as
    /// JSON text (schema/README.md §5); a failed command raises.
    fn control(&self, py: Python<'_>, command: &str) -> PyResult<String> {
        let cmd = Value::Object(json_object("command", command)?);
        let reply = py.detach(|| self.with(|c| c.control(&cmd))).map_err(to_py_err)?;
        Ok(to_json_text(&reply))
    }

    /// `load_model` (schema/README.md §5). Returns `(model_id, description, dim, record_json,
    /// layout_json)`; the client remembers the model and reloads it transparently when the server
    /// answers `unknown_model` (restart, eviction).
    fn load_model(
        &self,
        py: Python<'_>,
        structure: &str,
        task: &str,
        options: &str,
    ) -> PyResult<(u64, String, usize, String, String)> {
        let options = json_object("options", options)?;
        let h = py.detach(|| self.with(|c| c.load_model(structure, task, options))).map_err(to_py_err)?;
        let record = serde_json::to_value(&h.record).unwrap_or(Value::Null);
        Ok((h.model_id, h.description, h.dim, to_json_text(&record), to_json_text(&h.layout)))
    }

    /// `unload_model`; returns whether the server had the model loaded.
    fn unload_model(&self, py: Python<'_>, model_id: u64) -> PyResult<bool> {
        py.detach(|| self.with(|c| c.unload_model(model_id))).map_err(to_py_err)
    }

    /// `evaluate_detail` of one particle; returns the docs/interfaces.md §3 object as JSON text.
    fn evaluate_detail(&self, py: Python<'_>, model_id: u64, params: Vec<f64>) -> PyResult<String> {
        let v = py.detach(|| self.with(|c| c.evaluate_detail(model_id, &params))).map_err(to_py_err)?;
        Ok(to_json_text(&v))
    }

    /// Evaluates the particles `x` (`n × d`, C-contiguous aligned `float64`, read in place) into
    /// `out` (`n × record_width`, C-contiguous writable `float64`). Returns `(batch_id,
    /// compute_ns)`. A batch the server cancelled raises `DeadlineExceeded` with `finished` set;
    /// the first `finished` rows of `out` then hold their records. `x` must not be modified by other threads during the call (the GIL is
    /// released while it is copied into shared memory).
    fn evaluate_into<'py>(
        &self,
        py: Python<'py>,
        model_id: u64,
        x: PyReadonlyArray2<'py, f64>,
        mut out: PyReadwriteArray2<'py, f64>,
    ) -> PyResult<(u64, u64)> {
        let [n, d] = [x.shape()[0], x.shape()[1]];
        let [on, width] = [out.shape()[0], out.shape()[1]];
        if n == 0 || d == 0 {
            return Err(PyValueError::new_err(format!(
                "X has shape ({n}, {d}); need at least one row and column"
            )));
        }
        if on != n || width == 0 {
            return Err(PyValueError::new_err(format!(
                "out has shape ({on}, {width}); expected ({n}, record_width)"
            )));
        }
        if !x.is_c_contiguous() || !out.is_c_contiguous() {
            return Err(PyValueError::new_err("X and out must be C-contiguous (row-major) float64 arrays"));
        }
        let xs = x.as_slice().map_err(|_| PyValueError::new_err("X must be an aligned float64 array"))?;
        let os =
            out.as_slice_mut().map_err(|_| PyValueError::new_err("out must be an aligned float64 array"))?;
        let info = py.detach(|| self.with(|c| c.evaluate_into(model_id, xs, n, os))).map_err(to_py_err)?;
        if info.layout.width() != width {
            return Err(ProtocolError::new_err((
                format!("records have width {} but out has {width} columns", info.layout.width()),
                None::<i32>,
                None::<&str>,
            )));
        }
        Ok((info.batch_id, info.compute_ns))
    }

    fn __repr__(&self) -> String {
        let state = if self.closed() { ", closed" } else { "" };
        format!("NativeClient(service={:?}{state})", self.service)
    }
}

/// A collected batch: the records (flat, `n · record_width`), `batch_id` and `compute_ns`.
type Collected<'py> = (Bound<'py, PyArray1<f64>>, u64, u64);

/// A batch in flight (Python `prfit._native.NativePending`, wrapped by `prfit.PendingResult`):
/// the ticket of [`submit`] on the client that sent it (`prfit_client::Client::submit`).
#[pyclass(module = "prfit._native", frozen)]
pub struct NativePending {
    client: Py<NativeClient>,
    /// `None` once the result or an error was taken.
    ticket: Mutex<Option<Pending>>,
    batch_id: u64,
}

#[pymethods]
impl NativePending {
    /// The `batch_id` of the request.
    #[getter]
    fn batch_id(&self) -> u64 {
        self.batch_id
    }

    /// Waits up to `timeout` s (`None`: until the request's deadline) for the records; `None` if
    /// they have not arrived yet (call again), else `(records, batch_id, compute_ns)` with the
    /// records flat (`n · record_width` float64). A result or an error consumes the request. A
    /// batch the server cancelled raises `DeadlineExceeded` (its records are dropped).
    #[pyo3(signature = (timeout=None))]
    fn result<'py>(&self, py: Python<'py>, timeout: Option<f64>) -> PyResult<Option<Collected<'py>>> {
        let timeout = match timeout {
            Some(t) => seconds("timeout", t)?,
            None => Duration::MAX,
        };
        let client = self.client.get();
        let got = py.detach(|| {
            let mut ticket = self.ticket.lock().unwrap_or_else(PoisonError::into_inner);
            let Some(pending) = ticket.as_ref() else {
                return Err(ClientError::InvalidArgument(
                    "the result of this batch was already taken".into(),
                ));
            };
            let got = client.with(|c| c.poll_for(pending, timeout));
            if !matches!(got, Ok(None)) {
                *ticket = None;
            }
            got
        });
        let Some(result) = got.map_err(to_py_err)? else { return Ok(None) };
        Ok(Some((result.records.into_pyarray(py), result.info.batch_id, result.info.compute_ns)))
    }

    /// Whether the result (or an error) was taken.
    fn taken(&self) -> bool {
        self.ticket.lock().unwrap_or_else(PoisonError::into_inner).is_none()
    }
}

/// Sends the particles `x` (`n × d`, C-contiguous aligned `float64`) of model `model_id` through
/// `client` and returns at once with the ticket of the batch (`prfit_client::Client::submit`: at
/// most two in flight per client, results matched to their request).
#[pyfunction]
fn submit(
    py: Python<'_>,
    client: Py<NativeClient>,
    model_id: u64,
    x: PyReadonlyArray2<'_, f64>,
) -> PyResult<NativePending> {
    let [n, d] = [x.shape()[0], x.shape()[1]];
    if n == 0 || d == 0 {
        return Err(PyValueError::new_err(format!(
            "X has shape ({n}, {d}); need at least one row and column"
        )));
    }
    let xs =
        x.as_slice().map_err(|_| PyValueError::new_err("X must be a C-contiguous aligned float64 array"))?;
    let native = client.get();
    let pending = py.detach(|| native.with(|c| c.submit(model_id, xs, n))).map_err(to_py_err)?;
    let batch_id = pending.batch_id();
    Ok(NativePending { client, ticket: Mutex::new(Some(pending)), batch_id })
}

/// Converts records (`n × width`, any layout) into the `prfit eval --json` particle objects
/// (docs/interfaces.md §3; NaN → `null`) given the `record` object of `load_model`; returns a JSON
/// array as text. Shares the converter with the server and the CLI, so the objects are identical.
#[pyfunction]
fn records_json(record: &str, records: PyReadonlyArray2<'_, f64>) -> PyResult<String> {
    let info: RecordInfo = serde_json::from_str(record)
        .map_err(|e| PyValueError::new_err(format!("record is not a load_model record object: {e}")))?;
    let view = records.as_array();
    if view.ncols() != info.width as usize {
        return Err(PyValueError::new_err(format!(
            "records have {} columns, the record layout {}",
            view.ncols(),
            info.width
        )));
    }
    let mut row = vec![0.0; view.ncols()];
    let objects: Vec<Value> = view
        .rows()
        .into_iter()
        .map(|r| {
            row.iter_mut().zip(r.iter()).for_each(|(d, s)| *d = *s);
            record_json(&info, &row)
        })
        .collect();
    Ok(to_json_text(&Value::Array(objects)))
}

/// Stage names by code (docs/model.md §5.2): `STAGE_NAMES[code]`.
fn stage_names(py: Python<'_>) -> PyResult<Bound<'_, PyTuple>> {
    PyTuple::new(py, prfit_schema::STAGE_NAMES)
}

/// The extension module `prfit._native`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // iceoryx2 logs to stderr; keep the library quiet unless `IOX2_LOG_LEVEL` asks otherwise.
    prfit_client::quiet_ipc_logging();
    m.add_class::<NativeClient>()?;
    m.add_class::<NativePending>()?;
    m.add_function(wrap_pyfunction!(submit, m)?)?;
    m.add_class::<local::NativeLocal>()?;
    m.add_function(wrap_pyfunction!(entry::run_cli, m)?)?;
    m.add_function(wrap_pyfunction!(entry::run_server, m)?)?;
    m.add_function(wrap_pyfunction!(entry::synth_structures, m)?)?;
    m.add_function(wrap_pyfunction!(records_json, m)?)?;
    m.add("STAGE_NAMES", stage_names(m.py())?)?;
    m.add("PROTOCOL_VERSION", prfit_schema::PROTOCOL_VERSION)?;
    m.add("ICEORYX2_VERSION", prfit_schema::ICEORYX2_VERSION)?;
    m.add("DEFAULT_SERVICE", prfit_schema::DEFAULT_SERVICE_PREFIX)?;
    m.add("SERVICE_ENV", prfit_schema::SERVICE_ENV)?;
    m.add("DEFAULT_DEADLINE_S", prfit_client::DEFAULT_DEADLINE.as_secs_f64())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
