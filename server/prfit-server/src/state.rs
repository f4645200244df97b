//! Transport-independent server state: configuration, model factory and cache, evaluation pool,
//! statistics, and the control-command handler (SPEC.md §9.3).

use std::sync::Arc;

use prfit_schema::control::{
    ControlRequest, ErrorBody, EvaluateDetailReply, ListStructuresReply, LoadModel, LoadModelReply,
    PingReply, ServerInfoReply, UnloadModelReply, error_reply, ok_reply,
};
use prfit_schema::{BatchStatus, PROTOCOL_VERSION, format_model_id, model_id_of, parse_model_id};
use tracing::{info, warn};

use crate::batch::unix_now_ns;
use crate::config::ServerConfig;
use crate::model::{Evaluator, FactoryContext, ModelFactory};
use crate::registry::ModelRegistry;
use crate::stats::ServerStats;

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
    pub fn handle_control(&mut self, payload: &[u8]) -> (BatchStatus, Vec<u8>) {
        self.stats.record_control();
        let result = std::str::from_utf8(payload)
            .map_err(|_| ErrorBody::new(BatchStatus::Malformed, "payload is not UTF-8"))
            .and_then(|text| {
                serde_json::from_str::<ControlRequest>(text)
                    .map_err(|e| ErrorBody::new(BatchStatus::BadCommand, format!("invalid command: {e}")))
            })
            .and_then(|req| self.execute(req));
        match result {
            Ok(body) => (BatchStatus::Ok, body),
            Err(e) => {
                warn!(code = e.code, status = %e.status, message = %e.message, "control request failed");
                let status = BatchStatus::from_code(e.code).unwrap_or(BatchStatus::Internal);
                (status, error_reply(&e))
            }
        }
    }

    fn lookup(&mut self, model_id: &str) -> Result<(u64, Arc<dyn Evaluator>), ErrorBody> {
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
                model_cache_capacity: self.registry.capacity() as u32,
                models_loaded: self.registry.len() as u32,
                pid: std::process::id(),
                max_model_bytes: self.config.memory_budget().max_bytes(),
            }),
            ControlRequest::ListStructures => {
                ok_reply(&ListStructuresReply { structures: self.factory.structures() })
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
                let result = self
                    .pool
                    .install(|| model.evaluate_detail(&params))
                    .map_err(|e| ErrorBody::new(BatchStatus::ModelError, e.to_string()))?;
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

    /// `load_model`: canonicalize, answer from the cache or compile and insert.
    pub fn load_model(&mut self, load: &LoadModel) -> Result<LoadModelReply, ErrorBody> {
        let model_error =
            |e: crate::model::ModelError| ErrorBody::new(BatchStatus::ModelError, e.to_string());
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
                info!(model_id = %format_model_id(id), %description, dim = m.dimension(),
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

    fn state() -> ServerState {
        ServerState::new(ServerConfig { threads: 1, ..Default::default() }, Arc::new(NullFactory)).unwrap()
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
}
