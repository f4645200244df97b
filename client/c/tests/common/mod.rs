//! Helpers shared by the tests that run C code against a real `prfit-server`: build artifacts of
//! this test's profile, the C compiler, and a spawned server on its own service prefix.
//!
//! Each test binary includes this module and uses a subset of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// `target/<profile>/deps`, the directory of this test executable. The C libraries built for this
/// test live here: cargo copies `cdylib`/`staticlib` outputs up to `target/<profile>` only when
/// they are built directly, so the copies there may be stale.
pub fn deps_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current_exe");
    exe.parent().expect("test executable lives in target/<profile>/deps").to_owned()
}

/// `target/<profile>`, where cargo places binaries such as `prfit-server`.
pub fn profile_dir() -> PathBuf {
    deps_dir().parent().expect("target/<profile>/deps has a parent").to_owned()
}

pub fn manifest_dir() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// An existing build artifact in `dir`, or a clear failure telling how to build it.
pub fn artifact(dir: &Path, name: &str, build_hint: &str) -> PathBuf {
    let path = dir.join(name);
    assert!(
        path.is_file(),
        "{} is missing: build it first with `{build_hint}` (same profile as this test)",
        path.display()
    );
    path
}

pub fn server_binary() -> PathBuf {
    let name = format!("prfit-server{}", std::env::consts::EXE_SUFFIX);
    artifact(&profile_dir(), &name, "cargo build -p prfit-server")
}

/// Unique service prefix of one test.
pub fn service(test: &str) -> String {
    format!("prfit-c-test-{}-{test}", std::process::id())
}

/// Runs a compiler command and fails with its output if it does not succeed.
pub fn compile(mut cmd: Command, what: &str) {
    let out = cmd.output().unwrap_or_else(|e| panic!("cannot run the C compiler for {what}: {e}"));
    assert!(
        out.status.success(),
        "compiling {what} failed ({:?}):\n{}{}",
        cmd,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

pub fn c_compiler() -> String {
    std::env::var("CC").unwrap_or_else(|_| "cc".to_owned())
}

/// A spawned `prfit-server` on its own service prefix; killed and reaped on drop.
pub struct Server {
    child: Child,
    /// The service prefix the server serves.
    pub service: String,
    log: PathBuf,
}

impl Server {
    pub fn start(test: &str) -> Self {
        let service = service(test);
        let log = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("{service}.log"));
        let file = std::fs::File::create(&log).expect("server log file");
        let child = Command::new(server_binary())
            .args(["--service", &service, "--threads", "1", "--null-model"])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(file)
            .spawn()
            .expect("spawn prfit-server");
        Self { child, service, log }
    }

    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        if std::thread::panicking() {
            eprintln!("prfit-server log ({}):\n{}", self.service, self.log());
        } else {
            let _ = std::fs::remove_file(&self.log);
        }
    }
}

pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}
