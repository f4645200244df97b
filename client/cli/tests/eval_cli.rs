//! End-to-end tests of `prfit layout` and `prfit eval` (docs/interfaces.md §3, docs/model.md §1.7, §5.7):
//! the binary is run with parameter and task files written to the temporary directory.

use std::collections::BTreeSet;
use std::io::Write;
use std::process::{Command, Stdio};

mod support;

use prfit_core::task::HRC_TASK_TOML;
use prfit_testkit::valid::{HRC_6_RUS_G6P4_PARAMETERS, VALID_6_RUS_G6P4};
use serde_json::Value;
use support::{TempFile, json, prfit, stderr};

/// Runs a command that must fail with exit status 2 and one line on stderr; returns that line.
fn input_error(args: &[&str]) -> String {
    let out = prfit(args);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(out.stdout.is_empty(), "{args:?}: output on failure");
    assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: one line expected: {err}");
    err
}

fn layout(structure: &str) -> Value {
    json(&["layout", "--structure", structure, "--json"])
}

fn keys(v: &Value) -> Vec<&str> {
    v.as_object().expect("object").keys().map(String::as_str).collect()
}

fn key_set(v: &Value) -> BTreeSet<&str> {
    keys(v).into_iter().collect()
}

fn set<'a>(names: &[&'a str]) -> BTreeSet<&'a str> {
    names.iter().copied().collect()
}

fn names(list: &Value) -> Vec<&str> {
    list.as_array().expect("array").iter().map(|e| e["name"].as_str().expect("name")).collect()
}

/// Bounds `(lower, upper)` of every parameter of a layout.
fn bounds(layout: &Value) -> Vec<(f64, f64)> {
    let params = layout["parameters"].as_array().unwrap();
    params.iter().map(|p| (p["lower"].as_f64().unwrap(), p["upper"].as_f64().unwrap())).collect()
}

/// A parameter vector at fraction `t` of every range, as a `--params` value.
fn inside(layout: &Value, t: f64) -> Vec<f64> {
    bounds(layout).iter().map(|(lo, hi)| lo + t * (hi - lo)).collect()
}

fn csv_row(p: &[f64]) -> String {
    p.iter().map(|v| format!("{v:?}")).collect::<Vec<_>>().join(",")
}

/// The particle objects of an eval run.
fn particles(v: &Value) -> &Vec<Value> {
    v.as_array().expect("eval --json prints an array")
}

// --- prfit layout ---------------------------------------------------------------------------

#[test]
fn layout_json_has_the_interface_keys() {
    let l = layout("6-RUS:G6P4");
    assert_eq!(
        key_set(&l),
        set(&["structure", "catalog_name", "model_id", "parameters", "objectives", "constraints", "record"])
    );
    assert_eq!(l["structure"], "6-RUS:G6P4");
    assert_eq!(l["catalog_name"], "P6RRRRRR10V6G6P4A1");
    let id = l["model_id"].as_str().unwrap();
    assert!(id.len() == 16 && id.chars().all(|c| c.is_ascii_hexdigit()), "{id}");
    for p in l["parameters"].as_array().unwrap() {
        assert_eq!(key_set(p), set(&["name", "lower", "upper", "unit", "meaning"]));
        assert!(p["lower"].as_f64().unwrap() < p["upper"].as_f64().unwrap(), "{p}");
    }
    for o in l["objectives"].as_array().unwrap() {
        assert_eq!(key_set(o), set(&["name", "direction", "unit"]));
        assert!(["min", "max"].contains(&o["direction"].as_str().unwrap()));
    }
    for c in l["constraints"].as_array().unwrap() {
        assert_eq!(key_set(c), set(&["name", "hard", "limit", "unit"]));
        assert!(c["hard"].is_boolean() && (c["limit"].is_number() || c["limit"].is_null()));
    }
    assert_eq!(names(&l["objectives"]), ["f1", "f2", "f3", "f4", "f5", "f6"]);
    let directions: Vec<&str> =
        l["objectives"].as_array().unwrap().iter().map(|o| o["direction"].as_str().unwrap()).collect();
    assert_eq!(directions, ["max", "max", "max", "min", "min", "min"]);
    assert_eq!(names(&l["constraints"]).last(), Some(&"hierarchy"));
    // The record: width and one name per value.
    let fields = l["record"]["fields"].as_array().unwrap();
    assert_eq!(l["record"]["width"].as_u64().unwrap() as usize, fields.len());
    assert_eq!(fields.len(), 4 + 2 * 6 + names(&l["constraints"]).len() + 8);
    assert_eq!(fields[..4], ["fval", "stage_code", "assembly_mode", "eval_us"]);
}

