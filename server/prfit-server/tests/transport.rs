//! End-to-end tests of the iceoryx2 transport: real `prfit-server` processes, real shared memory,
//! the Rust client (docs/model.md §9). Every test uses its own service prefix so tests run in parallel;
//! spawned servers are killed by a guard. Helper processes (a client killed mid-request, a stale
//! service) are `examples/transport_helper.rs`, which `cargo test -p prfit-server` builds.

use std::fmt::Debug;
use std::io::{BufRead, BufReader, Lines};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::prelude::{AllocationStrategy, Node, NodeBuilder, ServiceName, ZeroCopySend, ipc};
use iceoryx2::service::port_factory::request_response;
use prfit_client::{Client, ClientError};
use prfit_schema::{
    BatchStatus, EvalRequestHeader, EvalResponseHeader, PROTOCOL_VERSION, RecordLayout, ServiceNames,
};
use prfit_server::batch::run_particle;
use prfit_server::{NullModel, ServedModel};
use serde_json::{Map, Value, json};

const SERVER: &str = env!("CARGO_BIN_EXE_prfit-server");

/// Unique service prefix of one test.
fn service(test: &str) -> String {
    format!("prfit-test-{}-{test}", std::process::id())
}

/// Distinct suffix for per-server temporary files.
fn log_id() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

/// A spawned `prfit-server`; stopped (SIGTERM, then SIGKILL) and reaped on drop. Its log goes to a file that is
/// printed if the test panics.
struct ServerGuard {
    child: Option<Child>,
    log: PathBuf,
    config: Option<PathBuf>,
}

impl ServerGuard {
    fn spawn(service: &str, config: Option<&str>) -> Self {
        let log = std::env::temp_dir().join(format!("{service}-{}.log", log_id()));
        let mut cmd = Command::new(SERVER);
        cmd.args(["--service", service, "--threads", "2", "--null-model"]);
        let config = config.map(|text| {
            let path = std::env::temp_dir().join(format!("{service}-{}.toml", log_id()));
            std::fs::write(&path, text).unwrap();
            cmd.arg("--config").arg(&path);
            path
        });
        let file = std::fs::OpenOptions::new().create(true).append(true).open(&log).unwrap();
        cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(file);
        Self { child: Some(cmd.spawn().expect("spawn prfit-server")), log, config }
    }

    fn pid(&self) -> u32 {
        self.child.as_ref().unwrap().id()
    }

    fn signal(&self, sig: &str) {
        let ok = Command::new("kill").args([sig, &self.pid().to_string()]).status().unwrap().success();
        assert!(ok, "kill {sig} failed");
    }

