//! Behaviour guard: the records of `prfit eval --json` must stay what the committed golden files
//! in `tests/golden/` say (stages and assembly modes exactly, every number to
//! [`RELATIVE_TOLERANCE`]), and the files of a small seeded `prfit synth` bit for bit.
//!
//! The golden files were written by this test from a known-good build. A change that is meant
//! to change results (new numerics, a new stage order, new output formats) regenerates them with
//! `PRFIT_UPDATE_GOLDEN=1 cargo test --release -p prfit-cli --test behaviour` and shows the diff
//! of `client/cli/tests/golden/` for review; any other change must leave them untouched.
//!
//! * `eval/<structure>.tsv`: per particle (the committed valid particles of the structure, then
//!   [`RANDOM_PER_STRUCTURE`] seeded uniform particles inside the `prfit layout` bounds) the stage
//!   and every other value of the JSON record except `eval_us`: `fval`, `assembly_mode` and each
//!   entry of `objectives`, `physical` and `constraints`, as round-trip decimal text (`null` for
//!   a value not reached, `-` for a key the record does not have).
//! * `chains/<structure>.tsv`: the same for [`RANDOM_PER_CHAIN`] seeded uniform particles of one
//!   structure per leg chain ([`CHAINS`]).
//! * `synth.tsv`: FNV-1a-64 and size of every reproducible file of a small seeded in-process run
//!   (CSV, Parquet, SVG; `summary.json` without its wall times).
//!
//! The tolerance admits a reordering of floating-point operations that keeps every stage: a
//! value differs when `|now − golden| > RELATIVE_TOLERANCE · max(|now|, |golden|)`; `null`, `-`
//! and text equal only themselves. A failure names the first differing particle and key.

mod support;

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use prfit_core::math::{Fnv1a64, SplitMix64};
use prfit_testkit::valid::VALID;
use serde_json::Value;
use support::reproducible_synth_files;

/// Seeded random particles per committed valid structure.
const RANDOM_PER_STRUCTURE: usize = 100;

/// Seeded random particles per leg chain.
const RANDOM_PER_CHAIN: usize = 1000;

/// One structure per leg chain for the [`RANDOM_PER_CHAIN`] particles.
const CHAINS: [&str; 5] = ["6-RUS:G6P4", "6-RRRS:G6P4", "6-RURU:G5P5", "6-RRUU:G8P4", "6-RUUR:G7P2"];

/// Largest relative difference of a record value from its golden value.
const RELATIVE_TOLERANCE: f64 = 1e-9;

/// Structures, budget and seed of the synth run: two leg chains whose swarms find valid designs
/// within this budget (≈ 20 s on one core in release).
const SYNTH_ARGS: &[&str] =
    &["--structures", "6-RUS:G6P4,6-RRRS:G8P4", "--particles", "40", "--iterations", "25", "--seed", "5"];

fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests").join("golden")
}

fn updating() -> bool {
    std::env::var_os("PRFIT_UPDATE_GOLDEN").is_some_and(|v| v == "1")
}

fn prfit(args: &[&str]) -> Vec<u8> {
    let out = Command::new(env!("CARGO_BIN_EXE_prfit"))
        .args(args)
        .env_remove("PRFIT_SERVICE")
        .output()
        .expect("run prfit");
    assert!(out.status.success(), "prfit {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    out.stdout
}

/// Reads the golden file `name`, or writes `text` to it when updating (then `None`).
fn golden_or_update(name: &str, text: &str) -> Option<String> {
    let path = golden_dir().join(name);
    if updating() {
        std::fs::create_dir_all(path.parent().expect("golden parent")).expect("create golden dir");
        std::fs::write(&path, text).expect("write golden file");
        return None;
    }
    Some(std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!("golden file {} missing ({e}); regenerate with PRFIT_UPDATE_GOLDEN=1", path.display())
    }))
}

