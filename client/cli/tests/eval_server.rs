//! `prfit eval --server` against a real `prfit-server` (docs/interfaces.md §3, §4, docs/model.md §9): the
//! JSON of the same particles is identical with and without `--server`, except `eval_us`.
//!
//! The server binary is taken from the target directory of this test (`target/<profile>/
//! prfit-server`); build it first (`cargo build --release -p prfit-server`).

mod support;

use std::process::Command;

use serde_json::Value;
use support::{json, prfit, start_server};

/// The particles with `eval_us` removed.
fn without_eval_us(mut v: Value) -> Value {
    for p in v.as_array_mut().expect("array") {
        p.as_object_mut().expect("object").remove("eval_us").expect("eval_us present");
    }
    v
}

fn csv_row(p: &[f64]) -> String {
    p.iter().map(|v| format!("{v:?}")).collect::<Vec<_>>().join(",")
}

#[test]
fn eval_through_the_server_equals_in_process() {
    let server = start_server("eval", 2);
    let service = server.service.clone();

    let layout = json(&["layout", "--structure", "6-RUS:G6P4", "--json"]);
    let bounds: Vec<(f64, f64)> = layout["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p["lower"].as_f64().unwrap(), p["upper"].as_f64().unwrap()))
        .collect();
    let inside = |t: f64| -> Vec<f64> { bounds.iter().map(|(lo, hi)| lo + t * (hi - lo)).collect() };
    let mut rows: Vec<String> = [0.5, 0.3, 0.7, 0.45].into_iter().map(|t| csv_row(&inside(t))).collect();
    let mut nan = inside(0.5);
    nan[2] = f64::NAN;
    let mut out_of_bounds = inside(0.5);
    out_of_bounds[0] = bounds[0].1 + 1.0;
    rows.extend([csv_row(&nan), csv_row(&out_of_bounds), "0.1,0.2".to_owned()]);

    let mut args = vec!["eval", "--structure", "6-RUS:G6P4", "--json"];
    for r in &rows {
        args.extend(["--params", r.as_str()]);
    }
    let local = json(&args);
    let mut remote_args = args.clone();
    remote_args.extend(["--server", "--service", service.as_str()]);
    let remote = json(&remote_args);
    assert_eq!(local.as_array().unwrap().len(), rows.len());
    let stages: Vec<&str> = remote.as_array().unwrap().iter().map(|p| p["stage"].as_str().unwrap()).collect();
    assert_eq!(stages[4..], ["invalid_input"; 3], "{stages:?}");
    assert!(remote[0]["physical"].get("link_outer_diameter").is_some());
    assert_eq!(without_eval_us(remote), without_eval_us(local));

    // The service name also comes from PRFIT_SERVICE; the readable report works too.
    let out = Command::new(env!("CARGO_BIN_EXE_prfit"))
        .args(["eval", "--structure", "6-RUS:G6P4", "--params", &rows[0], "--server"])
        .env("PRFIT_SERVICE", &service)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("1 particle"));
}

#[test]
fn eval_server_without_a_server_fails_clearly() {
    let service = format!("prfit-cli-test-none-{}", std::process::id());
    let out =
        prfit(&["eval", "--structure", "6-RUS:G6P4", "--params", "0", "--server", "--service", &service]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("prfit-server"));
}