    /// SIGKILL and reap.
    fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Waits for the process to exit (polling up to `timeout`); returns its exit status.
    fn wait_exit(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let t = Instant::now();
        while t.elapsed() < timeout {
            if let Some(s) = self.child.as_mut().unwrap().try_wait().unwrap() {
                self.child = None;
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }

    fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for ServerGuard {
    fn drop(&mut self) {
        // Graceful stop (the server removes its resources), SIGKILL as the fallback; then clean
        // up whatever dead nodes (killed servers or helpers) left behind.
        if let Some(c) = self.child.as_ref()
            && Command::new("kill").args(["-TERM", &c.id().to_string()]).status().is_ok_and(|s| s.success())
        {
            let _ = self.wait_exit(Duration::from_secs(5));
        }
        self.kill();
        let _ = test_node().try_cleanup_dead_nodes();
        if std::thread::panicking() {
            eprintln!("---- server log {} ----\n{}", self.log.display(), self.log_text());
        }
        let _ = std::fs::remove_file(&self.log);
        if let Some(c) = &self.config {
            let _ = std::fs::remove_file(c);
        }
    }
}

/// An iceoryx2 node with the configuration of server and clients.
fn test_node() -> Node<ipc::Service> {
    NodeBuilder::new().config(&prfit_schema::ipc::ipc_config().unwrap()).create::<ipc::Service>().unwrap()
}

/// Polls `receive` every 2 ms until it yields a value; fails after `wait`.
fn poll<T>(wait: Duration, what: &str, mut receive: impl FnMut() -> Option<T>) -> T {
    let t = Instant::now();
    loop {
        if let Some(v) = receive() {
            return v;
        }
        assert!(t.elapsed() < wait, "no {what} within {wait:?}");
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// Opens the request-response service `name` the server created (slice payloads `Req`/`Resp`,
/// user headers `ReqH`/`RespH`), as a bare client does.
fn open_request_response<Req, ReqH, Resp, RespH>(
    node: &Node<ipc::Service>,
    name: &str,
) -> request_response::PortFactory<ipc::Service, [Req], ReqH, [Resp], RespH>
where
    Req: Debug + ZeroCopySend,
    ReqH: Debug + ZeroCopySend,
    Resp: Debug + ZeroCopySend,
    RespH: Debug + ZeroCopySend,
{
    node.service_builder(&ServiceName::new(name).unwrap())
        .request_response::<[Req], [Resp]>()
        .request_user_header::<ReqH>()
        .response_user_header::<RespH>()
        .open()
        .unwrap()
}

/// Notifies the server of `names` that a request is waiting (as the Rust client does).
fn notify_request_ready(node: &Node<ipc::Service>, names: &ServiceNames) {
    let name = ServiceName::new(&names.request_ready).unwrap();
    let ready = node.service_builder(&name).event().open().unwrap();
    ready.notifier_builder().create().unwrap().notify().unwrap();
}

fn connect(service: &str, deadline: Duration) -> Client {
    Client::builder()
        .service(service)
        .deadline(deadline)
        .connect_timeout(Duration::from_secs(30))
        .connect()
        .expect("connect")
}

/// A server (`--threads 2 --null-model`, optional configuration text) on the service of `test`
/// and a client of it with `deadline`.
fn served(test: &str, config: Option<&str>, deadline: Duration) -> (String, ServerGuard, Client) {
    let svc = service(test);
    let server = ServerGuard::spawn(&svc, config);
    let client = connect(&svc, deadline);
    (svc, server, client)
}

/// The helper process `examples/transport_helper.rs` with `args`, stdout piped; waits until it
/// prints a line containing `ready`. Returns it and the rest of its output.
fn spawn_helper(args: &[&str], ready: &str) -> (Child, Lines<BufReader<ChildStdout>>) {
    let test_exe = std::env::current_exe().unwrap();
    let profile = test_exe.parent().and_then(Path::parent).expect("target/<profile>");
    let exe = profile.join("examples").join(format!("transport_helper{}", std::env::consts::EXE_SUFFIX));
    assert!(
        exe.is_file(),
        "{} missing: `cargo test -p prfit-server` builds it (or `cargo build -p prfit-server --examples`, \
         same profile)",
        exe.display()
    );
    let mut child =
        Command::new(exe).args(args).stdout(Stdio::piped()).stderr(Stdio::null()).spawn().unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let seen = lines.by_ref().map_while(Result::ok).any(|l| l.contains(ready));
    assert!(seen, "helper {args:?} did not print {ready:?}");
    (child, lines)
}

/// Asserts that record `got` equals `want` bit for bit except `eval_us`.
fn assert_record_bits(got: &[f64], want: &[f64], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}");
    for k in (0..got.len()).filter(|&k| k != RecordLayout::EVAL_US) {
        assert_eq!(got[k].to_bits(), want[k].to_bits(), "{what}, entry {k}: {} vs {}", got[k], want[k]);
    }
}

/// Deterministic test parameters in [-1, 1) (64-bit LCG).
fn params(n: usize, d: usize, seed: u64) -> Vec<f64> {
    let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15).wrapping_add(1);
    (0..n * d)
        .map(|_| {
            s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            ((s >> 11) as f64) / ((1u64 << 53) as f64) * 2.0 - 1.0
        })
        .collect()
}

/// Asserts that `records` equal the in-process evaluation of `x` bit for bit (except `eval_us`).
fn assert_matches_in_process(model: &NullModel, x: &[f64], records: &[f64]) {
    let (d, w) = (model.dimension(), model.record_info().width as usize);
    assert_eq!(records.len(), x.len() / d * w);
    let mut expected = vec![0.0; w];
    for (i, (row, rec)) in x.chunks_exact(d).zip(records.chunks_exact(w)).enumerate() {
        run_particle(model, row, &mut expected);
        assert_record_bits(rec, &expected, &format!("particle {i}"));
    }
}

fn raw_eval(
    client: &mut Client,
    header: EvalRequestHeader,
    payload: &[f64],
) -> Result<Vec<f64>, ClientError> {
    let mut out = Vec::new();
    client.send_eval(header, payload, &mut |p, _| {
        out = p.to_vec();
        Ok(())
    })?;
    Ok(out)
}

#[test]
fn round_trip_null_model_is_bit_identical() {
    let (svc, _server, mut client) = served("roundtrip", None, Duration::from_secs(20));

    let pong = client.ping().unwrap();
    assert_eq!(pong.protocol_version, PROTOCOL_VERSION);
    let info = client.server_info().unwrap();
    assert_eq!(
        (info.service.as_str(), info.threads, info.iceoryx2_version.as_str()),
        (svc.as_str(), 2, "0.10.0")
    );
    let structures = client.control(&json!({"cmd": "list_structures"})).unwrap();
    assert_eq!(structures["structures"][0], "null:<d>");

    let h = client.load_model("null:17", "hrc", Map::new()).unwrap();
    assert_eq!((h.dim, h.record.width, h.description.as_str()), (17, 9, "null:17"));
    assert_eq!(h.model_id, prfit_schema::model_id_of("null:17"));
    assert_eq!(h.layout["parameters"].as_array().unwrap().len(), 17);
    let again = client.load_model("null:17", "hrc", Map::new()).unwrap();
    assert_eq!(again.model_id, h.model_id, "model ids are stable");

    let model = NullModel::new(17, 0).unwrap();
    let x = params(64, 17, 1);
    let r = client.evaluate(h.model_id, &x, 64).unwrap();
    assert_eq!((r.info.n_particles, r.info.layout.width()), (64, 9));
    assert_matches_in_process(&model, &x, &r.records);
    assert_eq!(r.record(3).unwrap().stage(), Some("valid"));

    // Caller buffer, other batch sizes, a single particle.
    let mut out = vec![f64::NAN; 200 * 9 + 5];
    for (n, seed) in [(200, 2), (1, 3), (7, 4)] {
        let x = params(n, 17, seed);
        let info = client.evaluate_into(h.model_id, &x, n, &mut out).unwrap();
        assert_eq!(info.n_particles, n);
        assert_matches_in_process(&model, &x, &out[..n * 9]);
    }
    // Larger than both initial slice capacities: request and response segments grow.
    let x_big = params(3000, 17, 5);
    let r = client.evaluate(h.model_id, &x_big, 3000).unwrap();
    assert_matches_in_process(&model, &x_big, &r.records);

    let short = client.evaluate_into(h.model_id, &x, 64, &mut out[..10]).unwrap_err();
    assert!(matches!(short, ClientError::InvalidArgument(_)), "{short:?}");

    let detail = client.evaluate_detail(h.model_id, &x[..17]).unwrap();
    assert_eq!(detail["fval"].as_f64().unwrap().to_bits(), NullModel::record(&x[..17])[0].to_bits());
    assert_eq!(detail["stage"], "valid");

    let stats = client.stats(false).unwrap();
    assert_eq!(stats.particles, 64 + 200 + 1 + 7 + 3000);
    assert_eq!(stats.stages[0].stage, "valid");
    assert_eq!(stats.stages[0].count, 3272);
    assert!(client.unload_model(h.model_id).unwrap());
}

#[test]
fn bad_requests_get_error_responses_and_the_server_keeps_serving() {
    let (_, _server, mut client) =
        served("bad", Some("max_batch_particles = 100\n"), Duration::from_secs(20));
    let h = client.load_model("null:5", "hrc", Map::new()).unwrap();
    let model = NullModel::new(5, 0).unwrap();
    let good = params(4, 5, 9);
    let check_alive = |client: &mut Client| {
        let r = client.evaluate(h.model_id, &good, 4).expect("server still serves");
        assert_matches_in_process(&model, &good, &r.records);
    };

    let base = EvalRequestHeader::new(77, h.model_id, 4, 5, 0);
    let cases: [(EvalRequestHeader, usize, BatchStatus); 8] = [
        (
            EvalRequestHeader { protocol_version: PROTOCOL_VERSION + 1, ..base },
            20,
            BatchStatus::ProtocolMismatch,
        ),
        (EvalRequestHeader { model_id: h.model_id ^ 0xdead, ..base }, 20, BatchStatus::UnknownModel),
        (EvalRequestHeader { n_particles: 5, ..base }, 20, BatchStatus::Malformed),
        (EvalRequestHeader { n_particles: 3, ..base }, 20, BatchStatus::Malformed),
        (EvalRequestHeader { flags: 4, ..base }, 20, BatchStatus::Malformed),
        (EvalRequestHeader { n_particles: 101, ..base }, 505, BatchStatus::OversizedBatch),
        (EvalRequestHeader { n_particles: 5, n_params: 4, ..base }, 20, BatchStatus::DimensionMismatch),
        (EvalRequestHeader { deadline_unix_ns: 1, ..base }, 20, BatchStatus::DeadlineExpired),
    ];
    for (header, len, status) in cases {
        let payload = vec![0.25; len];
        let e = raw_eval(&mut client, header, &payload).unwrap_err();
        assert_eq!(e, ClientError::Batch(status), "header {header:?}");
        check_alive(&mut client);
    }

    // Non-finite parameters are per-particle `invalid_input`, not batch errors.
    let mut x = params(3, 5, 10);
    x[2] = f64::NAN;
    x[5 + 4] = f64::INFINITY;
    let r = client.evaluate(h.model_id, &x, 3).unwrap();
    for i in 0..2 {
        let rec = r.record(i).unwrap();
        assert_eq!((rec.stage_code(), rec.fval()), (Some(45), 1e14));
        assert!(rec.obj_phys().iter().all(|v| v.is_nan()));
    }
    assert_eq!(r.record(2).unwrap().stage(), Some("valid"));
    assert_matches_in_process(&model, &x, &r.records);

    // Control plane: malformed JSON, unknown command, missing fields, unknown structure.
    for (payload, status) in [
        (&b"{\"cmd\": \"ping\""[..], BatchStatus::BadCommand),
        (&b"{\"cmd\": \"reboot\"}"[..], BatchStatus::BadCommand),
        (&b"{\"cmd\": \"load_model\"}"[..], BatchStatus::BadCommand),
        (&b"\xff\xfe"[..], BatchStatus::Malformed),
        (&b"{\"cmd\": \"load_model\", \"structure\": \"6-XYZ:G6P4\"}"[..], BatchStatus::ModelError),
        (
            &b"{\"cmd\": \"load_model\", \"structure\": \"6-RUS:G6P4\", \"task\": \"[x\"}"[..],
            BatchStatus::ModelError,
        ),
        (&b"{\"cmd\": \"load_model\", \"structure\": \"null:0\"}"[..], BatchStatus::ModelError),
        (&b"{\"cmd\": \"unload_model\", \"model_id\": \"zz\"}"[..], BatchStatus::BadCommand),
    ] {
        match client.control_raw(payload).unwrap_err() {
            ClientError::Command(e) => assert_eq!(e.code, status.code(), "{e:?}"),
            e => panic!("unexpected {e:?}"),
        }
        check_alive(&mut client);
    }
    let stats = client.stats(false).unwrap();
    let failed: u64 = stats.batch_status.iter().filter(|s| s.code != 0).map(|s| s.count).sum();
    assert_eq!(failed, 8);
}

#[test]
fn concurrent_clients_get_their_own_results() {
    let svc = Arc::new(service("concurrent"));
    let _server = ServerGuard::spawn(&svc, None);
    let threads: Vec<_> = (0..2u64)
        .map(|t| {
            let svc = Arc::clone(&svc);
            std::thread::spawn(move || {
                let mut client = connect(&svc, Duration::from_secs(30));
                let d = 6 + t as usize;
                let h = client.load_model(&format!("null:{d}"), "hrc", Map::new()).unwrap();
                let model = NullModel::new(d, 0).unwrap();
                for i in 0..150 {
                    let n = 1 + (i % 40);
                    let x = params(n, d, 1000 * t + i as u64);
                    let r = client.evaluate(h.model_id, &x, n).unwrap();
                    assert_matches_in_process(&model, &x, &r.records);
                }
            })
        })
        .collect();
    for t in threads {
        t.join().expect("client thread");
    }
}

/// Starts the helper client with a batch of `n` particles (150 ms each) and kills it once the
/// batch was sent.
fn kill_helper_mid_request(svc: &str, n: usize) {
    let (mut helper, lines) = spawn_helper(&["client", svc, &n.to_string()], "sending");
    std::thread::sleep(Duration::from_millis(100));
    helper.kill().unwrap();
    helper.wait().unwrap();
    let rest: String = lines.map_while(Result::ok).collect();
    assert!(!rest.contains("unexpectedly finished"), "helper was not killed mid-request");
}

#[test]
fn killed_client_does_not_stop_the_server() {
    let (svc, _server, mut client) = served("sigkill", None, Duration::from_secs(30));
    let h = client.load_model("null:3", "hrc", Map::new()).unwrap();
    let model = NullModel::new(3, 0).unwrap();
    for round in 0..3 {
        kill_helper_mid_request(&svc, 8);

        let x = params(10, 3, round);
        let r = client.evaluate(h.model_id, &x, 10).expect("server serves after a client was killed");
        assert_matches_in_process(&model, &x, &r.records);
    }
    assert!(client.ping().is_ok());
}

#[test]
fn killed_server_fails_pending_call_and_restart_recovers() {
    let svc = service("restart");
    let mut server = ServerGuard::spawn(&svc, None);
    let deadline = Duration::from_secs(4);
    let mut client = connect(&svc, deadline);
    let fast = client.load_model("null:17", "hrc", Map::new()).unwrap();
    let mut opts = Map::new();
    opts.insert("sleep_us".into(), json!(1_000_000));
    let slow = client.load_model("null:2", "hrc", opts).unwrap();

    let pid = server.pid();
    let killer = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(300));
        Command::new("kill").args(["-KILL", &pid.to_string()]).status().unwrap();
    });
    let t = Instant::now();
    let e = client.evaluate(slow.model_id, &[0.1, 0.2], 1).unwrap_err();
    let waited = t.elapsed();
    killer.join().unwrap();
    assert!(matches!(e, ClientError::ServerGone | ClientError::Timeout(_)), "{e:?}");
    assert!(waited < deadline + Duration::from_secs(1), "call failed only after {waited:?}");
    eprintln!("pending call failed after {waited:?} with {e}");
    server.kill();

