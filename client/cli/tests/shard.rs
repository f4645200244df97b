//! End-to-end tests of `prfit synth --shard K/N` and `prfit synth merge` (docs/interfaces.md §5)
//! with the real binary and small budgets: merged shards give the files of the unsharded run
//! byte for byte (CSV, Parquet, SVG, PNG) and its `summary.json` apart from times, for 2 shards of
//! 2 structures, for 3 shards of 4 structures and for the shard and merge commands of the Slurm
//! example scripts; mismatching, overlapping, missing and unfinished shards, a bad `K/N`, a
//! finished output folder and a shard's folder as output are refused with exit status 2.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;
use support::reproducible_synth_files;

/// Particles and iterations of the small runs (a few hundred milliseconds of evaluations).
const SMALL: [&str; 2] = ["10", "3"];
/// A budget at which both structures of [`TWO`] find valid designs with [`SEED`], so that the
/// radar charts and robot sketches of selected designs are compared too.
const VALID: [&str; 2] = ["40", "25"];
const SEED: &str = "5";

/// Two structures of two leg chains, and four of four.
const TWO: &str = "6-RUS:G6P4,6-RRRS:G8P4";
const FOUR: &str = "6-RUS:G6P4,6-RRRS:G8P4,6-RUUR:G8P2,6-RURU:G3P3";

/// A fresh (absent) folder of this test process.
fn out_dir(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("prfit-shard-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// `prfit synth` of `structures` with `[particles, iterations]`, in process, into `dir`, with
/// [`SEED`] unless `extra` gives one.
fn synth(structures: &str, budget: [&str; 2], dir: &Path, extra: &[&str]) -> Output {
    let seed: &[&str] = if extra.contains(&"--seed") { &[] } else { &["--seed", SEED] };
    Command::new(env!("CARGO_BIN_EXE_prfit"))
        .args(["synth", "--in-process", "--quiet", "--structures", structures])
        .args(["--particles", budget[0], "--iterations", budget[1]])
        .args(seed)
        .arg("--out")
        .arg(dir)
        .args(extra)
        .env_remove("PRFIT_SERVICE")
        .output()
        .expect("run prfit synth")
}

fn ok(out: Output) -> Output {
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    out
}

/// `prfit synth merge --out dir shards... extra`.
fn merge(dir: &Path, shards: &[&Path], extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_prfit"))
        .args(["synth", "merge", "--out"])
        .arg(dir)
        .args(shards)
        .args(extra)
        .output()
        .expect("run prfit synth merge")
}

/// A refused command: exit status 2 and one line on stderr containing `needle`.
fn refused(out: Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    assert!(err.contains(needle), "{needle:?} not in: {err}");
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()))
}

/// `summary.json` without its timing fields (`wall_s`, `eval_cpu_time_s`).
fn summary_without_times(dir: &Path) -> Value {
    fn strip(v: &mut Value) {
        match v {
            Value::Object(map) => {
                map.retain(|k, _| k != "wall_s" && k != "eval_cpu_time_s");
                map.values_mut().for_each(strip);
            }
            Value::Array(items) => items.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let mut v: Value = serde_json::from_slice(&read(&dir.join("summary.json"))).expect("summary.json parses");
    strip(&mut v);
    v
}

/// The lines of the report without its wall times: the `Wall time` row of the run and the
/// wall-time cell (the eighth) of each row of the structures table.
fn report_without_times(dir: &Path) -> Vec<String> {
    let text = String::from_utf8(read(&dir.join("report.html"))).expect("UTF-8 report");
    text.lines()
        .filter(|l| !l.contains("<th class=\"l\">Wall time</th>"))
        .map(|l| {
            let mut cells: Vec<&str> = l.split("<td").collect();
            if l.starts_with("<tr><td class=\"l\">") && cells.len() == 10 {
                cells[8] = ">WALL</td>";
            }
            cells.join("<td")
        })
        .collect()
}

/// Asserts that `merged` holds the files of `whole`: every CSV, Parquet, SVG and PNG file byte
/// for byte, `summary.json` apart from times, and no shard file.
fn assert_same_run(whole: &Path, merged: &Path, structures: &str) {
    let files = reproducible_synth_files(whole, structures);
    assert_eq!(files.len(), reproducible_synth_files(merged, structures).len());
    let pngs = |dir: &Path| -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join("figures"))
            .expect("figures")
            .map(|e| e.expect("entry").path())
            .filter(|p| p.extension().is_some_and(|e| e == "png"))
            .collect();
        v.sort();
        v
    };
    assert_eq!(pngs(whole).len(), pngs(merged).len(), "PNG figures");
    let mut compared = files;
    compared.extend(pngs(whole));
    compared.extend(structures.split(',').map(|s| whole.join("structures").join(s).join("pareto.parquet")));
    for file in compared {
        let other = merged.join(file.strip_prefix(whole).expect("under the run folder"));
        assert!(read(&file) == read(&other), "{} differs from the unsharded run", other.display());
    }
    assert_eq!(summary_without_times(whole), summary_without_times(merged));
    assert_eq!(report_without_times(whole), report_without_times(merged));
    assert!(!merged.join("shard.json").exists(), "the merged run is no shard");
}