#[test]
fn layout_of_6_rus_g6p4_matches_spec_example() {
    let l = layout("6-RUS:G6P4");
    assert_eq!(names(&l["parameters"]), HRC_6_RUS_G6P4_PARAMETERS);
    // docs/model.md §1.7 HRC decision: absolute base z, base and platform radius; scale from L_ref.
    let b = bounds(&l);
    assert_eq!((b[7], b[9], b[10]), ((2.1, 3.1), (0.10, 1.00), (0.05, 0.30)));
    assert!((b[0].0 - 0.002075).abs() < 1e-12 && (b[0].1 - 6.225).abs() < 1e-12, "{:?}", b[0]);
}

#[test]
fn layout_parameter_counts_per_chain_match_spec_table() {
    // docs/model.md §1.7: n = 5 + n_DH + n_G + n_P.
    for (structure, n) in [
        ("6-RUS:G1P1", 11),
        ("6-RUS:G5P1", 12),
        ("6-RUS:G8P4", 14),
        ("6-RRRS:G1P1", 14),
        ("6-RRRS:G8P4", 17),
        ("6-RURU:G1P2", 12),
        ("6-RURU:G8P5", 15),
        ("6-RUUR:G1P1", 12),
        ("6-RUUR:G4P8", 14),
        ("6-RUUR:G8P8", 15),
        ("6-RRUU:G1P1", 13),
        ("6-RRUU:G8P4", 16),
    ] {
        let l = layout(structure);
        assert_eq!(l["parameters"].as_array().unwrap().len(), n, "{structure}");
        assert_eq!(l["structure"], structure);
    }
}

#[test]
fn catalog_names_and_task_files_are_accepted() {
    let short = layout("6-RUS:G6P4");
    let catalog = layout("P6RRRRRR10V6G6P4A1");
    assert_eq!(catalog["structure"], "6-RUS:G6P4");
    assert_eq!(catalog, short);
    let mirror = layout("6-RUS:G6P4:mirror");
    assert_eq!(mirror["structure"], "6-RUS:G6P4:mirror");
    assert_ne!(mirror["model_id"], short["model_id"]);

    // The built-in task written as a task file gives the same layout (the model id hashes the
    // task text, so it differs).
    let task = TempFile::new("toml", HRC_TASK_TOML);
    let from_file = json(&["layout", "--structure", "6-RUS:G6P4", "--task", task.path(), "--json"]);
    assert_eq!(from_file["parameters"], short["parameters"]);
    assert_eq!(from_file["objectives"], short["objectives"]);
    assert_eq!(from_file["constraints"], short["constraints"]);
}

#[test]
fn layout_errors_exit_with_status_2() {
    let err = input_error(&["layout", "--structure", "6-RUS:G42P4", "--json"]);
    assert!(err.starts_with("prfit: ") && err.contains("6-RUS:G42P4"), "{err}");
    let err = input_error(&["layout", "--structure", "nonsense"]);
    assert!(err.contains("nonsense"), "{err}");
    let err = input_error(&["layout", "--structure", "6-RUS:G6P4", "--task", "/nonexistent/task.toml"]);
    assert!(err.contains("cannot read task file"), "{err}");
    let bad = TempFile::new("toml", "[task]\nmounting = \"wall\"\n");
    let err = input_error(&["layout", "--structure", "6-RUS:G6P4", "--task", bad.path()]);
    assert!(err.contains(bad.path()) && err.contains("mounting"), "{err}");
    // A rank-deficient catalog row (docs/model.md §1.6).
    input_error(&["layout", "--structure", "6-RURU:G1P1"]);
}

