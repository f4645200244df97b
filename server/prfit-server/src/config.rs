//! Server configuration: TOML file (`--config`) with command-line overrides (docs/interfaces.md §4).

use std::path::Path;

use prfit_core::memory::{MEMINFO_PATH, MemoryBudget};
use serde::{Deserialize, Serialize};

use crate::registry::DEFAULT_MODEL_CACHE_CAPACITY;

/// Default of [`ServerConfig::max_control_bytes`]: 4 MiB.
pub const DEFAULT_MAX_CONTROL_BYTES: usize = 4 << 20;

/// Smallest accepted [`ServerConfig::max_control_bytes`] in bytes.
pub const MIN_CONTROL_BYTES: usize = 4096;

/// Settings of one server instance. Every field is optional in the TOML file.
///
/// ```toml
/// service = "prfit"              # service-name prefix
/// threads = 0                    # evaluation threads, 0 = all cores
/// max_batch_particles = 65536    # larger batches get `oversized_batch`
/// initial_max_slice_len = 8192   # f64 per response chunk before power-of-two growth
/// model_cache_capacity = 64      # LRU capacity
/// force_recreate = false         # remove an incompatible stale service (never with live clients)
/// max_control_bytes = 4194304    # longer control payloads get `payload_too_large`, unparsed (≥ 4096)
/// null_model = false             # serve the `null:<d>` transport dummy (also `--null-model`)
/// # scheduling and per-client limits (docs/model.md §9.1, schema/README.md §6)
/// chunk_particles = 0            # particles per evaluation chunk, 0 = automatic (≈ 5 ms of compute)
/// max_client_particles = 0       # particles queued or in flight per client port, 0 = 2 × max_batch_particles
/// max_clients_per_process = 8    # client ports of one process with queued requests
/// max_model_bytes = 0            # memory budget of one loaded model, 0 = half the physical memory
/// ```
///
/// `null_model` is for transport tests and benchmarks only: `null:<d>` with `sleep_us` lets any
/// client keep the evaluation threads busy, so production servers leave it off
/// (schema/README.md §5).
///
/// **Memory budget** (`max_model_bytes`, bytes): `load_model` computes what the model needs —
/// one evaluation workspace per worker thread, which grows with the task's trajectory samples
/// and IK points (about 6.5 kB per sample and 56 kB per point, `Workspace::bytes_for`), plus
/// the model with its task — and answers `model_error` with the numbers when that exceeds the
/// budget, before anything is allocated per thread. `0` takes half of `MemTotal` from
/// `/proc/meminfo` (4 GiB when unreadable); `server_info` reports the effective value.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServerConfig {
    /// Service-name prefix (docs/model.md §9.2).
    pub service: String,
    /// Worker threads of the evaluation pool; 0 = number of available cores.
    pub threads: usize,
    /// Largest accepted batch in particles.
    pub max_batch_particles: usize,
    /// Initial response slice capacity in `f64` (docs/model.md §9.4 `initial_max_slice_len`).
    pub initial_max_slice_len: usize,
    /// Capacity of the model LRU cache (docs/model.md §9.3).
    pub model_cache_capacity: usize,
    /// Remove a stale service that cannot be opened with this server's QoS (docs/model.md §9.4); only
    /// safe when no client uses it.
    pub force_recreate: bool,
    /// Largest accepted control payload in bytes (≥ [`MIN_CONTROL_BYTES`], ≤ 2³²−1); a longer
    /// one is answered `payload_too_large` without being parsed (schema/README.md §5).
    pub max_control_bytes: usize,
    /// Serve the `null:<d>` transport dummy and its `sleep_us` option (schema/README.md §5);
    /// off by default, on with `--null-model`.
    pub null_model: bool,
    // --- scheduling and per-client limits (docs/model.md §9.1, schema/README.md §6) ---
    /// Particles per evaluation chunk: between chunks the server serves other clients' work and
    /// checks deadlines and disconnects. 0 = automatic (about [`crate::scheduler::AUTO_CHUNK_TARGET`]
    /// of compute, measured per model; at least one particle per worker thread).
    pub chunk_particles: usize,
    /// Particles queued or in flight per client port; a request beyond it gets `client_limit`.
    /// 0 = 2 × `max_batch_particles` (see [`ServerConfig::client_particle_limit`]).
    pub max_client_particles: usize,
    /// Client ports of one process (pid of the request's node) that may hold queued eval
    /// requests at once; a request from a further port gets `client_limit`.
    pub max_clients_per_process: usize,
    /// Memory budget of one loaded model in bytes (workspaces of all threads plus the model);
    /// 0 = half the physical memory ([`ServerConfig::memory_budget`]).
    pub max_model_bytes: u64,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            service: prfit_schema::DEFAULT_SERVICE_PREFIX.to_owned(),
            threads: 0,
            max_batch_particles: 65_536,
            initial_max_slice_len: 8_192,
            model_cache_capacity: DEFAULT_MODEL_CACHE_CAPACITY,
            force_recreate: false,
            max_control_bytes: DEFAULT_MAX_CONTROL_BYTES,
            null_model: false,
            chunk_particles: 0,
            max_client_particles: 0,
            max_clients_per_process: 8,
            max_model_bytes: 0,
        }
    }
}

