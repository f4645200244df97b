//! The `prfit` binary on inputs that used to confuse: thread counts above the cores, zero
//! counts, parameter CSVs with a byte-order mark, comments or a header row, particles that are
//! `invalid_input` by their values, a reader that goes away, imprecise structure names, and
//! `prfit synth` attaching to a running server without needing the server binary.
//!
//! The synth test needs the server binary (`cargo build --release -p prfit-server`).

mod support;

use std::io::{Read, Write};
use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

use prfit_core::task::HRC_TASK_TOML;
use prfit_testkit::server::{output_within, spawn_captured, wait_within};
use serde_json::Value;
use support::{json, json_and_stderr, prfit, start_server};

const STRUCTURE: &str = "6-RUS:G6P4";

/// A fresh directory in the temporary directory, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("prfit-cli-robustness-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temporary directory");
        TempDir(dir)
    }

    /// Writes `contents` to the file `name` in it and returns its path.
    fn file(&self, name: &str, contents: &str) -> String {
        let path = self.0.join(name);
        std::fs::write(&path, contents).expect("write temporary file");
        path.to_str().expect("UTF-8 temporary path").to_owned()
    }

    /// A named pipe `name` in it.
    fn fifo(&self, name: &str) -> String {
        let path = self.0.join(name);
        let made = Command::new("mkfifo").arg(&path).status().expect("run mkfifo");
        assert!(made.success(), "mkfifo {}", path.display());
        path.to_str().expect("UTF-8 temporary path").to_owned()
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Runs `args`, which must fail with exit status 2; returns stderr.
fn usage_error(args: &[&str]) -> String {
    let out = prfit(args);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(out.stdout.is_empty(), "{args:?}: output on failure");
    err
}

/// The parameter names and lower bounds of the layout of [`STRUCTURE`].
fn layout() -> (Vec<String>, Vec<f64>) {
    let l = json(&["layout", "--structure", STRUCTURE, "--json"]);
    let params = l["parameters"].as_array().expect("parameters");
    let names = params.iter().map(|p| p["name"].as_str().expect("name").to_owned()).collect();
    let lower = params.iter().map(|p| p["lower"].as_f64().expect("lower")).collect();
    (names, lower)
}

fn csv_row(p: &[f64]) -> String {
    p.iter().map(|v| format!("{v:?}")).collect::<Vec<_>>().join(",")
}

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, NonZeroUsize::get)
}

#[test]
fn threads_above_the_cores_are_capped_with_a_warning() {
    let (_, lower) = layout();
    let row = csv_row(&lower);
    let n = cores();
    let warning = format!("prfit: warning: --threads 100000 exceeds the {n} available cores; using {n}\n");
    let out = prfit(&["eval", "--structure", STRUCTURE, "--params", &row, "--threads", "100000"]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert_eq!(stderr(&out), warning);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains(&format!("1 particle, 0 valid; {n} threads")), "{text}");

    let args = ["bench", "--structure", STRUCTURE, "--batch", "2", "--repeat", "1", "--warmup", "0"];
    let (report, err) = json_and_stderr(&[&args[..], &["--threads", "100000", "--json"]].concat());
    assert_eq!(err, warning);
    assert_eq!(report["threads"], n);
    // At or below the core count: no warning.
    let (_, err) = json_and_stderr(&[&args[..], &["--threads", "1", "--json"]].concat());
    assert_eq!(err, "");
}

#[test]
fn zero_counts_are_plain_usage_errors() {
    let cases: [&[&str]; 4] = [
        &["eval", "--structure", STRUCTURE, "--params", "1", "--threads", "0"],
        &["bench", "--batch", "64,0"],
        &["bench", "--repeat", "0"],
        &["bench", "--threads", "1.5"],
    ];
    for args in cases {
        let err = usage_error(args);
        let flag = args.iter().rev().nth(1).expect("flag");
        assert!(
            err.contains(&format!("for '{flag} <")) && err.contains(": must be a positive integer, got `"),
            "{args:?}: {err}"
        );
        assert!(!err.contains("non-zero type"), "{args:?}: {err}");
    }
}

