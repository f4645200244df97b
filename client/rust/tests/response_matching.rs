//! Responses are matched to their request (schema/README.md §6), against a real `prfit-server`
//! and real client processes: a client that is killed or times out while the server computes
//! leaves a pending response behind, which iceoryx2 delivers to the next client taking the same
//! connection slot. The next client must discard it (random ids, checked echo) and return exactly
//! its own records, equal to the in-process evaluation of `prfit-core` except `eval_us`.
//!
//! Binaries: the server from the target directory of this test (`target/<profile>/prfit-server`,
//! build it first with `cargo build --release -p prfit-server`) and the example `eval_loop` of this
//! crate, which `cargo test` builds before it runs the tests.
//! The real structure `6-RUS:G6P4` is used throughout (no `null:` model, so no `--null-model`).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use prfit_client::{Client, ClientError};
use prfit_core::evaluation::{Model, Workspace, evaluate_record};
use prfit_core::task::Task;
use prfit_schema::{EvalRequestHeader, RecordLayout};
use prfit_testkit::server::{ServerProcess, profile_dir};
use prfit_testkit::valid::VALID;

const STRUCTURE: &str = "6-RUS:G6P4";
/// Particles of the batch left behind by the killed / timed-out client (valid ones: slow).
const ORPHAN_PARTICLES: usize = 256;
/// Particles the next client evaluates.
const OWN_PARTICLES: usize = 64;
/// Pause between "the client is about to send" and killing it: the request is on its way.
const SEND_GRACE: Duration = Duration::from_millis(400);

/// The example `eval_loop` of this package. `cargo test` builds a package's examples before it
/// runs its tests, with the same features as the test itself, so the binary is never stale here;
/// building it from inside the test would resolve other features and rebuild the dependencies.
fn eval_loop_binary() -> &'static Path {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let path = profile_dir().join("examples").join(format!("eval_loop{}", std::env::consts::EXE_SUFFIX));
        assert!(
            path.is_file(),
            "{} missing: run this test through `cargo test -p prfit-client`, which builds the examples",
            path.display()
        );
        path
    })
}

/// How the server evaluates the abandoned batch.
#[derive(Clone, Copy)]
enum Chunking {
    /// The whole batch as one chunk on a pool of one worker, which the serving thread evaluates
    /// itself: the server notices no disconnect before the batch is done, serves the next
    /// client's request only after it and sends the orphaned response first, as a server
    /// without chunking does. This is the case the client's checks must catch.
    Whole,
    /// The server's automatic chunks: it checks between chunks whether the client is still
    /// connected and drops an abandoned batch; an orphan reaches a client only by a race.
    Automatic,
}

/// A server on a unique service, with the model compiled.
struct Server(ServerProcess);

impl Server {
    fn start(tag: &str, chunking: Chunking) -> Self {
        let service = format!("prfit-match-{tag}-{}", std::process::id());
        let config = std::env::temp_dir().join(format!("{service}.toml"));
        let (chunk, threads) = match chunking {
            Chunking::Whole => (1 << 20, "1"),
            Chunking::Automatic => (0, "2"),
        };
        std::fs::write(&config, format!("chunk_particles = {chunk}\n")).expect("server config");
        let config = config.display().to_string();
        let server = Self(ServerProcess::spawn(service, &["--threads", threads, "--config", &config]));
        // Wait until it serves and compile the model once, outside the scenarios.
        server
            .client(Duration::from_secs(60))
            .load_model(STRUCTURE, "hrc", Default::default())
            .expect("load");
        server
    }

    /// Batches the server stopped because their client disconnected or their deadline passed
    /// (`stats` status `cancelled`).
    fn cancelled_batches(&self) -> u64 {
        let stats = self.client(Duration::from_secs(30)).stats(false).expect("stats");
        stats.batch_status.iter().filter(|s| s.status == "cancelled").map(|s| s.count).sum()
    }

    fn service(&self) -> &str {
        &self.0.service
    }

    fn client(&self, deadline: Duration) -> Client {
        Client::builder()
            .service(self.service())
            .deadline(deadline)
            .connect_timeout(Duration::from_secs(30))
            .connect()
            .expect("connect")
    }
}

/// The valid particles of [`STRUCTURE`], cycled to `n` rows.
fn valid_rows(n: usize) -> Vec<Vec<f64>> {
    let set = VALID.iter().find(|s| s.structure == STRUCTURE).expect("valid particles of 6-RUS:G6P4");
    (0..n).map(|i| set.particles[i % set.particles.len()].to_vec()).collect()
}