/// Error reading the configuration file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// File path.
        path: String,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The file is not valid configuration TOML.
    #[error("invalid configuration {path}: {source}")]
    Toml {
        /// File path.
        path: String,
        /// Underlying error.
        source: toml::de::Error,
    },
    /// A value is out of range.
    #[error("invalid configuration: {0}")]
    Value(String),
}

impl ServerConfig {
    /// Parses configuration TOML text.
    pub fn from_toml(text: &str, path: &str) -> Result<Self, ConfigError> {
        let cfg: Self =
            toml::from_str(text).map_err(|source| ConfigError::Toml { path: path.into(), source })?;
        cfg.validated()
    }

    /// Reads a configuration file.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let p = path.display().to_string();
        let text =
            std::fs::read_to_string(path).map_err(|source| ConfigError::Io { path: p.clone(), source })?;
        Self::from_toml(&text, &p)
    }

    /// Checks value ranges.
    pub fn validated(self) -> Result<Self, ConfigError> {
        if self.service.trim().is_empty() {
            return Err(ConfigError::Value("service must not be empty".into()));
        }
        if self.max_batch_particles == 0 || self.max_batch_particles > u32::MAX as usize {
            return Err(ConfigError::Value("max_batch_particles must be in 1..=2^32-1".into()));
        }
        if self.model_cache_capacity == 0 {
            return Err(ConfigError::Value("model_cache_capacity must be ≥ 1".into()));
        }
        if self.max_control_bytes < MIN_CONTROL_BYTES || self.max_control_bytes > u32::MAX as usize {
            return Err(ConfigError::Value(format!(
                "max_control_bytes must be in {MIN_CONTROL_BYTES}..=2^32-1"
            )));
        }
        if self.chunk_particles > u32::MAX as usize || self.max_client_particles > u32::MAX as usize {
            return Err(ConfigError::Value(
                "chunk_particles and max_client_particles must be ≤ 2^32-1".into(),
            ));
        }
        if self.max_clients_per_process == 0 || self.max_clients_per_process > prfit_schema::qos::MAX_CLIENTS
        {
            return Err(ConfigError::Value(format!(
                "max_clients_per_process must be in 1..={}",
                prfit_schema::qos::MAX_CLIENTS
            )));
        }
        Ok(self)
    }

    /// Effective per-client-port particle limit (`max_client_particles`, 0 = 2 ×
    /// `max_batch_particles`, at most 2^32-1).
    pub fn client_particle_limit(&self) -> usize {
        if self.max_client_particles > 0 {
            self.max_client_particles
        } else {
            self.max_batch_particles.saturating_mul(2).min(u32::MAX as usize)
        }
    }

    /// Effective memory budget of one model: `max_model_bytes`, or for 0 half of the physical
    /// memory ([`MemoryBudget::from_meminfo`]).
    pub fn memory_budget(&self) -> MemoryBudget {
        match self.max_model_bytes {
            0 => MemoryBudget::from_meminfo(std::fs::read_to_string(MEMINFO_PATH).ok().as_deref()),
            bytes => MemoryBudget::new(bytes),
        }
    }

    /// Effective number of worker threads.
    pub fn effective_threads(&self) -> usize {
        if self.threads > 0 {
            self.threads
        } else {
            std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_partial_toml_and_rejects_unknown_keys() {
        let c = ServerConfig::from_toml("threads = 3\nforce_recreate = true\n", "x").unwrap();
        assert_eq!(c.threads, 3);
        assert!(c.force_recreate);
        assert_eq!(c.max_batch_particles, 65_536);
        assert!(ServerConfig::from_toml("thread = 3\n", "x").is_err());
        assert!(ServerConfig::from_toml("max_batch_particles = 0\n", "x").is_err());
        assert!(ServerConfig { threads: 0, ..Default::default() }.effective_threads() >= 1);
        let c = ServerConfig::from_toml("max_model_bytes = 1000000\n", "x").unwrap();
        assert_eq!(c.memory_budget().max_bytes(), 1_000_000);
        assert!(ServerConfig::default().memory_budget().max_bytes() > 0);
    }

    #[test]
    fn control_limit_and_null_model_keys() {
        let d = ServerConfig::default();
        assert_eq!((d.max_control_bytes, d.null_model), (4 << 20, false));
        let c = ServerConfig::from_toml("max_control_bytes = 4096\nnull_model = true\n", "x").unwrap();
        assert_eq!((c.max_control_bytes, c.null_model), (4096, true));
        assert!(ServerConfig::from_toml("max_control_bytes = 4095\n", "x").is_err());
        assert!(ServerConfig::from_toml("max_control_bytes = 4294967296\n", "x").is_err());
    }

    #[test]
    fn scheduling_keys_default_and_validate() {
        let c = ServerConfig::from_toml("max_batch_particles = 10\n", "x").unwrap();
        assert_eq!((c.chunk_particles, c.client_particle_limit(), c.max_clients_per_process), (0, 20, 8));
        let c = ServerConfig::from_toml("chunk_particles = 7\nmax_client_particles = 3\n", "x").unwrap();
        assert_eq!((c.chunk_particles, c.client_particle_limit()), (7, 3));
        assert!(ServerConfig::from_toml("max_clients_per_process = 0\n", "x").is_err());
        assert!(ServerConfig::from_toml("max_clients_per_process = 65\n", "x").is_err());
        assert!(ServerConfig::from_toml("chunk_particles = 4294967296\n", "x").is_err());
    }
}