/// Compares `text` with the golden file `name` byte for byte (or writes it when updating); on a
/// difference names the first differing line.
fn check_golden_exact(name: &str, text: &str) {
    let Some(want) = golden_or_update(name, text) else { return };
    if want != text {
        let (line, (w, g)) = want
            .lines()
            .zip(text.lines())
            .enumerate()
            .find(|(_, (w, g))| w != g)
            .unwrap_or((want.lines().count().min(text.lines().count()), ("<end>", "<end>")));
        panic!(
            "{name} differs from this build at line {}:\n  golden: {w}\n  now:    {g}\n(lines: golden {}, now {})",
            line + 1,
            want.lines().count(),
            text.lines().count()
        );
    }
}

/// The values of one `prfit eval --json` record: its stage, and every other entry except
/// `eval_us` by dotted key (`fval`, `assembly_mode`, `objectives.f1`, …) as text.
struct Record {
    stage: String,
    values: BTreeMap<String, String>,
}

impl Record {
    fn from_json(record: &Value) -> Self {
        let object = record.as_object().expect("record object");
        assert!(object.contains_key("eval_us"), "record has eval_us: {record}");
        let stage = object["stage"].as_str().expect("stage").to_owned();
        let mut values = BTreeMap::new();
        for (key, value) in object {
            if key != "stage" && key != "eval_us" {
                flatten(key, value, &mut values);
            }
        }
        Record { stage, values }
    }
}

/// Adds `value` under `key` (objects as `key.entry`, arrays as `key[i]`); numbers as round-trip
/// decimal text, `null` as `null`.
fn flatten(key: &str, value: &Value, out: &mut BTreeMap<String, String>) {
    match value {
        Value::Object(map) => map.iter().for_each(|(k, v)| flatten(&format!("{key}.{k}"), v, out)),
        Value::Array(items) => {
            items.iter().enumerate().for_each(|(i, v)| flatten(&format!("{key}[{i}]"), v, out))
        }
        Value::Number(n) if n.is_f64() => {
            out.insert(key.to_owned(), format!("{:?}", n.as_f64().expect("f64")));
        }
        other => {
            out.insert(key.to_owned(), other.to_string());
        }
    }
}

/// Marks a key that a record does not have.
const ABSENT: &str = "-";

/// The golden text of `records`: a header with the union of their keys, one row per particle.
fn records_text(records: &[Record]) -> String {
    let keys: BTreeSet<&str> = records.iter().flat_map(|r| r.values.keys().map(String::as_str)).collect();
    let mut text = String::from("# particle\tstage");
    keys.iter().for_each(|k| write!(text, "\t{k}").expect("write"));
    for (i, r) in records.iter().enumerate() {
        write!(text, "\n{i}\t{}", r.stage).expect("write");
        for k in &keys {
            write!(text, "\t{}", r.values.get(*k).map_or(ABSENT, String::as_str)).expect("write");
        }
    }
    text.push('\n');
    text
}

/// Parses a golden text of [`records_text`].
fn parse_records(name: &str, text: &str) -> Vec<Record> {
    let mut lines = text.lines();
    let header = lines.next().and_then(|h| h.strip_prefix("# particle\tstage")).unwrap_or_else(|| {
        panic!("{name}: the header starts with `# particle<TAB>stage`; regenerate with PRFIT_UPDATE_GOLDEN=1")
    });
    let keys: Vec<&str> = header.split('\t').skip(1).collect();
    lines
        .enumerate()
        .map(|(i, line)| {
            let cells: Vec<&str> = line.split('\t').collect();
            assert_eq!(cells.len(), keys.len() + 2, "{name}: row {i} has one cell per key");
            assert_eq!(cells[0], i.to_string(), "{name}: rows are numbered in order");
            let values = keys
                .iter()
                .zip(&cells[2..])
                .filter(|(_, v)| **v != ABSENT)
                .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
                .collect();
            Record { stage: cells[1].to_owned(), values }
        })
        .collect()
}

