//! `prfit-server` child processes of integration tests (real server binary, SPEC.md §9).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// `target/<profile>`, the parent of the `deps` directory of the running test binary.
pub fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    exe.parent().and_then(Path::parent).expect("target/<profile> directory").to_path_buf()
}

/// The `prfit-server` binary in [`profile_dir`]; panics with the build command when it is missing.
pub fn server_binary() -> PathBuf {
    let path = profile_dir().join(format!("prfit-server{}", std::env::consts::EXE_SUFFIX));
    assert!(
        path.is_file(),
        "prfit-server binary not found at {} — build it first with `cargo build --release -p \
         prfit-server` (same profile and target directory as this test)",
        path.display()
    );
    path
}

/// A spawned `prfit-server --service <service> <args>` (stdio closed), stopped with SIGTERM (after
/// 2 s SIGKILL) and reaped on drop.
pub struct ServerProcess {
    child: Child,
    /// Service prefix of the server.
    pub service: String,
}

impl ServerProcess {
    /// Spawns [`server_binary`] on `service` with the further arguments `args`.
    pub fn spawn(service: impl Into<String>, args: &[&str]) -> Self {
        let service = service.into();
        let child = Command::new(server_binary())
            .args(["--service", &service])
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn prfit-server");
        Self { child, service }
    }
}

impl Drop for ServerProcess {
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