#[test]
fn layout_readable_output() {
    let out = prfit(&["layout", "--structure", "6-RUS:G6P4"]);
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout);
    for s in ["P6RRRRRR10V6G6P4A1", "platform_pair_distance", "f6", "hierarchy", "model id"] {
        assert!(text.contains(s), "`{s}` missing:\n{text}");
    }
}

// --- prfit eval -----------------------------------------------------------------------------

/// Checks the docs/interfaces.md §3 object of one particle against the layout `l`.
fn assert_particle_shape(p: &Value, l: &Value) {
    assert_eq!(
        key_set(p),
        set(&["fval", "stage", "objectives", "physical", "constraints", "assembly_mode", "eval_us"]),
        "{p}"
    );
    assert!(p["fval"].is_number() && p["stage"].is_string());
    // (Key order is checked by the unit tests: `Value` sorts keys.)
    let objectives = names(&l["objectives"]);
    assert_eq!(key_set(&p["objectives"]), set(&objectives));
    let mut physical = objectives.clone();
    physical.extend(prfit_core::evaluation::model::RECORD_EXTRAS);
    assert_eq!(key_set(&p["physical"]), set(&physical));
    assert_eq!(key_set(&p["constraints"]), set(&names(&l["constraints"])));
    for group in ["objectives", "physical", "constraints"] {
        for (k, v) in p[group].as_object().unwrap() {
            assert!(v.is_number() || v.is_null(), "{group}.{k} = {v}");
        }
    }
    assert!(p["assembly_mode"].is_null() || p["assembly_mode"].is_u64(), "{p}");
    assert!(p["eval_us"].as_f64().is_some_and(|t| t >= 0.0), "{p}");
}

fn assert_invalid_input(p: &Value) {
    assert_eq!(p["stage"], "invalid_input", "{p}");
    assert_eq!(p["fval"].as_f64(), Some(1e14), "{p}");
    for v in p["objectives"].as_object().unwrap().values() {
        assert_eq!(v.as_f64(), Some(1e14), "{p}");
    }
    assert!(p["physical"].as_object().unwrap().values().all(Value::is_null), "{p}");
    assert!(p["assembly_mode"].is_null());
}

#[test]
fn eval_json_shape_and_negative_params() {
    let l = layout("6-RUS:G6P4");
    // Leg lengths in the lower half of [-1, 1]: the first value of the list is negative.
    let mut p = inside(&l, 0.5);
    p[1] = -0.4;
    let row = csv_row(&p);
    let mut negative_first = p.clone();
    negative_first.rotate_left(1);
    let v = json(&["eval", "--structure", "6-RUS:G6P4", "--params", &row, "--json"]);
    assert_eq!(particles(&v).len(), 1);
    let first = &particles(&v)[0];
    assert_particle_shape(first, &l);
    assert_ne!(first["stage"], "invalid_input", "an in-bounds vector: {first}");

    // `--params -x,...` and `--params=-x,...` (the rotated vector is out of bounds, but parses).
    let rotated = csv_row(&negative_first);
    assert!(rotated.starts_with('-'));
    let v = json(&["eval", "--structure", "6-RUS:G6P4", "--params", &rotated, "--json"]);
    assert_particle_shape(&particles(&v)[0], &l);
    let eq = format!("--params={rotated}");
    let v2 = json(&["eval", "--structure", "6-RUS:G6P4", &eq, "--json"]);
    assert_eq!(particles(&v2)[0]["stage"], particles(&v)[0]["stage"]);

    // Repeated --params: one particle each, in order.
    let v = json(&["eval", "--structure", "6-RUS:G6P4", "--params", &row, "--params", "1,2", "--json"]);
    assert_eq!(particles(&v).len(), 2);
    assert_eq!(particles(&v)[0]["fval"], first["fval"]);
    assert_invalid_input(&particles(&v)[1]);
}