/// Whether the value `now` of `key` matches its `golden` text: the assembly mode and every
/// non-number exactly, numbers to [`RELATIVE_TOLERANCE`].
fn same_value(key: &str, golden: &str, now: &str) -> bool {
    if golden == now {
        return true;
    }
    match (golden.parse::<f64>(), now.parse::<f64>()) {
        (Ok(g), Ok(n)) if key != "assembly_mode" => {
            (n - g).abs() <= RELATIVE_TOLERANCE * g.abs().max(n.abs())
        }
        _ => false,
    }
}

/// The first difference between golden and current records: particle, key, golden, now.
fn first_difference(golden: &[Record], now: &[Record]) -> Option<(usize, String, String, String)> {
    for (i, (g, n)) in golden.iter().zip(now).enumerate() {
        if g.stage != n.stage {
            return Some((i, "stage".into(), g.stage.clone(), n.stage.clone()));
        }
        let keys: BTreeSet<&String> = g.values.keys().chain(n.values.keys()).collect();
        for key in keys {
            let value = |r: &Record| r.values.get(key).map_or(ABSENT.to_owned(), Clone::clone);
            let (gv, nv) = (value(g), value(n));
            if !same_value(key, &gv, &nv) {
                return Some((i, key.clone(), gv, nv));
            }
        }
    }
    None
}

/// Compares `records` with the golden file `name` (or writes it when updating).
fn check_golden_records(name: &str, records: &[Record]) {
    let Some(text) = golden_or_update(name, &records_text(records)) else { return };
    let golden = parse_records(name, &text);
    if let Some((i, key, g, n)) = first_difference(&golden, records) {
        panic!(
            "{name}: particle {i} ({} in the golden file) differs at `{key}`:\n  golden: {g}\n  now:    {n}",
            golden[i].stage
        );
    }
    assert_eq!(golden.len(), records.len(), "{name}: number of particles");
}

/// `n` seeded uniform particles inside the layout bounds of `structure`, from the stream `seed`.
fn random_particles(structure: &str, n: usize, seed: u64) -> Vec<Vec<f64>> {
    let layout: Value =
        serde_json::from_slice(&prfit(&["layout", "--structure", structure, "--json"])).expect("layout JSON");
    let bounds: Vec<(f64, f64)> = layout["parameters"]
        .as_array()
        .expect("parameters")
        .iter()
        .map(|p| (p["lower"].as_f64().expect("lower"), p["upper"].as_f64().expect("upper")))
        .collect();
    let mut rng = SplitMix64::new(seed);
    (0..n).map(|_| bounds.iter().map(|&(lo, hi)| rng.uniform(lo, hi)).collect()).collect()
}

/// The records of `prfit eval --json` (all threads) for `particles` of `structure`.
fn eval_records(structure: &str, particles: &[Vec<f64>], tag: &str) -> Vec<Record> {
    let csv: String = particles
        .iter()
        .map(|p| p.iter().map(|v| format!("{v:?}")).collect::<Vec<_>>().join(",") + "\n")
        .collect();
    let file = std::env::temp_dir().join(format!(
        "prfit-behaviour-{tag}-{}-{}.csv",
        std::process::id(),
        structure.replace(':', "_")
    ));
    std::fs::write(&file, csv).expect("write parameter file");
    let out =
        prfit(&["eval", "--structure", structure, "--params-file", file.to_str().expect("path"), "--json"]);
    let _ = std::fs::remove_file(&file);
    let records: Vec<Value> = serde_json::from_slice(&out).expect("eval JSON");
    assert_eq!(records.len(), particles.len(), "{structure}: one record per particle");
    records.iter().map(Record::from_json).collect()
}

#[test]
fn eval_records_match_the_golden_files() {
    for set in VALID {
        let mut particles: Vec<Vec<f64>> = set.particles.iter().map(|p| p.to_vec()).collect();
        let seed = Fnv1a64::hash(set.structure.as_bytes());
        particles.extend(random_particles(set.structure, RANDOM_PER_STRUCTURE, seed));
        let records = eval_records(set.structure, &particles, "valid");
        let valid = records[..set.particles.len()].iter().filter(|r| r.stage == "valid").count();
        assert_eq!(valid, set.particles.len(), "{}: the committed valid particles are valid", set.structure);
        check_golden_records(&format!("eval/{}.tsv", set.structure.replace(':', "_")), &records);
    }
}

