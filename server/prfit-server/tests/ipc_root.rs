//! The server keeps its iceoryx2 resources under a private root (schema/README.md §1.1): a real
//! `prfit-server` process with `PRFIT_IPC_ROOT` set creates the root with mode 0700 and puts its
//! service files there (invisible to clients using another root), and it refuses to start on a
//! root that other users could write.

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use prfit_client::{Client, ClientError};
use prfit_schema::ipc::IPC_ROOT_ENV;

const SERVER: &str = env!("CARGO_BIN_EXE_prfit-server");

fn scratch(tag: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("prfit-ipc-root-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&p);
    p
}

fn spawn(root: &Path, service: &str) -> Child {
    Command::new(SERVER)
        .args(["--service", service, "--threads", "1"])
        .env(IPC_ROOT_ENV, root)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn prfit-server")
}

/// Files below `dir`, recursively.
fn files_below(dir: &Path) -> usize {
    std::fs::read_dir(dir).map_or(0, |entries| {
        entries.flatten().map(|e| if e.path().is_dir() { files_below(&e.path()) } else { 1 }).sum()
    })
}

#[test]
fn server_creates_a_private_root_and_keeps_its_services_there() {
    let root = scratch("private");
    let service = format!("prfit-ipc-root-{}", std::process::id());
    let mut server = spawn(&root, &service);
    let since = Instant::now();
    while files_below(&root) == 0 {
        assert!(server.try_wait().unwrap().is_none(), "the server exited");
        assert!(since.elapsed() < Duration::from_secs(30), "no iceoryx2 files under {}", root.display());
        std::thread::sleep(Duration::from_millis(20));
    }
    let mode = std::fs::metadata(&root).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o700, "root mode {mode:o}");

    // A client on the default root does not see the service.
    let e = Client::builder()
        .service(&service)
        .connect_timeout(Duration::from_millis(500))
        .connect()
        .expect_err("the service lives under another root");
    assert!(matches!(e, ClientError::ServiceNotFound { .. }), "{e:?}");

    let _ = Command::new("kill").args(["-TERM", &server.id().to_string()]).status();
    let status = server.wait().unwrap();
    assert!(status.success(), "{status:?}");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn server_refuses_a_root_that_others_can_write() {
    let root = scratch("open");
    std::fs::create_dir_all(&root).unwrap();
    std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o777)).unwrap();
    let out = spawn(&root, &format!("prfit-ipc-open-{}", std::process::id())).wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "the server must not start: {stderr}");
    assert!(stderr.contains("is not private") && stderr.contains("0777"), "{stderr}");
    assert_eq!(files_below(&root), 0, "nothing may be created in an open root");
    let _ = std::fs::remove_dir_all(&root);
}