/// `n` rows of client `k`: the valid particles perturbed by ±0.05 steps (pattern shifted by `k`):
/// a mix of stages, among them out-of-range rows (`invalid_input`) and some still valid.
fn own_rows(k: usize, n: usize) -> Vec<Vec<f64>> {
    valid_rows(n)
        .into_iter()
        .enumerate()
        .map(|(i, row)| {
            row.iter().enumerate().map(|(j, v)| v + 0.05 * (((i * 7 + j * 3 + k) % 5) as f64 - 2.0)).collect()
        })
        .collect()
}

/// In-process records of `rows` (prfit-core's record writer, the server's bit for bit except
/// `eval_us`); also checks that they cannot be mistaken for the orphan's all-valid records.
fn reference(rows: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let model = Model::compile(STRUCTURE, Task::hrc(), "hrc").expect("admitted structure");
    let mut ws = Workspace::new(&model);
    let width = model.record().width();
    let records: Vec<Vec<f64>> = rows
        .iter()
        .map(|row| {
            let mut out = vec![0.0; width];
            evaluate_record(&model, row, &mut ws, &mut out);
            out
        })
        .collect();
    assert!(
        records.iter().any(|r| r[RecordLayout::STAGE_CODE] != 0.0),
        "test data: some rows must be invalid"
    );
    records
}

/// Records of client 0 ([`own_rows`]`(0, OWN_PARTICLES)`), computed once.
fn own_reference() -> &'static [Vec<f64>] {
    static REF: OnceLock<Vec<Vec<f64>>> = OnceLock::new();
    REF.get_or_init(|| reference(&own_rows(0, OWN_PARTICLES)))
}

/// `got` equals `want` bit for bit except `eval_us`.
fn assert_same_records(got: &[Vec<f64>], want: &[Vec<f64>], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: number of records");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert_eq!(g.len(), w.len(), "{what}: width of record {i}");
        for (k, (a, b)) in g.iter().zip(w).enumerate() {
            if k != RecordLayout::EVAL_US {
                assert_eq!(a.to_bits(), b.to_bits(), "{what}: record {i} entry {k}: {a} vs {b}");
            }
        }
    }
}

fn write_csv(path: &Path, rows: &[Vec<f64>]) {
    let text: String = rows
        .iter()
        .map(|r| r.iter().map(|v| format!("{v:?}")).collect::<Vec<_>>().join(",") + "\n")
        .collect();
    std::fs::write(path, text).expect("write CSV");
}

/// A fresh scratch directory of one test.
fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("prfit-match-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch directory");
    dir
}

/// `eval_loop` on `service` with one batch of all rows of `csv`, plus `extra` arguments.
fn eval_loop(service: &str, csv: &Path, batch: usize, extra: &[&str]) -> Command {
    let mut cmd = Command::new(eval_loop_binary());
    cmd.args(["--service", service, "--batch", &batch.to_string()])
        .args(extra)
        .arg(format!("{STRUCTURE}={}", csv.display()));
    cmd
}

/// Records and discarded-response count of an `eval_loop --discarded` run.
fn parse_output(out: &Output) -> (Vec<Vec<f64>>, u64) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "eval_loop failed: {stderr}");
    let text = String::from_utf8(out.stdout.clone()).expect("UTF-8 output");
    let mut records = Vec::new();
    let mut discarded = None;
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        if let Some(n) = line.strip_prefix("discarded ") {
            discarded = Some(n.parse().expect("discarded count"));
            continue;
        }
        let bits = line.split_whitespace().skip(3);
        records.push(bits.map(|b| f64::from_bits(u64::from_str_radix(b, 16).expect("hex"))).collect());
    }
    (records, discarded.expect("discarded line"))
}

/// The next client after an abandoned batch: a new process on the same server evaluating
/// [`own_rows`]; it must get exactly its records and, if `orphan_expected`, must have discarded
/// the orphan.
fn next_client_gets_its_own_records(server: &Server, dir: &Path, orphan_expected: bool) {
    let csv = dir.join("own.csv");
    write_csv(&csv, &own_rows(0, OWN_PARTICLES));
    let out =
        eval_loop(server.service(), &csv, OWN_PARTICLES, &["--discarded"]).output().expect("run eval_loop");
    let (records, discarded) = parse_output(&out);
    assert_same_records(&records, own_reference(), "next client");
    assert!(
        !orphan_expected || discarded >= 1,
        "the orphaned response must have reached the next client and been discarded"
    );
}