#[test]
fn csv_with_bom_comments_blank_lines_and_the_layout_header() {
    let (names, lower) = layout();
    let dir = TempDir::new("csv");
    let row = csv_row(&lower);
    let text = format!(
        "\u{feff}# particles of {STRUCTURE}\n\n{}\r\n  # the lower bounds\n{row}\r\n\n",
        names.join(",")
    );
    let csv = dir.file("bom.csv", &text);
    let (from_file, err) =
        json_and_stderr(&["eval", "--structure", STRUCTURE, "--params-file", &csv, "--json"]);
    assert_eq!(err, "");
    let from_flag = json(&["eval", "--structure", STRUCTURE, "--params", &row, "--json"]);
    let strip = |mut v: Value| {
        v.as_array_mut().expect("array").iter_mut().for_each(|p| {
            p.as_object_mut().expect("object").remove("eval_us");
        });
        v
    };
    assert_eq!(strip(from_file), strip(from_flag));

    // A header that is not the layout's names is refused with a hint (exit status 2).
    let mut wrong = names.clone();
    wrong.swap(1, 2);
    let csv = dir.file("header.csv", &format!("{}\n{row}\n", wrong.join(",")));
    let err = usage_error(&["eval", "--structure", STRUCTURE, "--params-file", &csv]);
    let expect = format!(
        "prfit: {csv}: line 1: header field 2 is `{}`, the model's parameter 2 is `{}`; remove the row, \
         or write the parameter names `prfit layout` lists, in its order\n",
        names[2], names[1]
    );
    assert_eq!(err, expect);
    let csv = dir.file("short.csv", &format!("scale,leg_a2\n{row}\n"));
    let err = usage_error(&["eval", "--structure", STRUCTURE, "--params-file", &csv]);
    assert!(err.contains("line 1: header row with 2 fields, the model has 13 parameters"), "{err}");
}

#[test]
fn invalid_particles_get_one_warning_each_and_a_count() {
    let (names, lower) = layout();
    let dir = TempDir::new("invalid");
    let mut nan = lower.clone();
    nan[1] = f64::NAN;
    let mut high = lower.clone();
    high[0] = 1e3;
    let rows = [csv_row(&lower), csv_row(&lower[..12]), csv_row(&nan), csv_row(&high)];
    let csv = dir.file("p.csv", &format!("{}\n", rows.join("\n")));
    let (v, err) = json_and_stderr(&["eval", "--structure", STRUCTURE, "--params-file", &csv, "--json"]);
    let stages: Vec<&str> =
        v.as_array().expect("array").iter().map(|p| p["stage"].as_str().unwrap()).collect();
    assert_eq!(stages[1..], ["invalid_input"; 3]);
    assert_ne!(stages[0], "invalid_input");
    let expect = [
        "prfit: warning: particle 1 (line 2): 12 values, the model has 13; evaluated as invalid_input"
            .to_owned(),
        format!(
            "prfit: warning: particle 2 (line 3): non-finite value NaN at column 2 (`{}`); evaluated as \
             invalid_input",
            names[1]
        ),
        format!(
            "prfit: warning: particle 3 (line 4): value 1000 at column 1 (`{}`) is outside its bounds",
            names[0]
        ),
        "prfit: warning: 3 of 4 particles are invalid_input by their values".to_owned(),
    ];
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 4, "{err}");
    for (line, want) in lines.iter().zip(&expect) {
        assert!(line.starts_with(want.as_str()), "`{line}` is not `{want}...`");
    }
    // `--params` particles are named by their index alone.
    let out = prfit(&["eval", "--structure", STRUCTURE, "--params", "0.5,1"]);
    assert_eq!(out.status.code(), Some(0));
    assert!(
        stderr(&out).starts_with(
            "prfit: warning: particle 0: 2 values, the model has 13; evaluated as invalid_input\n"
        ),
        "{}",
        stderr(&out)
    );
}

/// Spawns `prfit args` with stdout a pipe whose reading end is closed before the input it
/// waits for is given by `feed` (the process cannot have written anything yet; `feed` runs on
/// its own thread, so a process that never reads does not block the test); returns its output.
fn with_closed_stdout(args: &[&str], feed: impl FnOnce() + Send + 'static) -> Output {
    let mut child = spawn_captured(Command::new(env!("CARGO_BIN_EXE_prfit")).args(args));
    drop(child.stdout.take());
    std::thread::spawn(feed);
    wait_within(child, Duration::from_secs(120))
}

