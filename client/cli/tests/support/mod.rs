//! A real `prfit-server` for the end-to-end tests of the CLI.
//!
//! The server binary is taken from the target directory of the test (`target/<profile>/
//! prfit-server`); build it first (`cargo build -p prfit-server`).

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// `target/<profile>/prfit-server`, next to the `deps` directory of this test binary.
pub fn server_binary() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe.parent().and_then(|deps| deps.parent()).expect("target/<profile> directory");
    let path = dir.join(format!("prfit-server{}", std::env::consts::EXE_SUFFIX));
    assert!(
        path.is_file(),
        "prfit-server binary not found at {} — build it first with `cargo build -p prfit-server` \
         (same profile and target directory as this test)",
        path.display()
    );
    path
}

/// A spawned server on a unique service name, stopped (SIGTERM, then SIGKILL) and reaped on drop.
pub struct Server {
    child: Child,
    /// Its service name: `prfit-cli-test-<tag>-<pid>`.
    pub service: String,
}

impl Server {
    /// Starts a server with one worker thread on the service of `tag`.
    pub fn start(tag: &str) -> Self {
        let service = format!("prfit-cli-test-{tag}-{}", std::process::id());
        let child = Command::new(server_binary())
            .args(["--service", &service, "--threads", "1", "--null-model"])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn prfit-server");
        Self { child, service }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = Command::new("kill").args(["-TERM", &self.child.id().to_string()]).status();
        for _ in 0..100 {
            if matches!(self.child.try_wait(), Ok(Some(_))) {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
