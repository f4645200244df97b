//! `prfit-server [--config FILE] [--service NAME] [--threads N] [--null-model]` (docs/interfaces.md §4).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use clap::Parser;
use prfit_server::{CoreFactory, ServerConfig};
use tracing::error;

/// Long-lived prfit evaluation server (iceoryx2 shared memory).
#[derive(Debug, Parser)]
#[command(name = "prfit-server", version, about)]
struct Args {
    /// Configuration file (TOML, docs/interfaces.md §4).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Service-name prefix (default `prfit`).
    #[arg(long, value_name = "NAME")]
    service: Option<String>,
    /// Evaluation threads (0 = all cores).
    #[arg(long, value_name = "N")]
    threads: Option<usize>,
    /// Serve the `null:<d>` transport dummy (and its `sleep_us` option), for transport tests and
    /// benchmarks only: it lets any client keep the evaluation threads busy. Overrides
    /// `null_model` of the configuration file.
    #[arg(long)]
    null_model: bool,
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Warn);

    let args = Args::parse();
    let mut config = match &args.config {
        Some(path) => match ServerConfig::from_file(path) {
            Ok(c) => c,
            Err(e) => {
                error!("{e}");
                return ExitCode::from(2);
            }
        },
        None => ServerConfig::default(),
    };
    if let Some(s) = args.service {
        config.service = s;
    }
    if let Some(t) = args.threads {
        config.threads = t;
    }
    if args.null_model {
        config.null_model = true;
    }
    let config = match config.validated() {
        Ok(c) => c,
        Err(e) => {
            error!("{e}");
            return ExitCode::from(2);
        }
    };
    // The model hook: the prfit-core fitness models, plus the `null:<d>` transport dummy (served
    // only with `null_model`, see `ServerState`).
    match prfit_server::run(config, Arc::new(CoreFactory)) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            error!("{e}");
            ExitCode::FAILURE
        }
    }
}
