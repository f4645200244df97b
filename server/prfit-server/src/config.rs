//! Server configuration: TOML file (`--config`) with command-line overrides (INTERFACES.md §4).

use std::path::Path;

use prfit_core::memory::{MEMINFO_PATH, MemoryBudget};
use serde::{Deserialize, Serialize};

use crate::registry::DEFAULT_MODEL_CACHE_CAPACITY;

/// Settings of one server instance. Every field is optional in the TOML file.
///
/// ```toml
/// service = "prfit"              # service-name prefix
/// threads = 0                    # evaluation threads, 0 = all cores
/// max_batch_particles = 65536    # larger batches get `oversized_batch`
/// initial_max_slice_len = 8192   # f64 per response chunk before power-of-two growth
/// model_cache_capacity = 64      # LRU capacity
/// force_recreate = false         # remove an incompatible stale service (never with live clients)
/// max_model_bytes = 0            # memory budget of one loaded model, 0 = half the physical memory
/// ```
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
    /// Service-name prefix (SPEC.md §9.2).
    pub service: String,
    /// Worker threads of the evaluation pool; 0 = number of available cores.
    pub threads: usize,
    /// Largest accepted batch in particles.
    pub max_batch_particles: usize,
    /// Initial response slice capacity in `f64` (SPEC.md §9.4 `initial_max_slice_len`).
    pub initial_max_slice_len: usize,
    /// Capacity of the model LRU cache (SPEC.md §9.3).
    pub model_cache_capacity: usize,
    /// Remove a stale service that cannot be opened with this server's QoS (SPEC.md §9.4); only
    /// safe when no client uses it.
    pub force_recreate: bool,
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
        Ok(self)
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
}
