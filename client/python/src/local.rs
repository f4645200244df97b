//! In-process evaluation for `prfit.LocalEvaluator` (docs/interfaces.md §6): the model
//! `load_model` would serve ([`CoreFactory::compile`]), evaluated by the Rust client's
//! [`InProcess`] evaluator on a rayon pool inside the Python process. Records equal the server's
//! bit for bit (except `eval_us`, a time; docs/model.md §5.6); every call releases the GIL.

use std::sync::{Mutex, PoisonError};
use std::time::Instant;

use numpy::{PyReadonlyArray2, PyReadwriteArray2, PyUntypedArrayMethods};
use prfit_client::{BatchEvaluator, EvaluatorError, InProcess};
use prfit_schema::BatchStatus;
use prfit_schema::control::LoadModel;
use prfit_server::{CoreFactory, CoreModel, FactoryContext, LoadError, ServedModel, ServerConfig};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use serde_json::Value;

use crate::{InvalidInput, ModelError, json_object, to_json_text};

/// A model compiled in this process with its evaluation pool (Python:
/// `prfit._native.NativeLocal`; use `prfit.LocalEvaluator`).
#[pyclass(module = "prfit._native", frozen)]
pub struct NativeLocal {
    model: CoreModel,
    /// `evaluate` needs `&mut`; calls from several Python threads take turns.
    evaluator: Mutex<InProcess>,
    threads: usize,
}

/// A load error as the server reports it: `ModelError` with the `model_error` status.
fn model_error(e: LoadError) -> PyErr {
    let s = BatchStatus::ModelError;
    ModelError::new_err((e.to_string(), Some(s.code()), Some(s.name())))
}

/// An evaluator error (buffers that do not fit the model, worker threads) as `InvalidInput`.
fn evaluator_error(e: EvaluatorError) -> PyErr {
    InvalidInput::new_err((e.to_string(), None::<i32>, None::<&str>))
}

#[pymethods]
impl NativeLocal {
    /// Compiles `structure` on `task` (`"hrc"` or a task file's text) with the model `options`
    /// (JSON object text; fitness models take none) for `threads` evaluation threads (`None`: the
    /// global rayon pool, all cores; 0: a private pool of all cores; n: a private pool of n).
    /// Raises `ModelError` for an unknown structure or a bad task, as `load_model` does.
    #[new]
    #[pyo3(signature = (structure, task="hrc", options="{}", threads=None))]
    fn new(
        py: Python<'_>,
        structure: &str,
        task: &str,
        options: &str,
        threads: Option<usize>,
    ) -> PyResult<Self> {
        let request = LoadModel {
            structure: structure.to_owned(),
            task: task.to_owned(),
            options: json_object("options", options)?,
        };
        py.detach(move || {
            let evaluator = match threads {
                None => InProcess::new(),
                Some(n) => InProcess::with_threads(n).map_err(evaluator_error)?,
            };
            let threads = evaluator.threads();
            let ctx = FactoryContext {
                threads,
                max_model_bytes: ServerConfig::default().memory_budget().max_bytes(),
            };
            let model = CoreFactory::compile(&request, &ctx).map_err(model_error)?;
            Ok(Self { model, evaluator: Mutex::new(evaluator), threads })
        })
    }

    /// Evaluation threads.
    #[getter]
    fn threads(&self) -> usize {
        self.threads
    }

    /// The `load_model` reply of the model: `(model_id, description, dim, record_json,
    /// layout_json)`, as `NativeClient.load_model` returns it.
    fn info(&self) -> (u64, String, usize, String, String) {
        let m = &self.model;
        let record = serde_json::to_value(m.record_info()).unwrap_or(Value::Null);
        (
            m.model().id(),
            m.description().to_owned(),
            m.dimension(),
            to_json_text(&record),
            to_json_text(m.layout_json()),
        )
    }

    /// Evaluates the particles `x` (`n × d`, C-contiguous aligned `float64`, read in place) into
    /// `out` (`n × record_width`, C-contiguous writable `float64`) with the GIL released; returns
    /// the wall time of the evaluation, ns. Non-finite rows give stage `invalid_input`.
    fn evaluate_into<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f64>,
        mut out: PyReadwriteArray2<'py, f64>,
    ) -> PyResult<u64> {
        if !x.is_c_contiguous() || !out.is_c_contiguous() {
            return Err(PyValueError::new_err("X and out must be C-contiguous (row-major) float64 arrays"));
        }
        let xs = x.as_slice().map_err(|_| PyValueError::new_err("X must be an aligned float64 array"))?;
        let os =
            out.as_slice_mut().map_err(|_| PyValueError::new_err("out must be an aligned float64 array"))?;
        let model = self.model.model();
        py.detach(|| {
            let mut evaluator = self.evaluator.lock().unwrap_or_else(PoisonError::into_inner);
            let start = Instant::now();
            evaluator.evaluate(model, xs, os).map_err(evaluator_error)?;
            Ok(u64::try_from(start.elapsed().as_nanos()).unwrap_or(u64::MAX))
        })
    }

    fn __repr__(&self) -> String {
        format!(
            "NativeLocal({:?}, threads={})",
            self.model.description().split('\n').next().unwrap_or(""),
            self.threads
        )
    }
}