/// Starts a client process sending [`ORPHAN_PARTICLES`] valid particles in one batch; returns
/// once it is about to send (its `--ready` file exists) plus [`SEND_GRACE`].
fn start_long_batch(server: &Server, dir: &Path, extra: &[&str]) -> Child {
    let csv = dir.join("valid.csv");
    write_csv(&csv, &valid_rows(ORPHAN_PARTICLES));
    let ready = dir.join("ready");
    let ready_arg = ready.display().to_string();
    let mut args = vec!["--ready", ready_arg.as_str()];
    args.extend_from_slice(extra);
    let mut child = eval_loop(server.service(), &csv, ORPHAN_PARTICLES, &args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn eval_loop");
    let since = Instant::now();
    while !ready.exists() {
        assert!(since.elapsed() < Duration::from_secs(60), "the first client did not get ready");
        assert!(child.try_wait().expect("poll").is_none(), "the first client exited before sending");
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(SEND_GRACE);
    child
}

fn killed_client_leaves_no_records_behind(signal: &str) {
    let tag = signal.trim_start_matches('-').to_lowercase();
    let server = Server::start(&tag, Chunking::Whole);
    let dir = scratch(&tag);
    let mut first = start_long_batch(&server, &dir, &[]);
    let status = Command::new("kill").args([signal, &first.id().to_string()]).status().expect("kill");
    assert!(status.success(), "kill {signal}");
    let exit = first.wait().expect("reap the first client");
    assert!(!exit.success(), "the first client was killed ({exit:?})");
    next_client_gets_its_own_records(&server, &dir, true);
}

#[test]
fn orphan_of_a_sigkilled_client_is_discarded() {
    killed_client_leaves_no_records_behind("-KILL");
}

#[test]
fn orphan_of_a_sigtermed_client_is_discarded() {
    killed_client_leaves_no_records_behind("-TERM");
}

#[test]
fn orphan_of_a_timed_out_client_is_discarded() {
    let server = Server::start("timeout", Chunking::Whole);
    let dir = scratch("timeout");
    let first = start_long_batch(&server, &dir, &["--deadline", "0.2"]);
    let out = first.wait_with_output().expect("reap the first client");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "the first client must fail: {stderr}");
    assert!(stderr.contains("deadline") || stderr.contains("cancelled"), "time-out expected: {stderr}");
    // The server checks the deadline before every particle: it answers the batch `cancelled` at
    // its deadline, about when the client gives up, so the answer is dropped or (if it comes
    // late) discarded by the next client; either way that client gets exactly its own records.
    next_client_gets_its_own_records(&server, &dir, false);
}

/// Clients connect and disconnect in sequence on one server with its automatic chunking, each
/// taking the connection slot of the one before; every second one abandons a batch of
/// [`SLOT_ORPHAN`] valid particles after 100 ms (a request without server-side deadline). The
/// others get exactly their own records, and the abandoned batches were seen: dropped by the
/// server (client gone between chunks) or their responses discarded by a later client.
#[test]
fn clients_reusing_a_connection_slot_get_their_own_records() {
    const CLIENTS: usize = 8;
    const SLOT_ORPHAN: usize = 32;
    const N: usize = 16;
    let server = Server::start("reuse", Chunking::Automatic);
    let (mut discarded, mut abandoned) = (0, 0);
    for k in 0..CLIENTS {
        let mut client = server.client(Duration::from_secs(120));
        let model = client.load_model(STRUCTURE, "hrc", Default::default()).expect("load_model");
        if k % 2 == 1 {
            client.set_deadline(Duration::from_millis(100));
            let x = valid_rows(SLOT_ORPHAN).concat();
            let header = EvalRequestHeader::new(1, model.model_id, SLOT_ORPHAN as u32, model.dim as u32, 0);
            let e = client.send_eval(header, &x, &mut |_, _| Ok(())).expect_err("deadline");
            assert!(matches!(e, ClientError::Timeout(_)), "client {k}: {e:?}");
            abandoned += 1;
        } else {
            let rows = own_rows(k, N);
            let result = client.evaluate(model.model_id, &rows.concat(), N).expect("evaluate");
            let got: Vec<Vec<f64>> =
                result.records.chunks(result.info.layout.width()).map(<[f64]>::to_vec).collect();
            assert_same_records(&got, &reference(&rows), &format!("client {k}"));
        }
        discarded += client.discarded_responses();
    }
    let dropped = server.cancelled_batches();
    assert!(
        abandoned > 0 && discarded + dropped >= 1,
        "{abandoned} abandoned batches: {dropped} dropped by the server, {discarded} responses discarded"
    );
}