    // Without a server: a bounded failure.
    let t = Instant::now();
    let e = client.evaluate(fast.model_id, &params(2, 17, 1), 2).unwrap_err();
    assert!(matches!(e, ClientError::NoServer | ClientError::ServerGone | ClientError::Timeout(_)), "{e:?}");
    assert!(t.elapsed() < deadline + Duration::from_secs(1));

    // Restart: the same client works again; the model is reloaded transparently (same id).
    let _server2 = ServerGuard::spawn(&svc, None);
    let model = NullModel::new(17, 0).unwrap();
    let x = params(64, 17, 2);
    let t = Instant::now();
    let r = loop {
        match client.evaluate(fast.model_id, &x, 64) {
            Ok(r) => break r,
            Err(ClientError::NoServer | ClientError::ServerGone | ClientError::Timeout(_))
                if t.elapsed() < Duration::from_secs(20) =>
            {
                std::thread::sleep(Duration::from_millis(50));
            }
            Err(e) => panic!("after restart: {e:?}"),
        }
    };
    assert_matches_in_process(&model, &x, &r.records);
}

#[test]
fn sigterm_shuts_down_gracefully_and_second_instance_is_refused() {
    let (svc, mut server, mut client) = served("sigterm", None, Duration::from_secs(10));
    assert!(client.ping().is_ok());

    let mut second = ServerGuard::spawn(&svc, None);
    let status = second.wait_exit(Duration::from_secs(20)).expect("second server must give up");
    assert!(!status.success(), "a second server on the same service must fail");
    assert!(second.log_text().contains("another prfit-server"), "{}", second.log_text());
    assert!(client.ping().is_ok(), "the first server still serves");

    server.signal("-TERM");
    let status = server.wait_exit(Duration::from_secs(10)).expect("server exits on SIGTERM");
    assert!(status.success(), "exit status {status:?}");
    assert!(server.log_text().contains("prfit-server stopped"));
}

