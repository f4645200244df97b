//! Control-plane limits against real `prfit-server` processes (schema/README.md §5): oversized
//! control payloads, canonical model ids, the `null:<d>` dummy only with `--null-model`, client
//! text in the server log. Every test uses its own service prefix; servers are stopped on drop.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use prfit_client::{Client, ClientError};
use prfit_schema::BatchStatus;
use serde_json::{Map, Value, json};

const SERVER: &str = env!("CARGO_BIN_EXE_prfit-server");

/// Default `max_control_bytes` (4 MiB).
const DEFAULT_LIMIT: usize = 4 << 20;

/// A `prfit-server` on a unique service with its log in a file; SIGTERM (then SIGKILL) on drop,
/// the log is printed if the test failed.
struct Server {
    child: Child,
    service: String,
    log: PathBuf,
    config: Option<PathBuf>,
}

impl Server {
    /// Starts `prfit-server --service <unique> --threads 1 <args>`, with `config` as its
    /// configuration file if given.
    fn start(test: &str, args: &[&str], config: Option<&str>) -> Self {
        let service = format!("prfit-limits-{}-{test}", std::process::id());
        let log = std::env::temp_dir().join(format!("{service}.log"));
        let mut cmd = Command::new(SERVER);
        cmd.args(["--service", &service, "--threads", "1"]).args(args);
        let config = config.map(|text| {
            let path = std::env::temp_dir().join(format!("{service}.toml"));
            std::fs::write(&path, text).unwrap();
            cmd.arg("--config").arg(&path);
            path
        });
        let file = std::fs::File::create(&log).unwrap();
        cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(file);
        Self { child: cmd.spawn().expect("spawn prfit-server"), service, log, config }
    }

    fn client(&self) -> Client {
        Client::builder()
            .service(self.service.as_str())
            .deadline(Duration::from_secs(30))
            .connect_timeout(Duration::from_secs(30))
            .connect()
            .expect("connect")
    }

    fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = Command::new("kill").args(["-TERM", &self.child.id().to_string()]).status();
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(5) && matches!(self.child.try_wait(), Ok(None)) {
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        if std::thread::panicking() {
            eprintln!("---- server log {} ----\n{}", self.log.display(), self.log_text());
        }
        let _ = std::fs::remove_file(&self.log);
        if let Some(c) = &self.config {
            let _ = std::fs::remove_file(c);
        }
    }
}

/// The error status of a failed control command.
fn command_error(r: Result<impl std::fmt::Debug, ClientError>) -> (BatchStatus, String) {
    match r {
        Err(ClientError::Command(e)) => (BatchStatus::from_code(e.code).expect("known status"), e.message),
        other => panic!("expected a command error, got {other:?}"),
    }
}

/// `{"cmd":"ping"}` padded with JSON whitespace to `len` bytes.
fn padded_ping(len: usize) -> Vec<u8> {
    let mut p = br#"{"cmd":"ping"}"#.to_vec();
    p.resize(len, b' ');
    p
}

