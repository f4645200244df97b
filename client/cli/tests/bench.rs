//! `prfit bench` in-process and against a real `prfit-server`: the JSON report has every key and
//! consistent values (ordered percentiles, positive throughput, compute share in (0, 1]), and the
//! server's stage statistics count exactly the particles sent.
//!
//! The server binary is taken from the target directory of this test (`target/<profile>/
//! prfit-server`); build it first (`cargo build -p prfit-server`).

mod support;

use std::process::Command;

use serde_json::Value;
use support::{json, prfit, start_server};

fn num(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("`{key}` missing or not a number in {v}"))
}

/// Checks one `results` entry and returns its compute share.
fn check_case(case: &Value, structure: &str, batch: u64, round_trips: u64) -> f64 {
    assert_eq!(case["structure"], structure, "{case}");
    assert_eq!(case["batch"], batch, "{case}");
    assert_eq!(case["round_trips"], round_trips, "{case}");
    assert!(case["dim"].as_u64().is_some_and(|d| d > 0) && case["warmup"].is_u64(), "{case}");
    let p = ["p50_us", "p90_us", "p99_us", "max_us"].map(|k| num(case, k));
    assert!(p[0] > 0.0 && p.windows(2).all(|w| w[0] <= w[1]), "percentiles out of order: {case}");
    let mean = num(case, "mean_us");
    assert!(p[0] / 2.0 < mean && mean <= p[3], "{case}");
    let throughput = num(case, "throughput_per_s");
    assert!(throughput > 0.0, "{case}");
    assert!((throughput - batch as f64 / (mean * 1e-6)).abs() <= 1e-9 * throughput, "{case}");
    let wall = num(case, "wall_s");
    assert!((wall - mean * 1e-6 * round_trips as f64).abs() <= 1e-9 * wall, "{case}");
    let share = num(case, "compute_share");
    assert!(share > 0.0 && share <= 1.0, "compute share {share}: {case}");
    share
}

#[test]
fn bench_in_process_reports_consistent_json() {
    let r = json(&[
        "bench",
        "--in-process",
        "--structure",
        "6-RUS:G6P4",
        "--batch",
        "4,2",
        "--repeat",
        "5",
        "--warmup",
        "1",
        "--threads",
        "1",
        "--json",
    ]);
    assert_eq!(
        (&r["mode"], &r["service"], &r["threads"]),
        (&Value::from("in-process"), &Value::Null, &1.into())
    );
    assert_eq!((&r["task"], &r["seed"]), (&Value::from("hrc"), &1.into()));
    assert!(r.get("server_stages").is_none());
    let results = r["results"].as_array().expect("results");
    assert_eq!(results.len(), 2);
    for (case, batch) in results.iter().zip([4, 2]) {
        assert_eq!(check_case(case, "6-RUS:G6P4", batch, 5), 1.0);
        assert_eq!(case["dim"], 13);
        assert_eq!(case["warmup"], 1);
    }
}

#[test]
fn bench_against_a_server_reports_round_trips_and_stages() {
    let server = start_server("null", 1);
    let (repeat, warmup, batches) = (200u64, 20u64, [64u64, 8]);
    let r = json(&[
        "bench",
        "--server",
        "--service",
        &server.service,
        "--structure",
        "null:17",
        "--batch",
        "64,8",
        "--repeat",
        &repeat.to_string(),
        "--warmup",
        &warmup.to_string(),
        "--json",
        "--stats",
    ]);
    assert_eq!(
        (&r["mode"], &r["service"], &r["threads"]),
        (&Value::from("server"), &server.service.as_str().into(), &1.into())
    );
    let results = r["results"].as_array().expect("results");
    assert_eq!(results.len(), 2);
    for (case, batch) in results.iter().zip(batches) {
        let share = check_case(case, "null:17", batch, repeat);
        assert!(share < 1.0, "the null model cannot take the whole round trip: {case}");
        assert_eq!(case["dim"], 17);
    }
    // Only this client used the server: every particle it sent ended in stage `valid`.
    let stages = r["server_stages"].as_array().expect("server_stages with --stats");
    assert_eq!(stages.len(), 1, "{stages:?}");
    let sent: u64 = batches.iter().map(|b| b * (repeat + warmup)).sum();
    assert_eq!(
        (&stages[0]["stage"], &stages[0]["code"], &stages[0]["count"]),
        (&"valid".into(), &0.into(), &sent.into())
    );
    assert!(num(&stages[0], "mean_us") >= 0.0);

    // The table, with the service from the environment and a time budget instead of a count.
    let out = Command::new(env!("CARGO_BIN_EXE_prfit"))
        .args(["bench", "--server", "--duration", "0.2", "--warmup", "5", "--stats"])
        .env("PRFIT_SERVICE", &server.service)
        .output()
        .expect("run prfit");
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    for s in ["prfit-server `", "p50", "p99", "particles/s", "compute", "null:17", "valid", "mean µs"] {
        assert!(text.contains(s), "`{s}` missing:\n{text}");
    }
}

#[test]
fn bench_rejects_null_in_process_and_reports_a_missing_server() {
    let out = prfit(&["bench", "--structure", "null:17", "--repeat", "1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--server"));

    let service = format!("prfit-bench-test-none-{}", std::process::id());
    let out = prfit(&["bench", "--server", "--service", &service, "--repeat", "1"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("prfit-server"));
}
