//! The memory budget of `load_model` (`max_model_bytes`, docs/model.md §9.3) on a real `prfit-server`:
//! a task whose per-thread workspaces do not fit is refused with `model_error` naming the numbers,
//! and the server keeps serving every client afterwards.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use prfit_client::{Client, ClientError};
use prfit_core::task::HRC_TASK_TOML;
use prfit_core::task::definition::MAX_IK_POINTS;
use serde_json::Map;

/// A `prfit-server --threads 2` with an optional configuration file; killed and reaped on drop.
struct Server {
    child: Child,
    service: String,
    files: Vec<PathBuf>,
}

impl Server {
    fn spawn(test: &str, config: Option<&str>) -> Self {
        let service = format!("prfit-test-{}-{test}", std::process::id());
        let log = std::env::temp_dir().join(format!("{service}.log"));
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_prfit-server"));
        cmd.args(["--service", &service, "--threads", "2"]);
        let mut files = vec![log.clone()];
        if let Some(text) = config {
            let path = std::env::temp_dir().join(format!("{service}.toml"));
            std::fs::write(&path, text).unwrap();
            cmd.arg("--config").arg(&path);
            files.push(path);
        }
        cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(std::fs::File::create(&log).unwrap());
        Self { child: cmd.spawn().expect("spawn prfit-server"), service, files }
    }

    fn client(&self) -> Client {
        Client::builder()
            .service(&self.service)
            .deadline(Duration::from_secs(60))
            .connect_timeout(Duration::from_secs(30))
            .connect()
            .expect("connect")
    }

    /// Whether the process is still running.
    fn alive(&mut self) -> bool {
        self.child.try_wait().unwrap().is_none()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        if std::thread::panicking() {
            eprintln!(
                "---- server log ----\n{}",
                std::fs::read_to_string(&self.files[0]).unwrap_or_default()
            );
        }
        for f in &self.files {
            let _ = std::fs::remove_file(f);
        }
    }
}

/// The HRC task sampled every `ts` seconds.
fn hrc_with_ts(ts: &str) -> String {
    assert!(HRC_TASK_TOML.contains("ts = 0.01\n"));
    HRC_TASK_TOML.replacen("ts = 0.01\n", &format!("ts = {ts}\n"), 1)
}

/// The `model_error` message of a refused `load_model`.
fn model_error(client: &mut Client, task: &str) -> String {
    match client.load_model("6-RUS:G6P4", task, Map::new()) {
        Err(ClientError::Command(body)) => {
            assert_eq!(body.status, "model_error", "{body:?}");
            body.message
        }
        other => panic!("load_model must fail with model_error, got {other:?}"),
    }
}

/// Loads the HRC model and evaluates one particle on it.
fn serves(client: &mut Client) {
    let h = client.load_model("6-RUS:G6P4", "hrc", Map::new()).expect("load the HRC model");
    let r = client.evaluate(h.model_id, &vec![0.1; h.dim], 1).expect("evaluate");
    assert_eq!(r.info.n_particles, 1);
}

#[test]
fn oversized_task_is_refused_and_the_server_keeps_serving() {
    let mut server = Server::spawn("budget", None);
    let mut first = server.client();
    let limit = first.server_info().unwrap().max_model_bytes;
    assert!(limit > 0, "server_info reports the effective budget");

    // ≈ 9.2e6 samples, below the trajectory's own sample limit: the budget refuses it.
    let message = model_error(&mut first, &hrc_with_ts("6e-7"));
    for part in ["evaluation memory for 2 threads", "trajectory samples", "limit ", "max_model_bytes", "`ts`"]
    {
        assert!(message.contains(part), "{part:?} missing in {message}");
    }
    let samples: u64 = message
        .split(" trajectory samples")
        .next()
        .and_then(|head| head.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no sample count in {message}"));
    assert!((9_000_000..9_500_000).contains(&samples), "{samples} samples");

    // More IK points than the task limit: refused at parse time, before any evaluation.
    let points = vec!["[0, 0, 1, 0, 0, 0]"; MAX_IK_POINTS + 1].join(", ");
    let many = format!("[task]\nmounting = \"floor\"\n[reference_points]\npoints = [{points}]\n");
    let message = model_error(&mut first, &many);
    assert!(message.contains(&format!("limit {MAX_IK_POINTS}")), "{message}");

    assert!(server.alive(), "the server survived the refused loads");
    first.ping().expect("the refused client is still served");
    serves(&mut first);
    let mut second = server.client();
    serves(&mut second);
    assert_eq!(second.server_info().unwrap().max_model_bytes, limit);
}

#[test]
fn configured_budget_is_reported_and_enforced() {
    let server = Server::spawn("budget-config", Some("max_model_bytes = 2000000\n"));
    let mut client = server.client();
    assert_eq!(client.server_info().unwrap().max_model_bytes, 2_000_000);
    // The HRC model needs a few MB for two threads.
    let message = model_error(&mut client, "hrc");
    assert!(message.contains("limit 2.0 MB"), "{message}");
    client.ping().expect("still served");
}