#[test]
fn null_model_round_trip_latency_64x17() {
    let (_, _server, mut client) = served("latency", None, Duration::from_secs(20));
    let h = client.load_model("null:17", "hrc", Map::new()).unwrap();
    let x = params(64, 17, 3);
    let mut out = vec![0.0; 64 * 9];
    for _ in 0..200 {
        client.evaluate_into(h.model_id, &x, 64, &mut out).unwrap();
    }
    let (mut us, mut server_us): (Vec<f64>, Vec<f64>) = (0..2000)
        .map(|_| {
            let t = Instant::now();
            let info = client.evaluate_into(h.model_id, &x, 64, &mut out).unwrap();
            (t.elapsed().as_secs_f64() * 1e6, info.compute_ns as f64 * 1e-3)
        })
        .unzip();
    us.sort_by(f64::total_cmp);
    server_us.sort_by(f64::total_cmp);
    let p = |v: &[f64], q: f64| v[((v.len() - 1) as f64 * q) as usize];
    eprintln!(
        "null 64x17 round trip ({} build): p50 {:.1} us, p90 {:.1} us, p99 {:.1} us; server compute p50 {:.1} us",
        if cfg!(debug_assertions) { "debug" } else { "release" },
        p(&us, 0.5),
        p(&us, 0.9),
        p(&us, 0.99),
        p(&server_us, 0.5),
    );
    let v: Value = client.control(&json!({"cmd": "stats"})).unwrap();
    assert_eq!(v["particles"], 64 * 2200);
}

