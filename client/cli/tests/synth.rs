//! End-to-end tests of `prfit synth` (docs/interfaces.md §5, docs/model.md §5.8) with a small budget:
//! every artifact exists and parses, Pareto sets are non-dominated, physical values finite,
//! `soft_ok` matches the soft limits, seeded runs are reproducible bit for bit, the server and
//! the in-process evaluation agree, and an interrupted run resumes to the same result.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use prfit_core::pareto::dominates;
use prfit_synth::artifacts::{ParetoRow, read_parameters_csv, read_pareto_csv, read_particles_parquet};
use serde_json::Value;
use support::reproducible_synth_files;

/// The structures and budget of the small runs: two leg chains, and a seed for which the
/// swarms find valid designs within the budget.
const STRUCTURES: &str = "6-RUS:G6P4,6-RRRS:G8P4";
const PARTICLES: &str = "40";
const ITERATIONS: &str = "25";
const SEED: &str = "5";

fn out_dir(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("prfit-synth-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn synth_command(dir: &Path, extra: &[&str]) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_prfit"));
    cmd.args(["synth", "--structures", STRUCTURES, "--particles", PARTICLES, "--seed", SEED, "--out"])
        .arg(dir)
        .args(extra)
        .env_remove("PRFIT_SERVICE");
    cmd
}

fn synth(dir: &Path, extra: &[&str]) -> Output {
    let out = synth_command(dir, extra).output().expect("run prfit synth");
    assert!(out.status.success(), "prfit synth failed: {}", String::from_utf8_lossy(&out.stderr));
    out
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()))
}

/// The files whose bytes must agree between equal runs (everything but timings).
fn reproducible_files(dir: &Path) -> Vec<PathBuf> {
    reproducible_synth_files(dir, STRUCTURES)
}