/// Writes `text` to the named pipe `fifo` (blocks until prfit opens it).
fn feed_fifo(fifo: &str, text: &str) {
    let mut w = std::fs::OpenOptions::new().write(true).open(fifo).expect("open fifo");
    w.write_all(text.as_bytes()).expect("write fifo");
}

#[test]
fn a_reader_that_goes_away_ends_quietly() {
    let dir = TempDir::new("pipe");
    // layout and bench: the task comes through a named pipe, so the output starts after the
    // reader is gone.
    for sub in [
        &["layout", "--structure", STRUCTURE, "--json"][..],
        &["layout", "--structure", STRUCTURE],
        &["bench", "--structure", STRUCTURE, "--batch", "1", "--repeat", "1", "--warmup", "0", "--json"],
    ] {
        let fifo = dir.fifo(&format!("task-{}.toml", sub.len()));
        let args = [sub, &["--task", &fifo]].concat();
        let path = fifo.clone();
        let out = with_closed_stdout(&args, move || feed_fifo(&path, HRC_TASK_TOML));
        assert_eq!((out.status.code(), stderr(&out)), (Some(0), String::new()), "{args:?}");
    }

    // eval: an output far larger than a pipe holds; a few bytes are read, then the reader is
    // closed while prfit is still writing.
    let (_, lower) = layout();
    let rows = vec![csv_row(&lower); 600].join("\n");
    let csv = dir.file("many.csv", &rows);
    for json in [true, false] {
        let mut args = vec!["eval", "--structure", STRUCTURE, "--params-file", &csv];
        args.extend(json.then_some("--json"));
        let mut child = spawn_captured(Command::new(env!("CARGO_BIN_EXE_prfit")).args(&args));
        let mut stdout = child.stdout.take().expect("stdout pipe");
        let mut head = [0u8; 16];
        stdout.read_exact(&mut head).expect("read the first bytes");
        drop(stdout);
        let out = wait_within(child, Duration::from_secs(120));
        assert_eq!((out.status.code(), stderr(&out)), (Some(0), String::new()), "{args:?}");
    }
}

#[test]
fn structure_names_say_what_is_wrong() {
    let err = usage_error(&["layout", "--structure", "6-RUS:G6P9"]);
    assert!(err.contains("unknown platform coupling `P9` (platform couplings are P1..P6 and P8)"), "{err}");
    assert!(err.contains("6-RUS has G1P1 G1P4"), "{err}");
    let err = usage_error(&["eval", "--structure", "6-RUS:G0P4", "--params", "1"]);
    assert!(err.contains("unknown base coupling `G0` (base couplings are G1..G9)"), "{err}");
    let err = usage_error(&["layout", "--structure", "6-RUS:G1P2"]);
    assert!(
        err.contains("coupling G1P2 is not admitted: it is not defined for 6-RUS; available: G1P1"),
        "{err}"
    );
    let err = usage_error(&["layout", "--structure", "6-RUS:P4"]);
    assert!(err.contains("couplings `P4` are not of the form `G<u>P<v>`"), "{err}");
}

/// `prfit` copied into an otherwise empty directory: there is no `prfit-server` next to it.
fn lone_prfit(dir: &Path) -> PathBuf {
    let exe = dir.join(format!("prfit{}", std::env::consts::EXE_SUFFIX));
    std::fs::copy(env!("CARGO_BIN_EXE_prfit"), &exe).expect("copy prfit");
    exe
}

#[test]
fn synth_attaches_to_a_running_server_without_the_server_binary() {
    let dir = TempDir::new("synth");
    let server = start_server("synth-attach", 1);
    let exe = lone_prfit(&dir.0);
    let args = ["synth", "--particles", "4", "--iterations", "1", "--structures", STRUCTURE, "--seed", "1"];
    let synth = |service: &str, out: &str, limit: Duration| {
        let mut cmd = Command::new(&exe);
        cmd.args(args).args(["--service", service, "--out"]).arg(dir.0.join(out));
        output_within(cmd.env_remove("PRFIT_SERVICE"), limit)
    };
    let out = synth(&server.service, "results", Duration::from_secs(300));
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(err.contains(&format!("attached to prfit-server on service \"{}\"", server.service)), "{err}");
    assert!(dir.0.join("results/summary.json").is_file());

    // Without a server the missing binary is named, with what to do.
    let out = synth(&format!("{}-none", server.service), "none", Duration::from_secs(120));
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("no server runs on the service") && err.contains("--in-process"), "{err}");
}