#[test]
fn two_shards_merge_to_the_unsharded_run_with_its_designs() {
    let (whole, s1, s2, merged) = (out_dir("whole2"), out_dir("s1of2"), out_dir("s2of2"), out_dir("merged2"));
    ok(synth(TWO, VALID, &whole, &[]));
    ok(synth(TWO, VALID, &s1, &["--shard", "1/2"]));
    ok(synth(TWO, VALID, &s2, &["--shard", "2/2"]));
    // Each shard is a run of its part with the shard and the whole list in its summary.
    let summary: Value = serde_json::from_slice(&read(&s2.join("summary.json"))).expect("summary");
    assert_eq!(summary["settings"]["structures"], serde_json::json!(["6-RRRS:G8P4"]));
    assert_eq!(summary["settings"]["shard"]["index"], 2);
    assert_eq!(summary["settings"]["shard"]["count"], 2);
    assert_eq!(summary["settings"]["shard"]["structures"], serde_json::json!(["6-RUS:G6P4", "6-RRRS:G8P4"]));
    assert!(summary["structures"][0]["eval_cpu_time_s"].as_f64().is_some_and(|t| t > 0.0));
    assert!(s2.join("shard.json").is_file() && !s2.join("structures").join("6-RUS:G6P4").exists());

    let out = ok(merge(&merged, &[&s2, &s1], &[]));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.starts_with("prfit synth merge: 2 shards merged in "), "{text}");
    assert!(text.contains("\n6-RUS:G6P4 ") && text.contains("\n6-RRRS:G8P4 "), "{text}");
    let summary: Value = serde_json::from_slice(&read(&merged.join("summary.json"))).expect("summary");
    let designs = summary["selected_designs"].as_array().expect("designs");
    assert!(designs.len() >= 8, "designs of both leg chains are compared: {designs:?}");
    assert_same_run(&whole, &merged, TWO);

    // A finished folder is kept without --force, overwritten with it.
    let summary = read(&merged.join("summary.json"));
    refused(merge(&merged, &[&s1, &s2], &[]), "holds a finished run");
    assert_eq!(read(&merged.join("summary.json")), summary);
    ok(merge(&merged, &[&s1, &s2], &["--force"]));
    assert_same_run(&whole, &merged, TWO);
    // Never into a shard's folder, even with --force.
    refused(merge(&s1, &[&s1, &s2], &["--force"]), "is the shard folder");
    for d in [whole, s1, s2, merged] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn shards_of_other_runs_overlapping_or_missing_are_refused() {
    let (s1, s2, other) = (out_dir("r1of2"), out_dir("r2of2"), out_dir("other"));
    ok(synth(TWO, SMALL, &s1, &["--shard", "1/2"]));
    ok(synth(TWO, SMALL, &s2, &["--shard", "2/2"]));
    refused(merge(&out_dir("m-overlap"), &[&s1, &s2, &s1], &[]), "both hold shard 1/2");
    refused(merge(&out_dir("m-missing"), &[&s2], &[]), "shard 1/2 of the run is missing");
    ok(synth(TWO, SMALL, &other, &["--shard", "1/2", "--seed", "6"]));
    refused(merge(&out_dir("m-seed"), &[&other, &s2], &[]), "shards of different runs (seed: 6 vs 5)");
    ok(synth(TWO, ["9", SMALL[1]], &other, &["--shard", "1/2", "--force"]));
    refused(merge(&out_dir("m-particles"), &[&other, &s2], &[]), "(particles: 9 vs 10)");
    ok(synth(TWO, SMALL, &other, &["--shard", "1/2", "--objectives", "f1,f3,f4", "--force"]));
    refused(
        merge(&out_dir("m-objectives"), &[&other, &s2], &[]),
        "(objectives: f1,f3,f4 vs f1,f2,f3,f4,f5,f6)",
    );
    ok(synth(TWO, SMALL, &other, &["--shard", "1/2", "--time-limit", "600", "--force"]));
    refused(merge(&out_dir("m-limit"), &[&other, &s2], &[]), "(time limit: 600 s vs none)");
    ok(synth("6-RUS:G6P4,6-RRRS:G6P4", SMALL, &other, &["--shard", "1/2", "--force"]));
    refused(merge(&out_dir("m-list"), &[&other, &s2], &[]), "(structures: ");
    ok(synth(TWO, SMALL, &other, &["--force"]));
    refused(merge(&out_dir("m-whole"), &[&other, &s2], &[]), "holds no shard");
    refused(merge(&out_dir("m-none"), &[&out_dir("absent"), &s2], &[]), "holds no finished run");
    for m in [
        "m-overlap",
        "m-missing",
        "m-seed",
        "m-particles",
        "m-objectives",
        "m-limit",
        "m-list",
        "m-whole",
        "m-none",
    ] {
        assert!(!out_dir(m).exists(), "{m}: nothing is written for a refused merge");
    }

    // A checkpoint left in a shard's folder: the shard was interrupted and not resumed yet.
    let checkpoint = s2.join("checkpoint");
    std::fs::create_dir_all(&checkpoint).expect("checkpoint folder");
    std::fs::write(checkpoint.join("run.json"), "{}").expect("run.json");
    refused(merge(&out_dir("m-cut"), &[&s1, &s2], &[]), "holds an unfinished shard (interrupted");
    assert!(!out_dir("m-cut").exists());
    for d in [s1, s2, other] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn three_shards_of_four_structures_merge_to_the_unsharded_run() {
    let whole = out_dir("whole4");
    ok(synth(FOUR, SMALL, &whole, &[]));
    let shards: Vec<PathBuf> = (1..=3).map(|k| out_dir(&format!("s{k}of3"))).collect();
    for (k, dir) in shards.iter().enumerate() {
        ok(synth(FOUR, SMALL, dir, &["--shard", &format!("{}/3", k + 1)]));
    }
    // Round robin in list order: shard 1 has the first and the fourth structure.
    let summary: Value = serde_json::from_slice(&read(&shards[0].join("summary.json"))).expect("summary");
    assert_eq!(summary["settings"]["structures"], serde_json::json!(["6-RUS:G6P4", "6-RURU:G3P3"]));
    let merged = out_dir("merged4");
    let given: Vec<&Path> = shards.iter().rev().map(PathBuf::as_path).collect();
    ok(merge(&merged, &given, &[]));
    assert_same_run(&whole, &merged, FOUR);
    refused(merge(&out_dir("m4-missing"), &given[..2], &[]), "shard 1/3 of the run is missing");
    for d in shards.into_iter().chain([whole, merged]) {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn bad_shards_are_usage_errors_before_anything_starts() {
    let dir = out_dir("bad");
    for (spec, needle) in [
        ("0/2", "is not K/N"),
        ("3/2", "is not K/N"),
        ("1/0", "is not K/N"),
        ("two/4", "is not K/N"),
        ("1/3", "--shard 1/3: the run has 2 structures, so at most 2 shards"),
    ] {
        let out = synth(TWO, SMALL, &dir, &["--shard", spec]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{spec}: {err}");
        assert!(err.contains(needle), "{spec}: {err}");
    }
    // merge takes no run flags, and needs shard folders.
    let out = Command::new(env!("CARGO_BIN_EXE_prfit"))
        .args(["synth", "--seed", "3", "merge", "--out"])
        .arg(&dir)
        .arg("x")
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    let out = Command::new(env!("CARGO_BIN_EXE_prfit")).args(["synth", "merge", "--out"]).arg(&dir).output();
    assert_eq!(out.expect("run").status.code(), Some(2));
    assert!(!dir.exists(), "nothing is created for a run that cannot start");
}

/// The Slurm example (examples/slurm, relative to this crate as the tests run in it).
const SLURM: &str = "../../examples/slurm";

#[test]
fn the_slurm_scripts_shard_and_merge_to_the_unsharded_run() {
    let (whole, out) = (out_dir("slurm-whole"), out_dir("slurm"));
    ok(synth(FOUR, SMALL, &whole, &[]));
    let flags =
        ["--structures", FOUR, "--particles", SMALL[0], "--iterations", SMALL[1], "--seed", SEED, "--quiet"];
    // The array's tasks as Slurm starts them: the script with the flags, the task's id and the
    // array's size in the environment.
    for k in 1..=3 {
        ok(Command::new("bash")
            .arg(Path::new(SLURM).join("synth_array.sbatch"))
            .args(flags)
            .env("PRFIT", env!("CARGO_BIN_EXE_prfit"))
            .env("OUT", &out)
            .env("SLURM_ARRAY_TASK_ID", k.to_string())
            .env("SLURM_ARRAY_TASK_COUNT", "3")
            .env_remove("PRFIT_SERVICE")
            .output()
            .expect("run the shard script"));
    }
    let merged = ok(Command::new("bash")
        .arg(Path::new(SLURM).join("merge.sbatch"))
        .env("PRFIT", env!("CARGO_BIN_EXE_prfit"))
        .env("OUT", &out)
        .output()
        .expect("run the merge script"));
    assert!(String::from_utf8_lossy(&merged.stdout).contains("3 shards merged"));
    assert_same_run(&whole, &out, FOUR);
    // Outside a job array the shard script says so.
    let outside = Command::new("bash")
        .arg(Path::new(SLURM).join("synth_array.sbatch"))
        .env("PRFIT", env!("CARGO_BIN_EXE_prfit"))
        .env("OUT", &out)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .output()
        .expect("run");
    assert_ne!(outside.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&outside.stderr).contains("job array"));
    for d in [whole, out] {
        let _ = std::fs::remove_dir_all(d);
    }
}
