//! Shared helpers of the end-to-end tests of the CLI: the `prfit` binary of this build, run with a
//! hang guard, and a real `prfit-server` ([`prfit_testkit::server`]: the binary from the target
//! directory of the test, stopped and reaped on drop).

// Each test binary uses a subset of these helpers.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use prfit_testkit::server::{ServerProcess, output_within};
use serde_json::Value;

/// A server with `threads` worker threads that also serves `null:<d>`, on the service
/// `prfit-cli-test-<tag>-<pid>`.
pub fn start_server(tag: &str, threads: usize) -> ServerProcess {
    let service = format!("prfit-cli-test-{tag}-{}", std::process::id());
    ServerProcess::spawn(service, &["--threads", &threads.to_string(), "--null-model"])
}

/// Runs `prfit args` (stdin closed, output captured); fails if it runs longer than 300 s.
pub fn prfit(args: &[&str]) -> Output {
    output_within(Command::new(env!("CARGO_BIN_EXE_prfit")).args(args), Duration::from_secs(300))
}

/// Runs `prfit args`, which must succeed; returns stdout as JSON and stderr.
pub fn json_and_stderr(args: &[&str]) -> (Value, String) {
    let out = prfit(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(0), "{args:?}: {err}");
    let v = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{args:?}: invalid JSON: {e}"));
    (v, err)
}

/// Runs `prfit args`, which must succeed; returns stdout as JSON.
pub fn json(args: &[&str]) -> Value {
    json_and_stderr(args).0
}

/// Standard error of a finished command as text.
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A file with the extension `ext` in the temporary directory, removed on drop.
pub struct TempFile(PathBuf);

impl TempFile {
    /// Writes `contents` to a fresh file of this test process.
    pub fn new(ext: &str, contents: &str) -> Self {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let path = std::env::temp_dir().join(format!("prfit-cli-test-{}-{n}.{ext}", std::process::id()));
        std::fs::write(&path, contents).expect("write temporary file");
        TempFile(path)
    }

    /// The file's path.
    pub fn path(&self) -> &str {
        self.0.to_str().expect("UTF-8 temp path")
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// The files of a `prfit synth` run in `dir` over the comma-separated `structures` whose bytes
/// equal runs reproduce (everything but timings): the Pareto CSV and Parquet files, the particle
/// log, each structure's Pareto and parameters CSV, the design robot files and the SVG figures,
/// each group in name order.
pub fn reproducible_synth_files(dir: &Path, structures: &str) -> Vec<PathBuf> {
    let mut files = vec![dir.join("pareto.csv"), dir.join("pareto.parquet"), dir.join("particles.parquet")];
    for s in structures.split(',') {
        let sub = dir.join("structures").join(s);
        files.extend([sub.join("pareto.csv"), sub.join("parameters.csv")]);
    }
    let listed = |folder: &str, ext: &str| -> Vec<PathBuf> {
        let mut found: Vec<PathBuf> = std::fs::read_dir(dir.join(folder))
            .unwrap_or_else(|e| panic!("{folder} folder of {}: {e}", dir.display()))
            .map(|e| e.expect("entry").path())
            .filter(|p| p.extension().is_some_and(|e| e == ext))
            .collect();
        found.sort();
        found
    };
    files.extend(listed("designs", "toml"));
    let figures = listed("figures", "svg");
    assert!(!figures.is_empty(), "the run in {} draws figures", dir.display());
    files.extend(figures);
    files
}
