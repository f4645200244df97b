//! Where a swarm is evaluated: one batch per swarm and iteration (SPEC.md §5.8), either through
//! `prfit-server` over shared memory (the service every third-party optimizer uses, SPEC.md §9)
//! or in-process on the rayon pool. Both give bit-identical records (SPEC.md §5.6).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use prfit_client::{Client, ClientError};
use prfit_core::evaluation::{BatchError, Model, evaluate_batch};

/// Why a batch could not be evaluated.
#[derive(Debug, thiserror::Error)]
pub enum EvaluatorError {
    /// The server refused or failed a request.
    #[error("prfit-server: {0}")]
    Server(#[from] ClientError),
    /// The server binary could not be started.
    #[error("cannot start {path}: {detail}")]
    Spawn {
        /// Server executable.
        path: PathBuf,
        /// What went wrong.
        detail: String,
    },
    /// The server's model differs from the local one (another prfit version).
    #[error("prfit-server: {0}")]
    Mismatch(String),
    /// In-process batch error (buffer sizes).
    #[error("batch: {0}")]
    Batch(#[from] BatchError),
}

/// Evaluates batches of normalized parameter vectors of compiled models.
pub trait Evaluator {
    /// `server` or `in-process` (recorded in the run settings).
    fn kind(&self) -> &'static str;

    /// Evaluates the `x.len() / d` particles `x` (row-major, `d` = [`Model::dimension`]) of
    /// `model` and writes their records (SPEC.md §9.3, [`Model::record`] width each) into `out`.
    fn evaluate(&mut self, model: &Model, x: &[f64], out: &mut Vec<f64>) -> Result<(), EvaluatorError>;
}

/// In-process evaluation on the global rayon pool (work stealing across particles, §10.2).
#[derive(Debug, Default)]
pub struct InProcess;

impl Evaluator for InProcess {
    fn kind(&self) -> &'static str {
        "in-process"
    }

    fn evaluate(&mut self, model: &Model, x: &[f64], out: &mut Vec<f64>) -> Result<(), EvaluatorError> {
        let n = x.len() / model.dimension().max(1);
        out.clear();
        out.resize(n * model.record().width(), f64::NAN);
        evaluate_batch(model, x, out)?;
        Ok(())
    }
}

/// Evaluation through `prfit-server`: attaches to a running server or starts a private one.
#[derive(Debug)]
pub struct ServerEvaluator {
    client: Client,
    /// Local model id → the server's model id (they agree; checked on load).
    loaded: Vec<u64>,
    server: Option<SpawnedServer>,
}

/// Deadline of one swarm batch: a swarm of valid particles on a loaded machine takes seconds.
const BATCH_DEADLINE: Duration = Duration::from_secs(600);
/// How long to look for a running server before starting one.
const ATTACH_TIMEOUT: Duration = Duration::from_millis(300);
/// How long a started server may take to open its services.
const SPAWN_TIMEOUT: Duration = Duration::from_secs(20);

impl ServerEvaluator {
    /// Attaches to the server on `service` (default: `$PRFIT_SERVICE`, else `prfit`).
    pub fn attach(service: Option<&str>, timeout: Duration) -> Result<Self, EvaluatorError> {
        let mut builder = Client::builder().deadline(BATCH_DEADLINE).connect_timeout(timeout);
        if let Some(service) = service {
            builder = builder.service(service);
        }
        Ok(ServerEvaluator { client: builder.connect()?, loaded: Vec::new(), server: None })
    }

    /// Attaches to a running server on `service`, or, if there is none, starts the executable
    /// `locate_server` returns on a private service (`<service>-synth-<pid>`) that ends with this
    /// evaluator. `locate_server` is called only when no server runs on `service`, so attaching
    /// needs no server binary. Its log goes to `log` if given. Returns the evaluator and whether
    /// it started the server.
    pub fn attach_or_spawn(
        service: Option<&str>,
        locate_server: impl FnOnce() -> Result<PathBuf, EvaluatorError>,
        log: Option<&Path>,
    ) -> Result<(Self, bool), EvaluatorError> {
        match Self::attach(service, ATTACH_TIMEOUT) {
            Ok(e) => return Ok((e, false)),
            Err(EvaluatorError::Server(ClientError::ServiceNotFound { .. })) => {}
            Err(e) => return Err(e),
        }
        let server_exe = locate_server()?;
        let base = service.map(str::to_owned).or_else(|| std::env::var("PRFIT_SERVICE").ok());
        let private = format!("{}-synth-{}", base.as_deref().unwrap_or("prfit"), std::process::id());
        let server = SpawnedServer::start(&server_exe, &private, log)?;
        let mut evaluator = Self::attach(Some(&private), SPAWN_TIMEOUT)?;
        evaluator.server = Some(server);
        Ok((evaluator, true))
    }

    /// The service prefix in use.
    pub fn service(&self) -> &str {
        self.client.service()
    }

    fn ensure_loaded(&mut self, model: &Model) -> Result<(), EvaluatorError> {
        if self.loaded.contains(&model.id()) {
            return Ok(());
        }
        let name = model.structure().short_name();
        let handle = self.client.load_model(&name, "hrc", Default::default())?;
        let (d, w) = (model.dimension(), model.record().width());
        if handle.model_id != model.id() || handle.dim != d || handle.record.width as usize != w {
            return Err(EvaluatorError::Mismatch(format!(
                "model {:016x} of {name} (dimension {}, record width {}) differs from the local model \
                 {:016x} (dimension {d}, record width {w})",
                handle.model_id,
                handle.dim,
                handle.record.width,
                model.id()
            )));
        }
        self.loaded.push(model.id());
        Ok(())
    }
}

impl Evaluator for ServerEvaluator {
    fn kind(&self) -> &'static str {
        "server"
    }

    fn evaluate(&mut self, model: &Model, x: &[f64], out: &mut Vec<f64>) -> Result<(), EvaluatorError> {
        self.ensure_loaded(model)?;
        let n = x.len() / model.dimension().max(1);
        out.clear();
        out.resize(n * model.record().width(), f64::NAN);
        self.client.evaluate_into(model.id(), x, n, out)?;
        Ok(())
    }
}

/// A `prfit-server` child process, stopped with SIGTERM (graceful shutdown) when dropped.
#[derive(Debug)]
struct SpawnedServer {
    child: Child,
}

impl SpawnedServer {
    fn start(exe: &Path, service: &str, log: Option<&Path>) -> Result<Self, EvaluatorError> {
        let spawn_error = |detail: String| EvaluatorError::Spawn { path: exe.to_owned(), detail };
        let stderr = match log {
            Some(path) => Stdio::from(std::fs::File::create(path).map_err(|e| spawn_error(e.to_string()))?),
            None => Stdio::null(),
        };
        let child = Command::new(exe)
            .args(["--service", service])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(stderr)
            .spawn()
            .map_err(|e| spawn_error(e.to_string()))?;
        Ok(SpawnedServer { child })
    }
}

impl Drop for SpawnedServer {
    fn drop(&mut self) {
        let pid = self.child.id().to_string();
        let terminated = Command::new("kill")
            .args(["-TERM", &pid])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        let deadline = Instant::now() + Duration::from_secs(5);
        while terminated && Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
