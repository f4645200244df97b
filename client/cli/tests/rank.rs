//! The numeric rank check at model compilation (docs/model.md §1.6) end to end: `6-RURU:G5P1`, the one
//! catalog row of unknown rank, is rank-deficient, so `prfit layout` and `prfit eval` refuse it
//! with exit status 2 naming the reason, `prfit synth` neither selects nor runs it, and a real
//! `prfit-server` answers `load_model` with `model_error` and does not list it.

mod support;

use std::time::Duration;

use prfit_client::{Client, ClientError};
use prfit_synth::run::{DEFAULT_STRUCTURES, SynthTask, resolve_structures};
use serde_json::{Map, json};
use support::{prfit, start_server};

/// The row of unknown rank and its catalog name.
const G5P1: &str = "6-RURU:G5P1";
const G5P1_CATALOG: &str = "P6RRRRRR5V2G5P1A1";

/// The beginning of the refusal (`ModelError::RankDeficient` of `prfit-core`).
const REFUSAL: &str = "structure 6-RURU:G5P1 (P6RRRRRR5V2G5P1A1) is rank-deficient (numeric rank check";

/// Runs a command that must fail with exit status 2, no output and one line on stderr; returns
/// that line.
fn input_error(args: &[&str]) -> String {
    let out = prfit(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    let (code, lines) = (out.status.code(), err.trim_end().lines().count());
    assert!(
        code == Some(2) && out.stdout.is_empty() && lines == 1,
        "{args:?}: {code:?}, {lines} lines: {err}"
    );
    err
}

#[test]
fn layout_and_eval_refuse_the_rank_deficient_row_with_exit_status_2() {
    // A vector of the admitted G5P5 row's length: G5P1 is refused before its parameters count.
    let params = vec!["0.5"; 14].join(",");
    for name in [G5P1, G5P1_CATALOG] {
        for args in [
            vec!["layout", "--structure", name],
            vec!["layout", "--structure", name, "--json"],
            vec!["eval", "--structure", name, "--params", &params],
            vec!["eval", "--structure", name, "--params", &params, "--json"],
        ] {
            let err = input_error(&args);
            assert!(err.starts_with(&format!("prfit: {REFUSAL}")), "{args:?}: {err}");
            assert!(err.contains("all 5 converged designs"), "{args:?}: {err}");
        }
    }
    // The same couplings' neighbour of known full rank compiles.
    let out = prfit(&["layout", "--structure", "6-RURU:G5P5"]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn synth_selects_only_admitted_rows_and_refuses_the_row_by_name() {
    let hrc = SynthTask::hrc();
    let ruru = resolve_structures(Some("6-RURU"), false, &hrc).unwrap();
    assert_eq!(ruru.len(), 36, "the 37 catalog-admitted rows minus G5P1: {ruru:?}");
    let full = resolve_structures(None, true, &hrc).unwrap();
    assert_eq!(full.len(), 18 + 16 + 36 + 63 + 63);
    let defaults = resolve_structures(None, false, &hrc).unwrap();
    assert_eq!(defaults, DEFAULT_STRUCTURES);
    for list in [&ruru, &full, &defaults] {
        assert!(!list.iter().any(|n| n == G5P1 || n == G5P1_CATALOG), "{list:?}");
    }
    let out = std::env::temp_dir().join(format!("prfit-rank-synth-{}", std::process::id()));
    let err = input_error(&[
        "synth",
        "--structures",
        G5P1,
        "--in-process",
        "--particles",
        "1",
        "--iterations",
        "0",
        "-q",
        "--out",
        out.to_str().expect("UTF-8 temp path"),
    ]);
    let _ = std::fs::remove_dir_all(&out);
    assert!(err.contains(REFUSAL), "{err}");
}

#[test]
fn server_answers_model_error_and_does_not_list_the_row() {
    let server = start_server("rank", 1);
    let mut client = Client::builder()
        .service(&server.service)
        .deadline(Duration::from_secs(60))
        .connect_timeout(Duration::from_secs(30))
        .connect()
        .expect("connect");
    for name in [G5P1, G5P1_CATALOG] {
        match client.load_model(name, "hrc", Map::new()) {
            Err(ClientError::Command(body)) => {
                assert_eq!((body.code, body.status.as_str()), (-10, "model_error"), "{body:?}");
                assert!(body.message.contains(REFUSAL), "{}", body.message);
            }
            other => panic!("{name}: {other:?}"),
        }
    }
    let reply = client.control(&json!({"cmd": "list_structures"})).expect("list_structures");
    let names: Vec<&str> =
        reply["structures"].as_array().expect("structures").iter().filter_map(|v| v.as_str()).collect();
    assert!(!names.contains(&G5P1), "{names:?}");
    assert!(names.contains(&"6-RURU:G5P5") && names.contains(&"6-RUS:G6P4"), "{names:?}");
    // The server keeps serving: an admitted row loads afterwards.
    let model = client.load_model("6-RURU:G5P5", "hrc", Map::new()).expect("load an admitted row");
    assert_eq!(model.dim, 14);
}
