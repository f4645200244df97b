//! Transport-independent server state: configuration, model factory and cache, evaluation pool,
//! statistics, and the control-command handler (docs/model.md §9.3).

use std::fmt;
use std::sync::Arc;

use prfit_schema::control::{
    ControlRequest, ErrorBody, EvaluateDetailReply, ListStructuresReply, LoadModel, LoadModelReply,
    PingReply, ServerInfoReply, UnloadModelReply, error_reply, ok_reply,
};
use prfit_schema::{BatchStatus, PROTOCOL_VERSION, format_model_id, model_id_of, parse_model_id};
use tracing::{info, warn};

use crate::config::ServerConfig;
use crate::model::{FactoryContext, LoadError, ModelFactory, NullModel, ServedModel};
use crate::protocol::unix_now_ns;
use crate::registry::ModelRegistry;
use crate::stats::ServerStats;

/// Longest client-supplied text written into one log field, in characters.
pub const LOG_TEXT_MAX_CHARS: usize = 200;

/// Client-supplied text (structure names, task text, error messages quoting them) as a log field
/// value: `Debug`-escaped, so a newline or control character cannot end the log line or forge
/// another one, and cut after [`LOG_TEXT_MAX_CHARS`] characters with the marker `…(+N bytes)`.
#[derive(Debug, Clone, Copy)]
pub struct LogText<'a>(pub &'a str);

impl fmt::Display for LogText<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = self.0;
        let cut = s.char_indices().nth(LOG_TEXT_MAX_CHARS).map_or(s.len(), |(i, _)| i);
        write!(f, "{:?}", &s[..cut])?;
        if cut < s.len() {
            write!(f, "…(+{} bytes)", s.len() - cut)?;
        }
        Ok(())
    }
}

/// Everything the I/O thread needs besides the iceoryx2 ports.
pub struct ServerState {
    /// Effective configuration.
    pub config: ServerConfig,
    /// Model factory (the hook for the fitness model).
    pub factory: Arc<dyn ModelFactory>,
    /// LRU cache of loaded models.
    pub registry: ModelRegistry,
    /// Statistics for `stats`.
    pub stats: ServerStats,
    /// Evaluation pool (`--threads` workers).
    pub pool: rayon::ThreadPool,
    threads: usize,
}