#[test]
fn chain_records_match_the_golden_files() {
    for structure in CHAINS {
        let seed = Fnv1a64::hash(format!("behaviour chain {structure}").as_bytes());
        let records = eval_records(structure, &random_particles(structure, RANDOM_PER_CHAIN, seed), "chain");
        check_golden_records(&format!("chains/{}.tsv", structure.replace(':', "_")), &records);
    }
}

#[test]
fn record_values_match_to_the_relative_tolerance_only() {
    assert!(same_value("fval", "1.0", "1.0000000005"));
    assert!(!same_value("fval", "1.0", "1.000000002"));
    assert!(same_value("physical.f3", "null", "null"));
    assert!(!same_value("physical.f3", "null", "0.0"));
    assert!(!same_value("physical.f3", ABSENT, "0.0"));
    assert!(same_value("objectives.f1", "NaN", "NaN"));
    assert!(!same_value("objectives.f1", "NaN", "1.0"));
    assert!(!same_value("assembly_mode", "3", "4"));
    assert!(same_value("fval", "0.0", "-0.0"));
    let record = |stage: &str, fval: &str| Record {
        stage: stage.into(),
        values: BTreeMap::from([("fval".to_owned(), fval.to_owned())]),
    };
    let golden = [record("valid", "2.0"), record("ref_ik_failed", "9.5e10")];
    let text = records_text(&golden);
    let parsed = parse_records("test", &text);
    assert!(first_difference(&golden, &parsed).is_none(), "round trip of {text}");
    let moved = [record("valid", "2.0"), record("ref_joint_range", "9.5e10")];
    let diff = first_difference(&golden, &moved).expect("stage change found");
    assert_eq!((diff.0, diff.1.as_str()), (1, "stage"));
}

#[test]
fn synth_files_match_the_golden_digests() {
    let dir = std::env::temp_dir().join(format!("prfit-behaviour-synth-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.to_str().expect("path");
    let mut args = vec!["synth", "--in-process", "--quiet", "--out", out];
    args.extend_from_slice(SYNTH_ARGS);
    prfit(&args);
    let files = reproducible_synth_files(&dir, SYNTH_ARGS[1]);
    let mut text = String::from("# file\tbytes\tfnv1a64\n");
    for f in &files {
        let bytes = std::fs::read(f).unwrap_or_else(|e| panic!("read {}: {e}", f.display()));
        let name = f.strip_prefix(&dir).expect("inside the run folder").display();
        writeln!(text, "{name}\t{}\t{:016x}", bytes.len(), Fnv1a64::hash(&bytes)).expect("write");
    }
    let pareto = std::fs::read_to_string(dir.join("pareto.csv")).expect("pareto.csv");
    assert!(pareto.lines().count() > 1, "the run finds valid designs:\n{pareto}");
    let mut summary: Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).expect("summary.json"))
            .expect("summary JSON");
    strip_times(&mut summary);
    let summary = serde_json::to_string(&summary).expect("serialize summary");
    writeln!(
        text,
        "summary.json without times\t{}\t{:016x}",
        summary.len(),
        Fnv1a64::hash(summary.as_bytes())
    )
    .expect("write");
    check_golden_exact("synth.tsv", &text);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Removes every `wall_s` and `eval_cpu_time_s` entry (the only run-dependent values of
/// `summary.json`, docs/interfaces.md §5).
fn strip_times(value: &mut Value) {
    match value {
        Value::Object(map) => {
            map.remove("wall_s");
            map.remove("eval_cpu_time_s");
            map.values_mut().for_each(strip_times);
        }
        Value::Array(items) => items.iter_mut().for_each(strip_times),
        _ => {}
    }
}