#[test]
fn invalid_particles_are_invalid_input_results() {
    let l = layout("6-RRUU:G8P4");
    let d = bounds(&l).len();
    let good = inside(&l, 0.3);
    let with = |k: usize, v: &str| {
        let mut cells: Vec<String> = good.iter().map(|x| format!("{x:?}")).collect();
        cells[k] = v.to_owned();
        cells.join(",")
    };
    let (lo, hi) = bounds(&l)[2];
    let rows = [
        with(0, "nan"),
        with(d - 1, "inf"),
        with(3, "-inf"),
        with(4, "NaN"),
        with(2, &format!("{:?}", hi + 1e-3 * (hi - lo))), // beyond the clamping tolerance
        with(2, &format!("{:?}", lo - 0.5)),
        csv_row(&good[..d - 1]),           // too short
        format!("{},0.5", csv_row(&good)), // too long
        "0".to_owned(),
    ];
    let csv = TempFile::new("csv", &(rows.join("\n") + "\n"));
    let v = json(&["eval", "--structure", "6-RRUU:G8P4", "--params-file", csv.path(), "--json"]);
    assert_eq!(particles(&v).len(), rows.len());
    for p in particles(&v) {
        assert_particle_shape(p, &l);
        assert_invalid_input(p);
    }
    // The same through --params.
    let v = json(&["eval", "--structure", "6-RRUU:G8P4", "--params", &with(5, "-inf"), "--json"]);
    assert_invalid_input(&particles(&v)[0]);
    // Excursions within 1e-9·(ub − lb) are clamped, not rejected (docs/model.md §1.7).
    let v =
        json(&["eval", "--structure", "6-RRUU:G8P4", "--params", &with(2, &format!("{:?}", hi)), "--json"]);
    assert_ne!(particles(&v)[0]["stage"], "invalid_input");
}

#[test]
fn csv_rows_keep_their_order_and_threads_do_not_change_results() {
    let l = layout("6-RUS:G6P4");
    let rows: Vec<String> = [0.1, 0.35, 0.5, 0.65, 0.9].iter().map(|&t| csv_row(&inside(&l, t))).collect();
    let text = format!("{}\n\n{}\r\n{}\n{}\n1,2,3\n{}", rows[0], rows[1], rows[2], rows[3], rows[4]);
    let csv = TempFile::new("csv", &text);
    let run = |threads: &str| {
        let v = json(&[
            "eval",
            "--structure",
            "6-RUS:G6P4",
            "--params-file",
            csv.path(),
            "--threads",
            threads,
            "--json",
        ]);
        let mut list = particles(&v).clone();
        for p in &mut list {
            assert_particle_shape(p, &l);
            p["eval_us"] = Value::Null;
        }
        list
    };
    let one = run("1");
    assert_eq!(one.len(), 6);
    assert_invalid_input(&one[4]);
    assert_eq!(run("2"), one);
    // Row k of the file is particle k of a single-row run.
    let single = json(&["eval", "--structure", "6-RUS:G6P4", "--params", &rows[2], "--json"]);
    let mut single = particles(&single)[0].clone();
    single["eval_us"] = Value::Null;
    assert_eq!(single, one[2]);
}