/// `summary.json` without wall times and the evaluator's name.
fn summary_without_times(dir: &Path) -> Value {
    fn strip(v: &mut Value) {
        match v {
            Value::Object(map) => {
                map.retain(|k, _| !k.contains("wall") && !k.contains("time") && k != "evaluator");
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

/// Physical value of objective `name` (NaN if empty).
fn phys(row: &ParetoRow, name: &str) -> f64 {
    row.objectives.iter().find(|o| o.name == name).and_then(|o| o.phys).unwrap_or(f64::NAN)
}

/// The normalized objectives of a row (the space the Pareto sets are defined in).
fn norm(row: &ParetoRow) -> Vec<f64> {
    row.objectives.iter().map(|o| o.norm.unwrap_or(f64::NAN)).collect()
}

/// `soft_ok` from the physical objective values and the soft limits of the `hrc` task
/// (docs/model.md §4.3/§4.4: f1 ≥ 5 Nm, f2 ≥ 30°, f3 ≥ 30 mm, f5 ≤ 30 Nm; a value not reached,
/// such as f1 without a qualifying contact point, does not count).
fn soft_ok_from_limits(phys: &dyn Fn(&str) -> f64) -> bool {
    !(phys("f1") < 5.0) && !(phys("f2") < 30f64.to_radians()) && !(phys("f3") < 0.03) && !(phys("f5") > 30.0)
}

fn check_artifacts(dir: &Path) {
    for f in ["summary.json", "pareto.csv", "particles.parquet", "report.html"] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    let summary: Value = serde_json::from_slice(&read(&dir.join("summary.json"))).expect("summary.json");
    let report = String::from_utf8(read(&dir.join("report.html"))).expect("UTF-8 report");
    for stem in ["pareto_f3_f4", "pareto_f3_f5", "pareto_f1_f5", "pareto_f5_f6"] {
        for ext in ["svg", "png"] {
            let path = dir.join("figures").join(format!("{stem}.{ext}"));
            assert!(path.is_file(), "{} missing", path.display());
        }
        assert!(report.contains(&format!("figures/{stem}.svg")), "report lacks {stem}");
    }
    let particles = read_particles_parquet(dir.join("particles.parquet")).expect("particles.parquet parses");
    let per_structure = PARTICLES.parse::<usize>().unwrap() * (ITERATIONS.parse::<usize>().unwrap() + 1);
    assert_eq!(particles.len(), 2 * per_structure, "every evaluated particle is stored");

    for s in STRUCTURES.split(',') {
        let table = read_pareto_csv(dir.join("structures").join(s).join("pareto.csv")).expect("pareto.csv");
        let rows = &table.rows;
        assert!(!rows.is_empty(), "{s}: the small run found no valid design (budget or seed too small)");
        for a in rows {
            assert_eq!(a.structure, s);
            for o in &a.objectives {
                assert!(o.norm.is_some_and(f64::is_finite), "{s}: {} normalized value not finite", o.name);
                // f1 has no physical value where no contact point qualifies (docs/model.md §5.3).
                if o.name != "f1" {
                    assert!(o.phys.is_some_and(f64::is_finite), "{s}: {} physical value not finite", o.name);
                }
            }
            assert_eq!(
                a.soft_ok,
                soft_ok_from_limits(&|n| phys(a, n)),
                "{s}: soft_ok differs from the limits"
            );
            for b in rows {
                assert!(!dominates(&norm(b), &norm(a)), "{s}: Pareto set has a dominated row");
            }
            // The physical additions: mode, one elbow sign per leg, rated power f5·f6.
            let x = &a.extra;
            assert!(x.assembly_mode.is_some_and(|m| (0..64).contains(&m)), "{s}: {x:?}");
            assert!(x.elbow_signs.as_ref().is_some_and(|e| e.len() == 6), "{s}: {x:?}");
            assert_eq!(x.rated_power_w, Some(phys(a, "f5") * phys(a, "f6")), "{s}");
        }
        let parameters = read_parameters_csv(dir.join("structures").join(s).join("parameters.csv"))
            .expect("parameters.csv");
        assert_eq!(parameters.rows.len(), rows.len(), "{s}: one parameters row per Pareto row");
        assert!(parameters.columns.iter().any(|c| c == "base_radius_m"), "{:?}", parameters.columns);
        assert!(summary.to_string().contains(s), "summary lacks {s}");
    }
    // Every selected design is a robot file that `prfit robot` solves at the pose its header names.
    let designs = summary["selected_designs"].as_array().expect("selected designs");
    assert!(!designs.is_empty());
    for d in designs {
        let file = dir.join("designs").join(format!("{}.toml", d["label"].as_str().expect("label")));
        let text = String::from_utf8(read(&file)).expect("UTF-8 design file");
        let pose = text.lines().find_map(|l| l.split("--pose=").nth(1)).expect("prfit robot command");
        let out = Command::new(env!("CARGO_BIN_EXE_prfit"))
            .args(["robot", file.to_str().expect("path"), &format!("--pose={pose}"), "--json"])
            .output()
            .expect("run prfit robot");
        assert!(out.status.success(), "{}: {}", file.display(), String::from_utf8_lossy(&out.stderr));
        let v: Value = serde_json::from_slice(&out.stdout).expect("robot JSON");
        assert_eq!(v["converged"], true, "{}", file.display());
    }
    let combined = read_pareto_csv(dir.join("pareto.csv")).expect("combined pareto.csv");
    assert!(!combined.rows.is_empty());
    for a in &combined.rows {
        for b in &combined.rows {
            assert!(!dominates(&norm(b), &norm(a)), "combined Pareto set has a dominated row");
        }
    }
}

#[test]
fn small_run_writes_consistent_artifacts_reproducibly_and_server_agrees() {
    let (a, b, c) = (out_dir("a"), out_dir("b"), out_dir("server"));
    synth(&a, &["--iterations", ITERATIONS, "--in-process"]);
    check_artifacts(&a);
    synth(&b, &["--iterations", ITERATIONS, "--in-process"]);
    // The default evaluator: attaches to a server or starts a private one next to `prfit`.
    let server = synth(&c, &["--iterations", ITERATIONS]);
    let text = String::from_utf8_lossy(&server.stderr);
    assert!(text.contains("prfit-server"), "not evaluated through the server: {text}");
    for other in [&b, &c] {
        for (x, y) in reproducible_files(&a).iter().zip(reproducible_files(other)) {
            assert!(read(x) == read(&y), "{} differs between equal runs", y.display());
        }
        assert_eq!(summary_without_times(&a), summary_without_times(other));
    }
    assert!(!a.join("checkpoint").exists(), "a completed run removes its checkpoint");
    for d in [a, b, c] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn interrupted_run_resumes_to_the_same_result() {
    let (whole, parts) = (out_dir("whole"), out_dir("parts"));
    let iterations = "8";
    synth(&whole, &["--iterations", iterations, "--in-process"]);

    let child = synth_command(&parts, &["--iterations", iterations, "--in-process"])
        .stderr(Stdio::piped())
        .spawn()
        .expect("start prfit synth");
    // Interrupt once the first structure's initial swarm is checkpointed.
    let first = parts.join("checkpoint").join("swarm-1.json");
    let deadline = Instant::now() + Duration::from_secs(120);
    while !first.is_file() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(5));
    }
    let sent = Command::new("kill").args(["-INT", &child.id().to_string()]).status().expect("kill");
    assert!(sent.success());
    let out = child.wait_with_output().expect("wait");
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "interrupted run failed: {text}");
    assert!(text.contains("interrupted"), "the run was not interrupted (too fast?): {text}");
    assert!(parts.join("checkpoint").is_dir(), "the checkpoint is kept");

    let resumed = synth(&parts, &["--iterations", iterations, "--in-process"]);
    assert!(String::from_utf8_lossy(&resumed.stderr).contains("resuming"));
    for (x, y) in reproducible_files(&whole).iter().zip(reproducible_files(&parts)) {
        assert!(read(x) == read(&y), "{} differs after resuming", y.display());
    }
    assert_eq!(summary_without_times(&whole), summary_without_times(&parts));

    // Other settings do not silently continue somebody else's checkpoint.
    let mut interrupted = synth_command(&parts, &["--iterations", iterations, "--in-process"])
        .stderr(Stdio::piped())
        .spawn()
        .expect("start");
    let deadline = Instant::now() + Duration::from_secs(120);
    while !first.is_file() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(5));
    }
    Command::new("kill").args(["-INT", &interrupted.id().to_string()]).status().expect("kill");
    let _ = interrupted.wait();
    let other = synth_command(&parts, &["--iterations", "3", "--in-process"]).output().expect("run");
    assert_eq!(other.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&other.stderr).contains("other settings"));
    for d in [whole, parts] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn bad_arguments_are_usage_errors() {
    let dir = out_dir("bad");
    for (args, needle) in [
        (vec!["--structures", "6-XYZ:G1P1"], "6-XYZ"),
        (vec!["--objectives", "f1,nope"], "nope"),
        (vec!["--particles", "0"], "particles"),
        (vec!["--time-limit", "NaN"], "seconds"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_prfit"))
            .args(["synth", "--in-process", "--out"])
            .arg(&dir)
            .args(&args)
            .output()
            .expect("run");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(String::from_utf8_lossy(&out.stderr).contains(needle), "{args:?}");
    }
    let _ = std::fs::remove_dir_all(dir);
}
