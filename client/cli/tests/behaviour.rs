//! Behaviour guard: the records of `prfit eval --json` and the files of a small seeded
//! `prfit synth` must stay exactly what the committed golden files in `tests/golden/` say.
//!
//! The golden files were written by this test from a known-good build. A change that is meant
//! to change results (new numerics, a new stage order, new output formats) regenerates them with
//! `PRFIT_UPDATE_GOLDEN=1 cargo test --release -p prfit-cli --test behaviour` and shows the diff
//! of `client/cli/tests/golden/` for review; any other change must leave them untouched.
//!
//! * `eval/<structure>.tsv`: per particle (the committed valid particles of the structure, then
//!   [`RANDOM_PER_STRUCTURE`] seeded uniform particles inside the `prfit layout` bounds) the stage,
//!   the fval and the FNV-1a-64 digest of the whole JSON record without `eval_us`.
//! * `synth.tsv`: FNV-1a-64 and size of every reproducible file of a small seeded in-process run
//!   (CSV, Parquet, SVG; `summary.json` without its wall times).

mod support;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use prfit_core::math::{Fnv1a64, SplitMix64};
use prfit_testkit::valid::VALID;
use serde_json::Value;
use support::reproducible_synth_files;

/// Seeded random particles per committed valid structure.
const RANDOM_PER_STRUCTURE: usize = 100;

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

/// Compares `text` with the golden file `name` (or writes it when updating); on a difference
/// names the first differing line.
fn check_golden(name: &str, text: &str) {
    let path = golden_dir().join(name);
    if updating() {
        std::fs::create_dir_all(path.parent().expect("golden parent")).expect("create golden dir");
        std::fs::write(&path, text).expect("write golden file");
        return;
    }
    let want = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!("golden file {} missing ({e}); regenerate with PRFIT_UPDATE_GOLDEN=1", path.display())
    });
    if want != text {
        let (line, (w, g)) = want
            .lines()
            .zip(text.lines())
            .enumerate()
            .find(|(_, (w, g))| w != g)
            .unwrap_or((want.lines().count().min(text.lines().count()), ("<end>", "<end>")));
        panic!(
            "{} differs from this build at line {}:\n  golden: {w}\n  now:    {g}\n(lines: golden {}, now {})",
            path.display(),
            line + 1,
            want.lines().count(),
            text.lines().count()
        );
    }
}

/// Seeded uniform particles inside the layout bounds of `structure`.
fn random_particles(structure: &str, n: usize) -> Vec<Vec<f64>> {
    let layout: Value =
        serde_json::from_slice(&prfit(&["layout", "--structure", structure, "--json"])).expect("layout JSON");
    let bounds: Vec<(f64, f64)> = layout["parameters"]
        .as_array()
        .expect("parameters")
        .iter()
        .map(|p| (p["lower"].as_f64().expect("lower"), p["upper"].as_f64().expect("upper")))
        .collect();
    let mut rng = SplitMix64::new(Fnv1a64::hash(structure.as_bytes()));
    (0..n).map(|_| bounds.iter().map(|&(lo, hi)| rng.uniform(lo, hi)).collect()).collect()
}

#[test]
fn eval_records_match_the_golden_files() {
    let dir = std::env::temp_dir().join(format!("prfit-behaviour-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    for set in VALID {
        let mut particles: Vec<Vec<f64>> = set.particles.iter().map(|p| p.to_vec()).collect();
        particles.extend(random_particles(set.structure, RANDOM_PER_STRUCTURE));
        let csv: String = particles
            .iter()
            .map(|p| p.iter().map(|v| format!("{v:?}")).collect::<Vec<_>>().join(",") + "\n")
            .collect();
        let file = dir.join(format!("{}.csv", set.structure.replace(':', "_")));
        std::fs::write(&file, csv).expect("write parameter file");
        let out = prfit(&[
            "eval",
            "--structure",
            set.structure,
            "--params-file",
            file.to_str().expect("path"),
            "--json",
        ]);
        let records: Vec<Value> = serde_json::from_slice(&out).expect("eval JSON");
        assert_eq!(records.len(), particles.len(), "{}: one record per particle", set.structure);
        let mut text = String::from("# particle\tstage\tfval\trecord_fnv1a64\n");
        for (i, mut record) in records.into_iter().enumerate() {
            let object = record.as_object_mut().expect("record object");
            assert!(object.remove("eval_us").is_some(), "{}: record {i} has eval_us", set.structure);
            let stage = object["stage"].as_str().expect("stage").to_owned();
            let fval = object["fval"].as_f64().expect("fval");
            let canonical = serde_json::to_string(&record).expect("serialize record");
            writeln!(text, "{i}\t{stage}\t{fval:?}\t{:016x}", Fnv1a64::hash(canonical.as_bytes()))
                .expect("write");
        }
        let valid =
            text.lines().skip(1).take(set.particles.len()).filter(|l| l.contains("\tvalid\t")).count();
        assert_eq!(valid, set.particles.len(), "{}: the committed valid particles are valid", set.structure);
        check_golden(&format!("eval/{}.tsv", set.structure.replace(':', "_")), &text);
    }
    let _ = std::fs::remove_dir_all(&dir);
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
    strip_wall_times(&mut summary);
    let summary = serde_json::to_string(&summary).expect("serialize summary");
    writeln!(
        text,
        "summary.json without wall_s\t{}\t{:016x}",
        summary.len(),
        Fnv1a64::hash(summary.as_bytes())
    )
    .expect("write");
    check_golden("synth.tsv", &text);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Removes every `wall_s` entry (the only run-dependent values of `summary.json`).
fn strip_wall_times(value: &mut Value) {
    match value {
        Value::Object(map) => {
            map.remove("wall_s");
            map.values_mut().for_each(strip_wall_times);
        }
        Value::Array(items) => items.iter_mut().for_each(strip_wall_times),
        _ => {}
    }
}