#[test]
fn restart_after_crash_without_clients() {
    let svc = service("crash");
    let mut server = ServerGuard::spawn(&svc, None);
    connect(&svc, Duration::from_secs(10)).ping().unwrap();
    server.kill(); // SIGKILL: stale node and services stay behind
    let _server = ServerGuard::spawn(&svc, None);
    let mut client = connect(&svc, Duration::from_secs(10));
    let h = client.load_model("null:2", "hrc", Map::new()).unwrap();
    assert_eq!(client.evaluate(h.model_id, &[0.5, 0.5], 1).unwrap().record(0).unwrap().fval(), 0.5);
}

#[test]
fn incompatible_stale_service_needs_force_recreate() {
    let svc = service("stale");
    // Holds `<prefix>/eval` with a QoS the server does not accept.
    let (mut holder, _) = spawn_helper(&["stale-service", &svc], "created");

    let mut refused = ServerGuard::spawn(&svc, None);
    let status = refused.wait_exit(Duration::from_secs(20)).expect("server gives up");
    assert!(!status.success());
    assert!(refused.log_text().contains("after 5 attempts"), "{}", refused.log_text());

    let server = ServerGuard::spawn(&svc, Some("force_recreate = true\n"));
    // Force removal is an operator action without clients: connect only once the new services exist
    // (a client opening the stale service just before its removal would stay on the orphan).
    let t = Instant::now();
    while !server.log_text().contains("prfit-server ready") {
        assert!(t.elapsed() < Duration::from_secs(20), "{}", server.log_text());
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(server.log_text().contains("force_recreate: removed stale service"));
    let mut client = connect(&svc, Duration::from_secs(10));
    let h = client.load_model("null:1", "hrc", Map::new()).unwrap();
    assert_eq!(client.evaluate(h.model_id, &[2.0], 1).unwrap().record(0).unwrap().fval(), 4.0);
    holder.kill().unwrap();
    holder.wait().unwrap();
    assert_eq!(client.evaluate(h.model_id, &[3.0], 1).unwrap().record(0).unwrap().fval(), 9.0);
}

/// A real fitness model over the wire: `load_model("6-RUS:G6P4", "hrc")`, a batch with valid,
/// out-of-bounds and non-finite particles, records equal to the in-process `evaluate_record` bit
/// for bit except `eval_us` (docs/model.md §5.6, §9.3).
#[test]
fn core_model_records_match_in_process() {
    use prfit_core::evaluation::{Model, Workspace, evaluate_record};
    use prfit_core::task::Task;

    let (_, _server, mut client) = served("core-model", None, Duration::from_secs(120));
    let h = client.load_model("6-RUS:G6P4", "hrc", Map::new()).unwrap();
    let model = Model::compile("6-RUS:G6P4", Task::hrc(), "hrc").unwrap();
    let (d, w) = (model.dimension(), model.record().width());
    assert_eq!((h.dim, h.record.width as usize, h.model_id), (d, w, model.id()));
    assert_eq!(h.description, "6-RUS:G6P4\nhrc");
    assert_eq!(h.record.layout().n_extras, 8);
    assert_eq!(h.layout["record"]["fields"][w - 7], "link_wall_thickness");
    assert_eq!(h.layout["record"]["fields"][w - 1], "elbow_sign_6");

    let bounds: Vec<(f64, f64)> = model.layout().parameters().iter().map(|p| (p.lower, p.upper)).collect();
    let mut x: Vec<f64> = Vec::new();
    for t in [0.5, 0.3, 0.7, 0.45] {
        x.extend(bounds.iter().map(|(lo, hi)| lo + t * (hi - lo)));
    }
    x.extend(params(3, d, 9));
    let mut bad = vec![0.0; d];
    bad[1] = f64::NAN;
    x.extend(&bad);
    let n = x.len() / d;
    let r = client.evaluate(h.model_id, &x, n).unwrap();
    assert_eq!((r.info.n_particles, r.info.layout.width(), r.info.layout.n_extras), (n, w, 8));
    let mut ws = Workspace::new(&model);
    let mut expected = vec![0.0; w];
    for (i, (row, rec)) in x.chunks_exact(d).zip(r.records.chunks_exact(w)).enumerate() {
        evaluate_record(&model, row, &mut ws, &mut expected);
        assert_record_bits(rec, &expected, &format!("particle {i}"));
    }
    assert_eq!(r.record(n - 1).unwrap().stage(), Some("invalid_input"));
    let detail = client.evaluate_detail(h.model_id, &x[..d]).unwrap();
    assert_eq!(detail["stage"].as_str(), r.record(0).unwrap().stage());
    assert!(detail["detail"].is_array());
}

/// The time per stage group in `stats` (docs/interfaces.md §4): per model, every group present is
/// non-negative, reached by at most the model's particles, and the groups add up to about the
/// particles' evaluation time (the per-stage totals of the only model used).
#[test]
fn stats_report_the_time_per_stage_group() {
    use prfit_core::evaluation::Model;
    use prfit_core::task::Task;

    let (_, _server, mut client) = served("groups", None, Duration::from_secs(120));
    let h = client.load_model("6-RUS:G6P4", "hrc", Map::new()).unwrap();
    let model = Model::compile("6-RUS:G6P4", Task::hrc(), "hrc").unwrap();
    let bounds: Vec<(f64, f64)> = model.layout().parameters().iter().map(|p| (p.lower, p.upper)).collect();
    let mut x: Vec<f64> = Vec::new();
    for t in [0.5, 0.3, 0.7, 0.45] {
        x.extend(bounds.iter().map(|(lo, hi)| lo + t * (hi - lo)));
    }
    x.extend(params(20, h.dim, 4).iter().enumerate().map(|(i, v)| {
        let (lo, hi) = bounds[i % h.dim];
        lo + 0.5 * (v + 1.0) * (hi - lo)
    }));
    let n = x.len() / h.dim;
    // The first batch builds the workspaces (outside any group); the second is measured.
    client.evaluate(h.model_id, &x, n).unwrap();
    client.stats(true).unwrap();
    client.evaluate(h.model_id, &x, n).unwrap();
    let stats = client.stats(false).unwrap();
    let m = stats.models.iter().find(|m| m.model_id == prfit_schema::format_model_id(h.model_id)).unwrap();
    assert_eq!((m.structure.as_str(), m.particles), ("6-RUS:G6P4", n as u64));
    let names: Vec<&str> = m.groups.iter().map(|g| g.group.as_str()).collect();
    assert_eq!(names[..2], ["parameter_checks", "reference_points"], "{m:?}");
    assert_eq!(m.groups[0].count, n as u64);
    for g in &m.groups {
        assert!(g.count <= n as u64 && g.total_us >= 0.0 && g.total_us.is_finite(), "{g:?}");
    }
    let stage_us: f64 = stats.stages.iter().map(|s| s.total_us).sum();
    assert!((m.total_us - stage_us).abs() <= 1e-6 * stage_us, "{} vs {stage_us}", m.total_us);
    let groups_us: f64 = m.groups.iter().map(|g| g.total_us).sum();
    assert!(groups_us <= m.total_us && groups_us >= 0.8 * m.total_us, "{groups_us} of {} µs", m.total_us);
}

/// A cheap batch evaluated on the serving thread (its cost known after the first batch) gives
/// the records of the pool bit for bit.
#[test]
fn cheap_batches_on_the_serving_thread_match_the_pool() {
    let (_, _server, mut client) = served("inline", None, Duration::from_secs(60));
    let h = client.load_model("null:17", "hrc", Map::new()).unwrap();
    let x = params(64, 17, 21);
    let first = client.evaluate(h.model_id, &x, 64).unwrap();
    for _ in 0..3 {
        let again = client.evaluate(h.model_id, &x, 64).unwrap();
        for (a, b) in again.records.chunks_exact(9).zip(first.records.chunks_exact(9)) {
            assert_record_bits(a, b, "inline vs pool");
        }
    }
    let mut expected = [0.0; 9];
    for (row, rec) in x.chunks_exact(17).zip(first.records.chunks_exact(9)) {
        expected.copy_from_slice(&NullModel::record(row));
        assert_record_bits(rec, &expected, "null record");
    }
}

// ---------------------------------------------------------------------------------------------
// Event loop: signals, scheduling, chunking, cancellation, per-client limits (README §6)
// ---------------------------------------------------------------------------------------------

/// `load_model` options `{"sleep_us": us}` (busy-wait per particle of `null:<d>`).
fn sleep_opts(us: u64) -> Map<String, Value> {
    let mut opts = Map::new();
    opts.insert("sleep_us".into(), json!(us));
    opts
}

/// A bare iceoryx2 eval client: sends one request and polls for its response, returning the
/// header and payload as received (the Rust client turns `cancelled` into an error and drops the
/// records).
fn bare_eval(
    svc: &str,
    header: EvalRequestHeader,
    payload: &[f64],
    wait: Duration,
) -> (EvalResponseHeader, Vec<f64>) {
    let node = test_node();
    let names = ServiceNames::new(svc);
    let eval = open_request_response::<f64, EvalRequestHeader, f64, EvalResponseHeader>(&node, &names.eval);
    let client = eval
        .client_builder()
        .initial_max_slice_len(payload.len().max(1))
        .allocation_strategy(AllocationStrategy::PowerOfTwo)
        .create()
        .unwrap();
    let mut req = client.loan_slice_uninit(payload.len()).unwrap();
    *req.user_header_mut() = header;
    let pending = req.write_from_slice(payload).send().unwrap();
    notify_request_ready(&node, &names);
    poll(wait, "eval response", || {
        pending.receive().unwrap().map(|r| (*r.user_header(), r.payload().to_vec()))
    })
}

/// Count of `status` in the `stats` reply.
fn status_count(client: &mut Client, status: BatchStatus) -> u64 {
    let stats = client.stats(false).unwrap();
    stats.batch_status.iter().filter(|s| s.code == status.code()).map(|s| s.count).sum()
}

/// Waits (up to `limit`) until the server counts one `cancelled` batch, the only batch of `n`
/// particles it got, and asserts that it stopped before the end; returns the particles evaluated.
fn assert_batch_dropped(client: &mut Client, n: u64, limit: Duration) -> u64 {
    let t = Instant::now();
    while status_count(client, BatchStatus::Cancelled) == 0 {
        assert!(t.elapsed() < limit, "the batch of the vanished client was not dropped");
        std::thread::sleep(Duration::from_millis(50));
    }
    let particles = client.stats(false).unwrap().particles;
    assert!(particles < n, "{particles} of {n} particles evaluated");
    particles
}

#[test]
fn sigcont_and_sigstop_do_not_stop_the_server_but_sigterm_does() {
    let (_, mut server, mut client) = served("sigcont", None, Duration::from_secs(10));
    let h = client.load_model("null:4", "hrc", Map::new()).unwrap();
    let model = NullModel::new(4, 0).unwrap();
    let check = |client: &mut Client, seed: u64, what: &str| {
        let x = params(16, 4, seed);
        let r = client.evaluate(h.model_id, &x, 16).unwrap_or_else(|e| panic!("after {what}: {e:?}"));
        assert_matches_in_process(&model, &x, &r.records);
    };
    server.signal("-CONT");
    std::thread::sleep(Duration::from_millis(300));
    assert!(server.child.as_mut().unwrap().try_wait().unwrap().is_none(), "server exited on SIGCONT");
    check(&mut client, 1, "SIGCONT");
    for round in 0..3 {
        server.signal("-STOP");
        std::thread::sleep(Duration::from_millis(200));
        server.signal("-CONT");
        std::thread::sleep(Duration::from_millis(200));
        check(&mut client, 2 + round, "SIGSTOP/SIGCONT");
    }
    // Other non-terminating signals iceoryx2 catches also only wake the loop.
    server.signal("-USR1");
    check(&mut client, 9, "SIGUSR1");
    assert!(!server.log_text().contains("shutting down"), "{}", server.log_text());
    // A service manager's stop: SIGTERM immediately followed by SIGCONT still stops the server.
    let pid = server.pid().to_string();
    Command::new("sh").args(["-c", &format!("kill -TERM {pid}; kill -CONT {pid}")]).status().unwrap();
    let status = server.wait_exit(Duration::from_secs(10)).expect("server exits on SIGTERM + SIGCONT");
    assert!(status.success(), "exit status {status:?}");
    assert!(server.log_text().contains("prfit-server stopped"));
}

#[test]
fn concurrent_clients_get_fair_shares() {
    const CLIENTS: usize = 8;
    let svc = Arc::new(service("fair"));
    let _server = ServerGuard::spawn(&svc, None);
    let run_for = Duration::from_secs(10);
    let start = Arc::new(std::sync::Barrier::new(CLIENTS));
    let threads: Vec<_> = (0..CLIENTS as u64)
        .map(|t| {
            let (svc, start) = (Arc::clone(&svc), Arc::clone(&start));
            std::thread::spawn(move || {
                let mut client = connect(&svc, Duration::from_secs(60));
                // 200 µs of compute per particle: 64 particles ≈ 6.4 ms on 2 threads.
                let h = client.load_model("null:17", "hrc", sleep_opts(200)).unwrap();
                let x = params(64, 17, t);
                let mut out = vec![0.0; 64 * 9];
                start.wait();
                let t0 = Instant::now();
                let mut batches = 0u64;
                while t0.elapsed() < run_for {
                    client.evaluate_into(h.model_id, &x, 64, &mut out).unwrap();
                    batches += 1;
                }
                batches
            })
        })
        .collect();
    let counts: Vec<u64> = threads.into_iter().map(|t| t.join().expect("client thread")).collect();
    let (min, max) = (*counts.iter().min().unwrap(), *counts.iter().max().unwrap());
    let ratio = min as f64 / max as f64;
    eprintln!(
        "fairness, {CLIENTS} clients × null:17 64-particle batches for {run_for:?}: {counts:?}, min/max {ratio:.3}"
    );
    assert!(ratio >= 0.5, "unfair service: batches per client {counts:?}");
}

#[test]
fn small_batch_is_not_stuck_behind_a_large_one() {
    let svc = Arc::new(service("interleave"));
    let _server = ServerGuard::spawn(&svc, None);
    let finished = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let mut big_client = connect(&svc, Duration::from_secs(60));
    // 400 particles × 2 ms on 2 threads ≈ 0.4 s.
    let slow = big_client.load_model("null:3", "hrc", sleep_opts(2_000)).unwrap();
    let (done, s) = (Arc::clone(&finished), Arc::clone(&svc));
    let small = std::thread::spawn(move || {
        let mut client = connect(&s, Duration::from_secs(60));
        let h = client.load_model("null:3", "hrc", Map::new()).unwrap();
        std::thread::sleep(Duration::from_millis(100)); // the large batch is in progress
        let x = params(4, 3, 2);
        let r = client.evaluate(h.model_id, &x, 4).unwrap();
        assert_matches_in_process(&NullModel::new(3, 0).unwrap(), &x, &r.records);
        done.fetch_add(1, std::sync::atomic::Ordering::SeqCst)
    });
    let x = params(400, 3, 1);
    let r = big_client.evaluate(slow.model_id, &x, 400).unwrap();
    let big_rank = finished.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    let small_rank = small.join().expect("small client");
    assert_matches_in_process(&NullModel::new(3, 2_000).unwrap(), &x, &r.records);
    assert_eq!((small_rank, big_rank), (0, 1), "the small batch must finish first");
}

#[test]
fn deadline_during_compute_cancels_with_the_finished_prefix() {
    let (svc, _server, mut client) = served("cancel", None, Duration::from_secs(30));
    // 200 particles × 20 ms on 2 threads: 2 s in all, in automatic chunks of 8 (4 per thread).
    let h = client.load_model("null:3", "hrc", sleep_opts(20_000)).unwrap();
    let x = params(200, 3, 7);
    let deadline = prfit_server::protocol::unix_now_ns() + 300_000_000;
    let header = EvalRequestHeader::new(5, h.model_id, 200, 3, deadline);
    let (rh, records) = bare_eval(&svc, header, &x, Duration::from_secs(30));
    assert_eq!(BatchStatus::from_code(rh.batch_status), Ok(BatchStatus::Cancelled), "{rh:?}");
    let n = rh.n_particles as usize;
    eprintln!("cancelled after {n} of 200 particles");
    assert!(n > 0 && n < 200, "finished prefix of {n} particles");
    assert_eq!((rh.batch_id, rh.record_width, records.len()), (5, 9, n * 9));
    assert_matches_in_process(&NullModel::new(3, 0).unwrap(), &x[..n * 3], &records);
    assert_eq!(status_count(&mut client, BatchStatus::Cancelled), 1);
    assert_eq!(client.stats(false).unwrap().particles, n as u64);
}

#[test]
fn batch_of_a_disconnected_client_is_dropped() {
    let (_, _server, mut client) = served("disconnect", None, Duration::from_secs(30));
    // 200 particles × 20 ms on 2 threads: 2 s in all, in automatic chunks of 8 (4 per thread).
    let h = client.load_model("null:3", "hrc", sleep_opts(20_000)).unwrap();
    client.set_deadline(Duration::from_millis(300));
    // No deadline in the header: only the disconnect (the client gives up) stops the batch.
    let e = raw_eval(&mut client, EvalRequestHeader::new(9, h.model_id, 200, 3, 0), &params(200, 3, 8))
        .unwrap_err();
    assert!(matches!(e, ClientError::Timeout(_)), "{e:?}");
    client.set_deadline(Duration::from_secs(30));
    assert_batch_dropped(&mut client, 200, Duration::from_secs(20));
    assert_eq!(status_count(&mut client, BatchStatus::Ok), 0);
}

#[test]
fn per_client_limits_answer_client_limit() {
    let svc = Arc::new(service("limits"));
    let _server = ServerGuard::spawn(&svc, Some("max_client_particles = 100\nmax_clients_per_process = 1\n"));
    let mut a = connect(&svc, Duration::from_secs(30));
    let info = a.server_info().unwrap();
    assert_eq!((info.max_client_particles, info.max_clients_per_process, info.chunk_particles), (100, 1, 0));
    let fast = a.load_model("null:2", "hrc", Map::new()).unwrap();
    assert_eq!(
        a.evaluate(fast.model_id, &params(101, 2, 1), 101).unwrap_err(),
        ClientError::Batch(BatchStatus::ClientLimit)
    );
    assert!(a.evaluate(fast.model_id, &params(100, 2, 1), 100).is_ok());

    // A second client port of this process while the first one has a batch queued.
    let slow = a.load_model("null:2", "hrc", sleep_opts(10_000)).unwrap();
    let s = Arc::clone(&svc);
    let busy = std::thread::spawn(move || {
        a.evaluate(slow.model_id, &params(100, 2, 2), 100).unwrap(); // ≈ 0.5 s
        a
    });
    std::thread::sleep(Duration::from_millis(150));
    let mut b = connect(&s, Duration::from_secs(30));
    let e = b.evaluate(fast.model_id, &params(1, 2, 3), 1).unwrap_err();
    assert_eq!(e, ClientError::Batch(BatchStatus::ClientLimit));
    let mut a = busy.join().expect("busy client");
    assert!(
        b.evaluate(fast.model_id, &params(1, 2, 3), 1).is_ok(),
        "the limit is lifted once a's batch is done"
    );
    assert_eq!(status_count(&mut a, BatchStatus::ClientLimit), 2);
}

#[test]
fn zero_particle_batch_is_ok_with_no_records() {
    let (svc, _server, mut client) = served("zero", None, Duration::from_secs(20));
    let h = client.load_model("null:5", "hrc", Map::new()).unwrap();
    let (rh, records) =
        bare_eval(&svc, EvalRequestHeader::new(3, h.model_id, 0, 5, 0), &[], Duration::from_secs(20));
    assert_eq!(BatchStatus::from_code(rh.batch_status), Ok(BatchStatus::Ok));
    assert_eq!((rh.batch_id, rh.n_particles, rh.record_width, records.len()), (3, 0, 9, 0));
}

#[test]
fn records_do_not_depend_on_the_chunk_size() {
    let model = NullModel::new(6, 0).unwrap();
    let x = params(301, 6, 11);
    for chunk in [1, 7, 0] {
        let svc = service(&format!("chunk{chunk}"));
        let _server = ServerGuard::spawn(&svc, Some(&format!("chunk_particles = {chunk}\n")));
        let mut client = connect(&svc, Duration::from_secs(30));
        let h = client.load_model("null:6", "hrc", Map::new()).unwrap();
        assert_eq!(client.server_info().unwrap().chunk_particles, chunk);
        for _ in 0..2 {
            let r = client.evaluate(h.model_id, &x, 301).unwrap();
            assert_matches_in_process(&model, &x, &r.records);
        }
    }
}

#[test]
fn control_header_with_reserved0_names_it() {
    use prfit_schema::ControlHeader;
    let (svc, _server, mut client) = served("reserved0", None, Duration::from_secs(20));
    client.ping().unwrap();
    let node = test_node();
    let names = ServiceNames::new(&svc);
    let control = open_request_response::<u8, ControlHeader, u8, ControlHeader>(&node, &names.control);
    let client = control.client_builder().initial_max_slice_len(64).create().unwrap();
    let body = br#"{"cmd":"ping"}"#;
    let mut req = client.loan_slice_uninit(body.len()).unwrap();
    *req.user_header_mut() = ControlHeader {
        protocol_version: PROTOCOL_VERSION,
        status: 0,
        request_id: 4,
        payload_len: body.len() as u32,
        reserved0: 1,
    };
    let pending = req.write_from_slice(body).send().unwrap();
    notify_request_ready(&node, &names);
    let (h, reply) = poll(Duration::from_secs(20), "control response", || {
        pending.receive().unwrap().map(|r| (*r.user_header(), r.payload().to_vec()))
    });
    assert_eq!(h.status, BatchStatus::Malformed.code());
    let v: Value = serde_json::from_slice(&reply).unwrap();
    assert_eq!(v["error"]["message"], "reserved0 is 1, must be 0", "{v}");
}

#[test]
fn batch_of_a_killed_client_is_dropped() {
    let (svc, _server, mut client) = served("killed-batch", None, Duration::from_secs(30));
    // 200 particles × 150 ms on 2 threads: 15 s if it were computed to the end.
    kill_helper_mid_request(&svc, 200);
    let done = assert_batch_dropped(&mut client, 200, Duration::from_secs(12));
    eprintln!("killed client's batch dropped after {done} particles");
}
