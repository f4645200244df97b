//! The command line of `prfit-server [--config FILE] [--service NAME] [--threads N]
//! [--null-model]` (docs/interfaces.md §4) as a library function, shared by the native binary
//! (`src/main.rs`) and the `prfit-server` command of the Python wheel (docs/interfaces.md §6).

use std::ffi::OsString;
use std::path::PathBuf;
use std::sync::Arc;

use clap::Parser;
use tracing::error;

use crate::{CoreFactory, ServerConfig};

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

/// Runs the server with the command line `args` (the first item is the program name) until
/// SIGINT or SIGTERM and returns the exit status: 0 after a graceful shutdown, 1 when the server
/// failed (IPC setup), 2 for a usage or configuration error; `--help` and `--version` print as
/// clap does and return 0. Logs go to stderr (`RUST_LOG` filters them, default `info`); in a
/// host process that already installed a `tracing` subscriber, that one is kept.
pub fn run<I, T>(args: I) -> u8
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let args = match Args::try_parse_from(args) {
        Ok(a) => a,
        Err(e) => {
            let _ = e.print();
            return u8::try_from(e.exit_code()).unwrap_or(2);
        }
    };
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Warn);

    let mut config = match &args.config {
        Some(path) => match ServerConfig::from_file(path) {
            Ok(c) => c,
            Err(e) => {
                error!("{e}");
                return 2;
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
            return 2;
        }
    };
    // The model hook: the prfit-core fitness models, plus the `null:<d>` transport dummy (served
    // only with `null_model`, see `ServerState`).
    match crate::run(config, Arc::new(CoreFactory)) {
        Ok(_) => 0,
        Err(e) => {
            error!("{e}");
            1
        }
    }
}