/// Failure to set up the server state.
#[derive(Debug, thiserror::Error)]
#[error("cannot build the evaluation thread pool: {0}")]
pub struct PoolError(#[from] rayon::ThreadPoolBuildError);

impl ServerState {
    /// State for `config` with `factory`; builds the rayon pool.
    pub fn new(config: ServerConfig, factory: Arc<dyn ModelFactory>) -> Result<Self, PoolError> {
        let threads = config.effective_threads();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("prfit-eval-{i}"))
            .build()?;
        let registry = ModelRegistry::new(config.model_cache_capacity);
        Ok(Self { config, factory, registry, stats: ServerStats::new(), pool, threads })
    }

    /// Worker threads of the pool.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// Handles one control payload; returns the status for the header and the JSON reply.
    /// A payload longer than `max_control_bytes` is answered `payload_too_large` before any byte
    /// of it is read (schema/README.md §5).
    pub fn handle_control(&mut self, payload: &[u8]) -> (BatchStatus, Vec<u8>) {
        self.stats.record_control();
        let limit = self.config.max_control_bytes;
        let text = if payload.len() > limit {
            Err(ErrorBody::new(
                BatchStatus::PayloadTooLarge,
                format!("control payload of {} bytes exceeds max_control_bytes = {limit}", payload.len()),
            ))
        } else {
            std::str::from_utf8(payload)
                .map_err(|_| ErrorBody::new(BatchStatus::Malformed, "payload is not UTF-8"))
        };
        let result = text
            .and_then(|text| {
                serde_json::from_str::<ControlRequest>(text)
                    .map_err(|e| ErrorBody::new(BatchStatus::BadCommand, format!("invalid command: {e}")))
            })
            .and_then(|req| self.execute(req));
        match result {
            Ok(body) => (BatchStatus::Ok, body),
            Err(e) => {
                warn!(code = e.code, status = %e.status, message = %LogText(&e.message), "control request failed");
                let status = BatchStatus::from_code(e.code).unwrap_or(BatchStatus::Internal);
                (status, error_reply(&e))
            }
        }
    }

    fn lookup(&mut self, model_id: &str) -> Result<(u64, Arc<dyn ServedModel>), ErrorBody> {
        let id = parse_model_id(model_id).ok_or_else(|| {
            ErrorBody::new(BatchStatus::BadCommand, format!("invalid model_id {model_id:?}"))
        })?;
        let model = self.registry.get(id).ok_or_else(|| {
            ErrorBody::new(BatchStatus::UnknownModel, format!("model {model_id} is not loaded"))
        })?;
        Ok((id, model))
    }

    fn execute(&mut self, req: ControlRequest) -> Result<Vec<u8>, ErrorBody> {
        Ok(match req {
            ControlRequest::Ping => {
                ok_reply(&PingReply { time_unix_ns: unix_now_ns(), protocol_version: PROTOCOL_VERSION })
            }
            ControlRequest::ServerInfo => ok_reply(&ServerInfoReply {
                server: "prfit-server".into(),
                version: env!("CARGO_PKG_VERSION").into(),
                protocol_version: PROTOCOL_VERSION,
                iceoryx2_version: prfit_schema::ICEORYX2_VERSION.into(),
                service: self.config.service.clone(),
                threads: self.threads as u32,
                max_batch_particles: self.config.max_batch_particles as u32,
                chunk_particles: self.config.chunk_particles as u32,
                max_client_particles: self.config.client_particle_limit() as u32,
                max_clients_per_process: self.config.max_clients_per_process as u32,
                model_cache_capacity: self.registry.capacity() as u32,
                models_loaded: self.registry.len() as u32,
                max_control_bytes: self.config.max_control_bytes as u32,
                null_model: self.config.null_model,
                pid: std::process::id(),
                max_model_bytes: self.config.memory_budget().max_bytes(),
            }),
            ControlRequest::ListStructures => {
                let mut structures = self.factory.structures();
                if !self.config.null_model {
                    structures.retain(|s| !NullModel::is_null_structure(s));
                }
                ok_reply(&ListStructuresReply { structures })
            }
            ControlRequest::LoadModel(load) => ok_reply(&self.load_model(&load)?),
            ControlRequest::UnloadModel { model_id } => {
                let id = parse_model_id(&model_id).ok_or_else(|| {
                    ErrorBody::new(BatchStatus::BadCommand, format!("invalid model_id {model_id:?}"))
                })?;
                let unloaded = self.registry.remove(id);
                info!(model_id = %format_model_id(id), unloaded, "unload_model");
                ok_reply(&UnloadModelReply { model_id: format_model_id(id), unloaded })
            }
            ControlRequest::EvaluateDetail { model_id, params } => {
                let (id, model) = self.lookup(&model_id)?;
                if params.len() != model.dimension() {
                    return Err(ErrorBody::new(
                        BatchStatus::DimensionMismatch,
                        format!("{} parameters for a model of dimension {}", params.len(), model.dimension()),
                    ));
                }
                let result = self.pool.install(|| model.evaluate_detail(&params));
                ok_reply(&EvaluateDetailReply { model_id: format_model_id(id), result })
            }
            ControlRequest::Stats { reset } => {
                let body = ok_reply(&self.stats.reply(self.registry.len()));
                if reset {
                    self.stats = ServerStats::new();
                }
                body
            }
        })
    }

    /// `load_model`: canonicalize, answer from the cache or compile and insert. `null:<d>` is
    /// refused unless `null_model` is on.
    pub fn load_model(&mut self, load: &LoadModel) -> Result<LoadModelReply, ErrorBody> {
        let model_error = |e: LoadError| ErrorBody::new(BatchStatus::ModelError, e.to_string());
        if !self.config.null_model && NullModel::is_null_structure(&load.structure) {
            return Err(model_error(LoadError::NullModelDisabled));
        }
        let description = self.factory.describe(load).map_err(model_error)?;
        let id = model_id_of(&description);
        let model = match self.registry.get(id) {
            Some(m) => m,
            None => {
                let t = std::time::Instant::now();
                let ctx = FactoryContext {
                    threads: self.threads,
                    max_model_bytes: self.config.memory_budget().max_bytes(),
                };
                let m = self.factory.load(load, &description, &ctx).map_err(model_error)?;
                if let Some(evicted) = self.registry.insert(id, Arc::clone(&m)) {
                    info!(model_id = %format_model_id(evicted), "model evicted from cache");
                }
                info!(model_id = %format_model_id(id), description = %LogText(&description), dim = m.dimension(),
                      compile_ms = t.elapsed().as_secs_f64() * 1e3, "model loaded");
                m
            }
        };
        Ok(LoadModelReply {
            model_id: format_model_id(id),
            description,
            dim: model.dimension() as u32,
            record: model.record_info().clone(),
            layout: model.layout_json().clone(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::NullFactory;
    use prfit_schema::control::parse_reply;
    use serde_json::json;

    fn state() -> ServerState {
        let config = ServerConfig { threads: 1, null_model: true, ..Default::default() };
        ServerState::new(config, Arc::new(NullFactory)).unwrap()
    }

    thread_local! {
        /// Log output of the calling thread while [`captured_log`] runs.
        static CAPTURE: std::cell::RefCell<Option<Vec<u8>>> = const { std::cell::RefCell::new(None) };
    }

    /// Writer of the test subscriber: appends to the calling thread's [`CAPTURE`], if any.
    struct ThreadCapture;

    impl std::io::Write for ThreadCapture {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            CAPTURE.with(|c| c.borrow_mut().as_mut().map(|v| v.extend_from_slice(b)));
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    /// Log output that `f` writes on this thread (tracing `fmt` subscriber, no ANSI colours).
    /// The subscriber is the process-wide default, installed once: a scoped one races with the
    /// callsite interest cache of tests running on other threads and may see nothing.
    fn captured_log(f: impl FnOnce()) -> String {
        static INSTALL: std::sync::Once = std::sync::Once::new();
        INSTALL.call_once(|| {
            let subscriber =
                tracing_subscriber::fmt().with_ansi(false).with_writer(|| ThreadCapture).finish();
            tracing::subscriber::set_global_default(subscriber).expect("no other global subscriber");
        });
        CAPTURE.with(|c| *c.borrow_mut() = Some(Vec::new()));
        f();
        let bytes = CAPTURE.with(|c| c.borrow_mut().take()).unwrap_or_default();
        String::from_utf8(bytes).unwrap()
    }

    #[test]
    fn control_commands() {
        let mut s = state();
        let (st, body) = s.handle_control(br#"{"cmd":"load_model","structure":"null:3"}"#);
        assert_eq!(st, BatchStatus::Ok);
        let v = parse_reply(&body).unwrap();
        assert_eq!(v["model_id"], format_model_id(model_id_of("null:3")));
        assert_eq!(v["dim"], 3);
        assert_eq!(v["record"]["width"], 9);
        let id = v["model_id"].as_str().unwrap().to_owned();

        let req = format!(r#"{{"cmd":"evaluate_detail","model_id":"{id}","params":[1,2,3]}}"#);
        let (st, body) = s.handle_control(req.as_bytes());
        assert_eq!(st, BatchStatus::Ok);
        assert_eq!(parse_reply(&body).unwrap()["result"]["fval"], 14.0);

        let req = format!(r#"{{"cmd":"evaluate_detail","model_id":"{id}","params":[1]}}"#);
        assert_eq!(s.handle_control(req.as_bytes()).0, BatchStatus::DimensionMismatch);

        assert_eq!(
            s.handle_control(br#"{"cmd":"load_model","structure":"6-RUS:G6P4"}"#).0,
            BatchStatus::ModelError
        );
        assert_eq!(s.handle_control(b"{not json").0, BatchStatus::BadCommand);
        assert_eq!(s.handle_control(&[0xff, 0xfe]).0, BatchStatus::Malformed);
        assert_eq!(s.handle_control(br#"{"cmd":"unknown"}"#).0, BatchStatus::BadCommand);

        let (_, body) = s.handle_control(br#"{"cmd":"server_info"}"#);
        let v = parse_reply(&body).unwrap();
        assert_eq!((v["models_loaded"].as_u64(), v["threads"].as_u64()), (Some(1), Some(1)));

        let req = format!(r#"{{"cmd":"unload_model","model_id":"{id}"}}"#);
        assert_eq!(parse_reply(&s.handle_control(req.as_bytes()).1).unwrap()["unloaded"], true);
        let req = format!(r#"{{"cmd":"evaluate_detail","model_id":"{id}","params":[1,2,3]}}"#);
        assert_eq!(s.handle_control(req.as_bytes()).0, BatchStatus::UnknownModel);

        let (_, body) = s.handle_control(br#"{"cmd":"stats","reset":true}"#);
        assert_eq!(parse_reply(&body).unwrap()["control_requests"], 11);
        let (_, body) = s.handle_control(br#"{"cmd":"list_structures"}"#);
        assert_eq!(parse_reply(&body).unwrap()["structures"][0], "null:<d>");
    }

    #[test]
    fn oversized_control_payload_is_refused_unparsed() {
        let config = ServerConfig { threads: 1, max_control_bytes: 4096, ..Default::default() };
        let mut s = ServerState::new(config, Arc::new(NullFactory)).unwrap();
        // Exactly the limit: parsed and served.
        let ping = br#"{"cmd":"ping"}"#;
        let mut at_limit = ping.to_vec();
        at_limit.resize(4096, b' ');
        assert_eq!(s.handle_control(&at_limit).0, BatchStatus::Ok);
        // One byte more: refused before parsing, even though it is valid JSON.
        at_limit.push(b' ');
        let (st, body) = s.handle_control(&at_limit);
        assert_eq!(st, BatchStatus::PayloadTooLarge);
        let e = parse_reply(&body).unwrap_err();
        assert!(e.message.contains("4097") && e.message.contains("max_control_bytes"), "{e:?}");
        // Not UTF-8 and too long: the length is checked first.
        assert_eq!(s.handle_control(&[0xff; 5000]).0, BatchStatus::PayloadTooLarge);
        let (_, body) = s.handle_control(br#"{"cmd":"server_info"}"#);
        assert_eq!(parse_reply(&body).unwrap()["max_control_bytes"], 4096);
    }

    #[test]
    fn null_model_only_when_enabled() {
        let config = ServerConfig { threads: 1, ..Default::default() };
        let mut off = ServerState::new(config, Arc::new(crate::CoreFactory)).unwrap();
        for req in [
            &br#"{"cmd":"load_model","structure":"null:17"}"#[..],
            br#"{"cmd":"load_model","structure":" null:2","options":{"sleep_us":1000}}"#,
        ] {
            let (st, body) = off.handle_control(req);
            assert_eq!(st, BatchStatus::ModelError);
            let e = parse_reply(&body).unwrap_err();
            assert!(e.message.contains("--null-model"), "{e:?}");
        }
        assert_eq!(off.registry.len(), 0);
        let (_, body) = off.handle_control(br#"{"cmd":"list_structures"}"#);
        let names = parse_reply(&body).unwrap()["structures"].as_array().unwrap().clone();
        assert!(names.iter().any(|n| n == "6-RUS:G6P4"), "{names:?}");
        assert!(!names.iter().any(|n| n.as_str().unwrap().starts_with("null:")), "{names:?}");
        let (_, body) = off.handle_control(br#"{"cmd":"server_info"}"#);
        assert_eq!(parse_reply(&body).unwrap()["null_model"], false);

        let config = ServerConfig { threads: 1, null_model: true, ..Default::default() };
        let mut on = ServerState::new(config, Arc::new(crate::CoreFactory)).unwrap();
        let (st, body) = on.handle_control(br#"{"cmd":"load_model","structure":"null:17"}"#);
        assert_eq!(st, BatchStatus::Ok);
        assert_eq!(parse_reply(&body).unwrap()["dim"], 17);
        let (_, body) = on.handle_control(br#"{"cmd":"list_structures"}"#);
        assert!(
            parse_reply(&body).unwrap()["structures"].as_array().unwrap().iter().any(|n| n == "null:<d>")
        );
        let (_, body) = on.handle_control(br#"{"cmd":"server_info"}"#);
        assert_eq!(parse_reply(&body).unwrap()["null_model"], true);
    }

    #[test]
    fn client_text_in_log_fields_is_escaped_and_truncated() {
        let mut s =
            ServerState::new(ServerConfig { threads: 1, ..Default::default() }, Arc::new(crate::CoreFactory))
                .unwrap();
        let forged = "\n2030-01-01T00:00:00Z  INFO prfit_server: forged line\r\u{1b}[2J";
        // TOML comments may hold no control characters but newlines.
        let task = format!(
            "{}#\n# 2030-01-01T00:00:00Z  INFO prfit_server: forged\n",
            prfit_core::task::HRC_TASK_TOML
        );
        for (req, status) in [
            // Unknown structure, invalid task (multi-line TOML error), loaded model (the task text
            // is part of the logged description).
            (
                json!({"cmd": "load_model", "structure": format!("6-RUS:G6P4{forged}")}),
                BatchStatus::ModelError,
            ),
            (
                json!({"cmd": "load_model", "structure": "6-RUS:G6P4", "task": forged}),
                BatchStatus::ModelError,
            ),
            (json!({"cmd": "load_model", "structure": "6-RUS:G6P4", "task": task}), BatchStatus::Ok),
        ] {
            let log = captured_log(|| assert_eq!(s.handle_control(req.to_string().as_bytes()).0, status));
            assert_eq!(log.lines().count(), 1, "{log}");
            assert!(!log.contains('\r') && !log.contains('\u{1b}'), "{log}");
        }

        let long = format!("{{\"cmd\":\"{}\"}}", "x".repeat(5000));
        let log = captured_log(|| assert_eq!(s.handle_control(long.as_bytes()).0, BatchStatus::BadCommand));
        assert_eq!(log.lines().count(), 1, "{log}");
        assert!(log.len() < 600 && log.contains("…(+"), "{log}");

        assert_eq!(LogText("a\nb").to_string(), r#""a\nb""#);
        let cut = LogText(&"é".repeat(LOG_TEXT_MAX_CHARS + 3)).to_string();
        assert_eq!(cut, format!("{:?}…(+6 bytes)", "é".repeat(LOG_TEXT_MAX_CHARS)));
    }
}
