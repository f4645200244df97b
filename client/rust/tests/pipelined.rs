//! Pipelined requests (`Client::submit`, `poll`, `wait`) against a real `prfit-server`: two
//! batches in flight on one client get their own records, in whichever order they are collected,
//! and a deadline that passes inside a chunk returns the finished prefix with status `cancelled`.
//!
//! The server binary comes from this test's target directory (`target/<profile>/prfit-server`;
//! build it first with `cargo build --release -p prfit-server`).

use std::time::{Duration, Instant};

use prfit_client::{Client, ClientError, MAX_IN_FLIGHT};
use prfit_schema::RecordLayout;
use prfit_server::NullModel;
use prfit_testkit::server::ServerProcess;
use serde_json::{Map, Value, json};

/// A `--null-model` server on one worker thread with `config` (TOML text).
fn server(tag: &str, config: &str) -> ServerProcess {
    let service = format!("prfit-pipelined-{tag}-{}", std::process::id());
    let path = std::env::temp_dir().join(format!("{service}.toml"));
    std::fs::write(&path, config).expect("server config");
    ServerProcess::spawn(
        service,
        &["--null-model", "--threads", "1", "--config", &path.display().to_string()],
    )
}

fn client(server: &ServerProcess, deadline: Duration) -> Client {
    Client::builder().service(server.service.clone()).deadline(deadline).connect().expect("connect")
}

fn sleep_option(us: u64) -> Map<String, Value> {
    json!({ "sleep_us": us }).as_object().unwrap().clone()
}

/// `n` rows of `null:3`, distinct per `seed`.
fn rows(seed: usize, n: usize) -> Vec<f64> {
    (0..n * 3).map(|i| ((seed * 1000 + i) as f64 * 0.37).sin()).collect()
}

/// Every record entry of `records` but `eval_us` equals the `null:3` formula of `x`, bit for bit.
fn assert_null_records(x: &[f64], records: &[f64], what: &str) {
    let w = 9;
    assert_eq!(records.len() / w, x.len() / 3, "{what}: record count");
    for (row, rec) in x.chunks_exact(3).zip(records.chunks_exact(w)) {
        let want = NullModel::record(row);
        for k in (0..w).filter(|&k| k != RecordLayout::EVAL_US) {
            assert_eq!(rec[k].to_bits(), want[k].to_bits(), "{what}: entry {k} of {row:?}");
        }
    }
}

#[test]
fn two_batches_in_flight_get_their_own_records() {
    let server = server("two", "");
    let mut c = client(&server, Duration::from_secs(30));
    // 2 ms per particle: the first batch is still being evaluated when the second arrives.
    let model = c.load_model("null:3", "hrc", sleep_option(2000)).unwrap();
    let (xa, xb) = (rows(1, 40), rows(2, 7));
    let a = c.submit(model.model_id, &xa, 40).unwrap();
    let b = c.submit(model.model_id, &xb, 7).unwrap();
    assert_ne!(a.batch_id(), b.batch_id());
    assert_eq!(c.in_flight(), MAX_IN_FLIGHT);
    let third = c.submit(model.model_id, &xb, 7).unwrap_err();
    assert!(matches!(third, ClientError::InvalidArgument(_)), "{third:?}");

    // Collected out of order: the second first, by polling; then the first, blocking.
    let t = Instant::now();
    let rb = loop {
        if let Some(r) = c.poll(&b).unwrap() {
            break r;
        }
        assert!(t.elapsed() < Duration::from_secs(20), "second batch never arrived");
        std::thread::sleep(Duration::from_millis(1));
    };
    assert_eq!(rb.info.n_particles, 7);
    assert_null_records(&xb, &rb.records, "second batch");
    assert_eq!(c.in_flight(), 1);
    let ra = c.wait(a).unwrap();
    assert_eq!(ra.info.n_particles, 40);
    assert_null_records(&xa, &ra.records, "first batch");
    assert_eq!(c.in_flight(), 0);

    // A collected ticket is gone; a blocking call works again beside a submitted batch.
    let e = c.poll(&b).unwrap_err();
    assert!(matches!(e, ClientError::InvalidArgument(_)), "{e:?}");
    let p = c.submit(model.model_id, &xa[..6], 2).unwrap();
    let direct = c.evaluate(model.model_id, &xb[..3], 1).unwrap();
    assert_null_records(&xb[..3], &direct.records, "blocking call beside a pending one");
    assert_null_records(&xa[..6], &c.wait(p).unwrap().records, "pending beside a blocking call");
}

#[test]
fn a_deadline_inside_a_chunk_returns_the_finished_prefix() {
    // The whole batch is one chunk: only the check before every particle can stop it.
    let server = server("deadline", "chunk_particles = 1000\n");
    let mut c = client(&server, Duration::from_secs(30));
    let model = c.load_model("null:3", "hrc", sleep_option(5000)).unwrap();
    // 100 particles of 5 ms (0.5 s); the server deadline is 0.27 s (0.3 s less the reserve).
    c.set_deadline(Duration::from_millis(300));
    let x = rows(3, 100);
    let mut out = vec![f64::NAN; 100 * 9];
    let e = c.evaluate_into(model.model_id, &x, 100, &mut out).unwrap_err();
    let ClientError::Cancelled { finished, requested } = e else { panic!("expected cancelled, got {e:?}") };
    assert_eq!(requested, 100);
    assert!(finished > 0 && finished < 100, "a prefix: {finished}");
    assert_null_records(&x[..finished * 3], &out[..finished * 9], "finished prefix");
    assert!(out[finished * 9..].iter().all(|v| v.is_nan()), "nothing written past the prefix");

    // Through submit/wait the status is the same.
    let p = c.submit(model.model_id, &x, 100).unwrap();
    let e = c.wait(p).unwrap_err();
    assert!(matches!(e, ClientError::Cancelled { requested: 100, .. }), "{e:?}");
}
