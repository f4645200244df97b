//! A real `prfit-server` for the end-to-end tests of the CLI ([`prfit_testkit::server`]: the
//! binary from the target directory of the test, stopped and reaped on drop).

use prfit_testkit::server::ServerProcess;

/// A server with `threads` worker threads that also serves `null:<d>`, on the service
/// `prfit-cli-test-<tag>-<pid>`.
pub fn start_server(tag: &str, threads: usize) -> ServerProcess {
    let service = format!("prfit-cli-test-{tag}-{}", std::process::id());
    ServerProcess::spawn(service, &["--threads", &threads.to_string(), "--null-model"])
}