#[test]
fn params_file_from_stdin() {
    let l = layout("6-RUS:G6P4");
    let mut child = Command::new(env!("CARGO_BIN_EXE_prfit"))
        .args(["eval", "--structure", "6-RUS:G6P4", "--params-file", "-", "--json"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("run prfit");
    let input = format!("{}\nnan\n", csv_row(&inside(&l, 0.5)));
    child.stdin.take().unwrap().write_all(input.as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(0));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(particles(&v).len(), 2);
    assert_invalid_input(&particles(&v)[1]);
}

#[test]
fn csv_and_usage_errors_exit_with_status_2() {
    let csv = TempFile::new("csv", "0.5,0.5\nscale,leg_a2\n");
    let err = input_error(&["eval", "--structure", "6-RUS:G6P4", "--params-file", csv.path()]);
    assert!(err.contains(&format!("{}: line 2: value 1 (`scale`) is not a number", csv.path())), "{err}");
    let csv = TempFile::new("csv", "0.5,,0.5\n");
    let err = input_error(&["eval", "--structure", "6-RUS:G6P4", "--params-file", csv.path()]);
    assert!(err.contains("line 1: value 2"), "{err}");
    let err = input_error(&["eval", "--structure", "6-RUS:G6P4", "--params-file", "/nonexistent.csv"]);
    assert!(err.contains("cannot read parameter file"), "{err}");
    // A usage error (clap prints the usage too).
    let out = prfit(&["eval", "--structure", "6-RUS:G6P4", "--params", "0.5,x"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("value 2 (`x`) is not a number"), "{}", stderr(&out));
    // Unknown structure, bad task, missing or conflicting particle sources, zero threads.
    let err = input_error(&["eval", "--structure", "6-XYZ:G6P4", "--params", "1"]);
    assert!(err.contains("6-XYZ:G6P4"), "{err}");
    input_error(&["eval", "--structure", "6-RUS:G6P4", "--task", "/nonexistent.toml", "--params", "1"]);
    let out = prfit(&["eval", "--structure", "6-RUS:G6P4"]);
    assert_eq!(out.status.code(), Some(2));
    let out = prfit(&["eval", "--structure", "6-RUS:G6P4", "--params", "1", "--params-file", csv.path()]);
    assert_eq!(out.status.code(), Some(2));
    let out = prfit(&["eval", "--structure", "6-RUS:G6P4", "--params", "1", "--threads", "0"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn empty_params_file_gives_an_empty_array() {
    let csv = TempFile::new("csv", "\n\n");
    let v = json(&["eval", "--structure", "6-RUS:G6P4", "--params-file", csv.path(), "--json"]);
    assert_eq!(v, serde_json::json!([]));
}

#[test]
fn eval_readable_output_and_help() {
    let out = prfit(&["eval", "--structure", "P6RRRRRR10V6G6P4A1", "--params", "nan"]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    for s in ["6-RUS:G6P4", "invalid_input", "normalized objectives", "f6"] {
        assert!(text.contains(s), "`{s}` missing:\n{text}");
    }
    let out = prfit(&["eval", "--help"]);
    let help = String::from_utf8_lossy(&out.stdout);
    for s in ["Exit status:", "--params-file", "--params", "--threads", "--task", "--json"] {
        assert!(help.contains(s), "`{s}` missing:\n{help}");
    }
}

#[test]
fn valid_particle_with_and_without_detail() {
    let l = layout("6-RUS:G6P4");
    let params: Vec<String> = VALID_6_RUS_G6P4.iter().map(|v| format!("{v:?}")).collect();
    let params = params.join(",");
    let run = |extra: &[&str]| {
        let mut args = vec!["eval", "--structure", "6-RUS:G6P4", "--params", &params, "--json"];
        args.extend(extra);
        let v = json(&args);
        assert_eq!(particles(&v).len(), 1);
        particles(&v)[0].clone()
    };
    let plain = run(&[]);
    assert_particle_shape(&plain, &l);
    assert_eq!(plain["stage"], "valid", "{plain}");
    let fval = plain["fval"].as_f64().unwrap();
    assert!((0.0..1e3).contains(&fval), "{fval}");
    assert!(plain["assembly_mode"].is_u64());
    for name in ["f1", "f2", "f3", "f4", "f5", "f6"] {
        assert!(plain["physical"][name].is_number(), "{name}: {plain}");
        let norm = plain["objectives"][name].as_f64().unwrap();
        assert!((0.0..1e3).contains(&norm), "{name} = {norm}");
    }
    assert_eq!(plain["constraints"]["hierarchy"], -1.0);

    let mut detailed = run(&["--detail"]);
    let detail = detailed.as_object_mut().unwrap().remove("detail").expect("detail key");
    let samples = detail.as_array().unwrap();
    assert!(samples.len() > 10, "{} samples", samples.len());
    for (k, s) in samples.iter().enumerate() {
        assert_eq!(key_set(s), set(&["t", "x", "q", "tau"]));
        let t = s["t"].as_f64().unwrap();
        assert!((t - 0.01 * k as f64).abs() < 1e-9, "sample {k}: t = {t}");
        assert_eq!(s["x"].as_array().unwrap().len(), 6);
        assert_eq!(s["tau"].as_array().unwrap().len(), 6);
        let q = s["q"].as_array().unwrap();
        assert!(q.len() == 6 && q.iter().all(|leg| leg.as_array().unwrap().len() == 6));
    }
    // Same evaluation with or without detail.
    let mut plain = plain;
    plain["eval_us"] = Value::Null;
    detailed["eval_us"] = Value::Null;
    assert_eq!(detailed, plain);
}
