//! Child processes of integration tests and benches: `prfit-server` (the real server binary,
//! docs/model.md §9) and any command run with captured output under a hang guard.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// `target/<profile>`, the parent of the `deps` directory of the running test binary.
pub fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    exe.parent().and_then(Path::parent).expect("target/<profile> directory").to_path_buf()
}

/// The `prfit-server` binary in [`profile_dir`], if it was built.
pub fn built_server_binary() -> Option<PathBuf> {
    Some(profile_dir().join(format!("prfit-server{}", std::env::consts::EXE_SUFFIX))).filter(|p| p.is_file())
}

/// The `prfit-server` binary in [`profile_dir`]; panics with the build command when it is missing.
pub fn server_binary() -> PathBuf {
    built_server_binary().unwrap_or_else(|| {
        panic!(
            "prfit-server binary not found in {} — build it first with `cargo build --release -p \
             prfit-server` (same profile and target directory as this test)",
            profile_dir().display()
        )
    })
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
        Self::spawn_binary(&server_binary(), service, args).expect("spawn prfit-server")
    }

    /// Spawns the server `binary` on `service` with the further arguments `args`.
    pub fn spawn_binary(binary: &Path, service: impl Into<String>, args: &[&str]) -> std::io::Result<Self> {
        let service = service.into();
        let child = Command::new(binary)
            .args(["--service", &service])
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()?;
        Ok(Self { child, service })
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

/// Spawns `cmd` with stdin closed and stdout and stderr captured.
pub fn spawn_captured(cmd: &mut Command) -> Child {
    let program = cmd.get_program().to_owned();
    cmd.stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("run {}: {e}", program.display()))
}

/// Waits for `child` and collects its output; kills it after `limit` (a hang guard) and fails.
pub fn wait_within(mut child: Child, limit: Duration) -> Output {
    // Drain the pipes while waiting: a child writing more than a pipe buffer would block forever.
    let (stdout, stderr) = (drain(child.stdout.take()), drain(child.stderr.take()));
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait for the child process") {
            break status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("child process did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let collect =
        |h: Option<JoinHandle<Vec<u8>>>| h.map(|h| h.join().expect("pipe reader")).unwrap_or_default();
    Output { status, stdout: collect(stdout), stderr: collect(stderr) }
}

/// Reads `pipe` to its end on a thread of its own.
fn drain<R: Read + Send + 'static>(pipe: Option<R>) -> Option<JoinHandle<Vec<u8>>> {
    pipe.map(|mut p| {
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            let _ = p.read_to_end(&mut bytes);
            bytes
        })
    })
}

/// Runs `cmd` ([`spawn_captured`]) and returns its output ([`wait_within`] `limit`).
pub fn output_within(cmd: &mut Command, limit: Duration) -> Output {
    wait_within(spawn_captured(cmd), limit)
}