#[test]
fn oversized_control_payload_is_refused_and_the_server_keeps_serving() {
    let server = Server::start("oversized", &["--null-model"], None);
    let mut client = server.client();
    let info = client.server_info().unwrap();
    assert_eq!((info.max_control_bytes as usize, info.null_model), (DEFAULT_LIMIT, true));

    // Exactly the limit is parsed and served; one byte more is refused unparsed, repeatedly.
    assert_eq!(client.control_raw(&padded_ping(DEFAULT_LIMIT)).unwrap()["protocol_version"], 2);
    for _ in 0..3 {
        let (status, message) = command_error(client.control_raw(&padded_ping(DEFAULT_LIMIT + 1)));
        assert_eq!(status, BatchStatus::PayloadTooLarge, "{message}");
        assert!(message.contains(&(DEFAULT_LIMIT + 1).to_string()), "{message}");
        client.ping().expect("server still serves");
    }
    // Far larger payloads are refused the same way (the server only looks at the length).
    let big = padded_ping(64 << 20);
    let t = Instant::now();
    let (status, _) = command_error(client.control_raw(&big));
    assert_eq!(status, BatchStatus::PayloadTooLarge);
    eprintln!(
        "64 MiB control payload refused after {:?} (round trip incl. the client's copy); server {}",
        t.elapsed(),
        std::fs::read_to_string(format!("/proc/{}/status", info.pid))
            .unwrap_or_default()
            .lines()
            .find(|l| l.starts_with("VmRSS"))
            .unwrap_or("VmRSS unknown")
    );
    let h = client.load_model("null:3", "hrc", Map::new()).unwrap();
    let r = client.evaluate(h.model_id, &[0.5, -0.25, 1.0], 1).unwrap();
    assert_eq!(r.record(0).unwrap().fval(), 0.25 + 0.0625 + 1.0);

    // The largest command that is parsed: ~4 MiB of numbers, answered after a full parse.
    let id = prfit_schema::format_model_id(h.model_id);
    let mut json = format!(r#"{{"cmd":"evaluate_detail","model_id":"{id}","params":[0.1234567890123456"#);
    while json.len() < DEFAULT_LIMIT - 20 {
        json.push_str(",0.1234567890123456");
    }
    json.push_str("]}");
    let t = Instant::now();
    let (status, _) = command_error(client.control_raw(json.as_bytes()));
    assert_eq!(status, BatchStatus::DimensionMismatch);
    eprintln!("{} byte evaluate_detail (parsed, refused) answered after {:?}", json.len(), t.elapsed());

    // Model ids have one spelling: 16 lower-case hex digits.
    for bad in [format!("+{}", &id[1..]), id.to_uppercase(), id[1..].to_owned(), format!(" {id}")] {
        let (status, message) =
            command_error(client.control(&json!({"cmd": "unload_model", "model_id": bad})));
        assert_eq!(status, BatchStatus::BadCommand, "{bad:?}: {message}");
    }
    assert!(client.unload_model(h.model_id).unwrap());
}

#[test]
fn null_model_is_served_only_with_the_flag() {
    let off = Server::start("null-off", &[], Some("max_control_bytes = 4096\n"));
    let mut client = off.client();
    let info = client.server_info().unwrap();
    assert_eq!((info.max_control_bytes, info.null_model), (4096, false));
    for structure in ["null:17", "null:2"] {
        let mut opts = Map::new();
        opts.insert("sleep_us".into(), json!(1000));
        for options in [Map::new(), opts] {
            let (status, message) = command_error(client.load_model(structure, "hrc", options));
            assert_eq!(status, BatchStatus::ModelError);
            assert!(message.contains("--null-model"), "{message}");
        }
    }
    let structures = client.control(&json!({"cmd": "list_structures"})).unwrap()["structures"].clone();
    let names: Vec<&str> = structures.as_array().unwrap().iter().filter_map(Value::as_str).collect();
    assert!(names.contains(&"6-RUS:G6P4") && !names.iter().any(|n| n.starts_with("null:")), "{names:?}");
    let (status, _) = command_error(client.control_raw(&padded_ping(4097)));
    assert_eq!(status, BatchStatus::PayloadTooLarge);

    // A multi-line task text (client-supplied, part of the logged description) stays inside one
    // log line, cut with a marker.
    let task = prfit_core::task::HRC_TASK_TOML;
    assert!(task.starts_with("[task]\nmounting = ") && task.len() > 200);
    client.load_model("6-RUS:G6P4", task, Map::new()).unwrap();
    assert_eq!(client.server_info().unwrap().models_loaded, 1);
    let log = off.log_text();
    let lines: Vec<&str> = log.lines().filter(|l| l.contains("mounting")).collect();
    assert_eq!(lines.len(), 1, "{log}");
    assert!(lines[0].contains("model loaded") && lines[0].contains("…(+"), "{log}");

    let on = Server::start("null-on", &["--null-model"], Some("null_model = false\n"));
    let mut client = on.client();
    assert!(client.server_info().unwrap().null_model, "--null-model overrides the configuration");
    let h = client.load_model("null:17", "hrc", Map::new()).unwrap();
    assert_eq!((h.dim, h.description.as_str()), (17, "null:17"));
    let names = client.control(&json!({"cmd": "list_structures"})).unwrap()["structures"].clone();
    assert!(names.as_array().unwrap().iter().any(|n| n == "null:<d>"), "{names}");
    let mut opts = Map::new();
    opts.insert("sleep_us".into(), json!(1_000_000));
    assert_eq!(
        client.load_model("null:2", "hrc", opts.clone()).unwrap().description,
        "null:2;sleep_us=1000000"
    );
    opts.insert("sleep_us".into(), json!(1_000_001));
    let (status, message) = command_error(client.load_model("null:2", "hrc", opts));
    assert_eq!(status, BatchStatus::ModelError, "{message}");
}
