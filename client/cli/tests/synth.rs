//! End-to-end tests of `prfit synth` (docs/interfaces.md §5, docs/model.md §5.8) with a small budget:
//! every artifact exists and parses, Pareto sets are non-dominated, physical values finite,
//! `soft_ok` matches the soft limits, seeded runs are reproducible bit for bit, the server and
//! the in-process evaluation agree, an interrupted run exits 130 and resumes to the same result,
//! a finished run is not overwritten without `--force`, a task file changes the run, input errors
//! show before anything starts, and the results table goes to stdout.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use prfit_core::pareto::dominates;
use prfit_synth::artifacts::{ParetoRow, read_parameters_csv, read_pareto_csv, read_particles_parquet};
use serde_json::Value;
use support::reproducible_synth_files;

/// The structures and budget of the small runs: two leg chains, and a seed for which the
/// swarms find valid designs within the budget (`6-RUS:G6P4` alone also in the smaller
/// installation space of [`SMALL_SPACE_TASK`]).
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
        .stdout(Stdio::piped())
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
    assert_eq!(out.status.code(), Some(130), "an interrupted run exits 130: {text}");
    assert!(text.contains("interrupted after iteration"), "the run was not interrupted (too fast?): {text}");
    assert!(parts.join("checkpoint").is_dir(), "the checkpoint is kept");
    // The artifacts of the iterations done, and their table on stdout.
    assert!(parts.join("summary.json").is_file(), "an interrupted run writes what it did");
    assert!(String::from_utf8_lossy(&out.stdout).contains("prfit synth interrupted"), "table on stdout");

    let resumed = synth(&parts, &["--iterations", iterations, "--in-process"]);
    assert!(String::from_utf8_lossy(&resumed.stderr).contains("resuming"));
    for (x, y) in reproducible_files(&whole).iter().zip(reproducible_files(&parts)) {
        assert!(read(x) == read(&y), "{} differs after resuming", y.display());
    }
    assert_eq!(summary_without_times(&whole), summary_without_times(&parts));

    // A finished run again: refused. With --force it starts afresh; a second SIGINT right after
    // the first aborts at once, also with 130, and keeps the checkpoint.
    let again = synth_command(&parts, &["--iterations", iterations, "--in-process"]).output().expect("run");
    assert_eq!(again.status.code(), Some(2), "{}", String::from_utf8_lossy(&again.stderr));
    let mut aborted = synth_command(&parts, &["--iterations", iterations, "--in-process", "--force"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start");
    let deadline = Instant::now() + Duration::from_secs(120);
    while !first.is_file() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(5));
    }
    for _ in 0..2 {
        Command::new("kill").args(["-INT", &aborted.id().to_string()]).status().expect("kill");
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut text = String::new();
    std::io::Read::read_to_string(aborted.stderr.as_mut().expect("stderr"), &mut text).expect("stderr");
    assert_eq!(aborted.wait().expect("wait").code(), Some(130), "{text}");
    assert!(text.contains("aborted"), "{text}");
    assert!(parts.join("checkpoint").join("run.json").is_file(), "the checkpoint is kept");

    // Other settings do not silently continue somebody else's checkpoint: neither another
    // budget nor another task; --force discards it.
    let other = synth_command(&parts, &["--iterations", "3", "--in-process"]).output().expect("run");
    assert_eq!(other.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&other.stderr).contains("other settings"));
    let other =
        synth_command(&parts, &["--iterations", iterations, "--in-process", "--task", SMALL_SPACE_TASK])
            .output()
            .expect("run");
    let text = String::from_utf8_lossy(&other.stderr);
    assert_eq!(other.status.code(), Some(2), "{text}");
    assert!(
        text.contains("task: hrc (id ") && text.contains(SMALL_SPACE_TASK) && text.contains("--force"),
        "{text}"
    );
    let forced =
        synth_command(&parts, &["--iterations", "1", "--in-process", "--force"]).output().expect("run");
    assert_eq!(forced.status.code(), Some(0), "{}", String::from_utf8_lossy(&forced.stderr));
    assert!(!parts.join("checkpoint").exists());
    for d in [whole, parts] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn bad_arguments_are_usage_errors() {
    let dir = out_dir("bad");
    let bad_task = std::env::temp_dir().join(format!("prfit-synth-bad-task-{}.toml", std::process::id()));
    std::fs::write(&bad_task, "[task]\nmounting = \"sideways\"\n").expect("write task file");
    let bad_task = bad_task.to_str().expect("UTF-8 temp path");
    for (args, needle) in [
        (vec!["--structures", "6-XYZ:G1P1"], "6-XYZ"),
        (vec!["--objectives", "f1,nope"], "nope"),
        (vec!["--objectives", "f1,f1"], "twice"),
        (vec!["--particles", "0"], "particles"),
        (vec!["--time-limit", "NaN"], "seconds"),
        (vec!["--task", "no/such/task.toml"], "no/such/task.toml"),
        (vec!["--task", bad_task], bad_task),
        (vec!["--init", "halton"], "uniform, feasible"),
        (vec!["--dominance", "pareto"], "penalty, constrained"),
        (vec!["--guidance", "leader"], "reference, feasible"),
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
    assert!(!dir.exists(), "nothing is created for a run that cannot start");
    let _ = std::fs::remove_file(bad_task);
}

#[test]
fn objectives_are_checked_before_a_server_is_attached() {
    let dir = out_dir("objectives");
    // No server runs on this service: checking after attaching would fail with exit 1 instead.
    let service = format!("prfit-synth-test-none-{}", std::process::id());
    for server in [&["--server"][..], &[]] {
        let out = Command::new(env!("CARGO_BIN_EXE_prfit"))
            .args(["synth", "--structures", "6-RUS:G6P4", "--objectives", "f1,f7", "--service", &service])
            .args(server)
            .arg("--out")
            .arg(&dir)
            .env_remove("PRFIT_SERVICE")
            .output()
            .expect("run");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{server:?}: {err}");
        assert!(err.contains("\"f7\" is not one of the task's objectives (f1, f2, f3, f4, f5, f6)"), "{err}");
        assert!(!err.contains("prfit-server"), "{server:?}: a server was looked for: {err}");
        assert_eq!(err.lines().count(), 1, "one line: {err}");
    }
    assert!(!dir.exists());
}

/// The smallest run: one structure, four particles, one iteration (about a second).
fn tiny_run(dir: &Path, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_prfit"))
        .args([
            "synth",
            "--in-process",
            "--structures",
            "6-RUS:G6P4",
            "--particles",
            "4",
            "--iterations",
            "1",
        ])
        .arg("--out")
        .arg(dir)
        .args(extra)
        .env_remove("PRFIT_SERVICE")
        .output()
        .expect("run prfit synth")
}

#[test]
fn a_finished_run_is_kept_without_force_and_the_table_goes_to_stdout() {
    let dir = out_dir("force");
    let first = tiny_run(&dir, &["--seed", "1", "--time-limit", "600"]);
    let (stdout, stderr) = (String::from_utf8_lossy(&first.stdout), String::from_utf8_lossy(&first.stderr));
    assert_eq!(first.status.code(), Some(0), "{stderr}");
    // The results table on stdout, progress and notices on stderr.
    assert!(stdout.starts_with("prfit synth completed in "), "{stdout}");
    assert!(stdout.contains("\nstructure ") && stdout.contains("\n6-RUS:G6P4 "), "{stdout}");
    assert!(stdout.contains(" of 1 leg chain;"), "N counts the chains of the run: {stdout}");
    assert!(!stdout.contains("iteration "), "progress on stdout: {stdout}");
    assert!(stderr.contains("prfit synth: 1 structures") && !stderr.contains("structure  "), "{stderr}");
    assert!(stderr.contains("iteration   1/1: ") && stderr.contains("ETA "), "{stderr}");
    assert!(stderr.contains("time limit "), "the remaining --time-limit: {stderr}");
    let summary = read(&dir.join("summary.json"));

    // The same command again: refused in one line that says what to do; nothing changes.
    let again = tiny_run(&dir, &["--seed", "1"]);
    let err = String::from_utf8_lossy(&again.stderr);
    assert_eq!(again.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("holds a finished run") && err.contains("--force") && err.contains("--out"),
        "{err}"
    );
    assert!(again.stdout.is_empty());
    assert_eq!(read(&dir.join("summary.json")), summary);

    // --force overwrites: the new run's artifacts only (a stale structure folder goes), other
    // files stay; --quiet keeps stderr silent but the table on stdout.
    let stale = dir.join("structures").join("6-RRRS:G6P4");
    std::fs::create_dir_all(&stale).expect("stale folder");
    std::fs::write(stale.join("pareto.csv"), "structure\n").expect("stale file");
    std::fs::write(dir.join("notes.txt"), "mine").expect("own file");
    let forced = tiny_run(&dir, &["--seed", "2", "--force", "--quiet"]);
    assert_eq!(forced.status.code(), Some(0), "{}", String::from_utf8_lossy(&forced.stderr));
    assert!(forced.stderr.is_empty(), "{}", String::from_utf8_lossy(&forced.stderr));
    assert!(String::from_utf8_lossy(&forced.stdout).contains("\n6-RUS:G6P4 "));
    let summary: Value = serde_json::from_slice(&read(&dir.join("summary.json"))).expect("summary.json");
    assert_eq!(summary["settings"]["seed"], 2);
    assert!(!stale.exists(), "a stale structure folder of the previous run is removed");
    assert!(dir.join("notes.txt").is_file(), "files that are not artifacts stay");
    let _ = std::fs::remove_dir_all(dir);
}

/// The example task file of the smaller installation space (relative to this crate, as the
/// tests run in it).
const SMALL_SPACE_TASK: &str = "../../examples/tasks/hrc_small_installation_space.toml";

#[test]
fn the_small_space_example_is_the_builtin_task_with_a_smaller_installation_space() {
    use prfit_core::input::parse_task_file;
    use prfit_core::task::Task;
    let text = String::from_utf8(read(Path::new(SMALL_SPACE_TASK))).expect("UTF-8");
    let small = parse_task_file(&text).expect("the example parses");
    assert_ne!(small, Task::hrc());
    // Undoing the documented changes of the two cuboids gives the built-in task exactly.
    let mut undone = text.clone();
    for (small, builtin) in [
        (
            "min = [-0.45, -0.45, 0.8]\nmax = [0.45, 0.45, 2.1]\n",
            "min = [-0.5, -0.5, 0.8]\nmax = [0.5, 0.5, 2.1]\n",
        ),
        (
            "min = [-0.75, -0.75, 2.1]\nmax = [0.75, 0.75, 2.9]\n",
            "min = [-1.0, -1.0, 2.1]\nmax = [1.0, 1.0, 3.1]\n",
        ),
    ] {
        assert_eq!(undone.matches(small).count(), 1, "{small}");
        undone = undone.replace(small, builtin);
    }
    assert_eq!(parse_task_file(&undone).expect("parses"), Task::hrc());
}

/// Rows of a Pareto CSV as a `prfit eval` parameter file.
fn params_file(rows: &[ParetoRow], path: &Path) {
    let text: String = rows
        .iter()
        .map(|r| {
            let p: Vec<String> = r.params.iter().flatten().map(|v| format!("{v:?}")).collect();
            p.join(",") + "\n"
        })
        .collect();
    std::fs::write(path, text).expect("write parameter file");
}

/// The stages `prfit eval --task task` gives the particles of `params`.
fn stages(task: &str, params: &Path) -> Vec<String> {
    let out = Command::new(env!("CARGO_BIN_EXE_prfit"))
        .args(["eval", "--structure", "6-RUS:G6P4", "--task", task, "--json", "--params-file"])
        .arg(params)
        .output()
        .expect("run prfit eval");
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).expect("JSON");
    v.as_array().expect("array").iter().map(|r| r["stage"].as_str().expect("stage").to_owned()).collect()
}

#[test]
fn a_task_file_changes_the_run_and_its_designs_fit_its_space() {
    let (builtin, small) = (out_dir("task-hrc"), out_dir("task-small"));
    let run = |dir: &Path, task: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_prfit"))
            .args(["synth", "--in-process", "--quiet", "--structures", "6-RUS:G6P4"])
            .args(["--particles", PARTICLES, "--iterations", ITERATIONS, "--seed", SEED, "--task", task])
            .arg("--out")
            .arg(dir)
            .env_remove("PRFIT_SERVICE")
            .output()
            .expect("run prfit synth");
        assert_eq!(out.status.code(), Some(0), "{task}: {}", String::from_utf8_lossy(&out.stderr));
        let summary: Value = serde_json::from_slice(&read(&dir.join("summary.json"))).expect("summary.json");
        let table = read_pareto_csv(dir.join("pareto.csv")).expect("pareto.csv");
        (summary, table.rows)
    };
    let (summary_hrc, pareto_hrc) = run(&builtin, "hrc");
    let (summary_small, pareto_small) = run(&small, SMALL_SPACE_TASK);

    // The task and its identity are recorded; the runs differ.
    assert_eq!(summary_hrc["settings"]["task"], "hrc");
    assert_eq!(summary_small["settings"]["task"], SMALL_SPACE_TASK);
    let id = |s: &Value| s["settings"]["task_id"].as_str().expect("task_id").to_owned();
    assert_eq!(id(&summary_hrc).len(), 16);
    assert_ne!(id(&summary_hrc), id(&summary_small));
    assert_ne!(read(&builtin.join("particles.parquet")), read(&small.join("particles.parquet")));
    assert!(!pareto_small.is_empty(), "the budget finds valid designs in the smaller space");

    // Its valid designs are valid for that task, and (a smaller space, all else equal) for `hrc`;
    // some valid designs of the `hrc` run leave the smaller space.
    let params = small.join("valid-small.csv");
    params_file(&pareto_small, &params);
    assert!(stages(SMALL_SPACE_TASK, &params).iter().all(|s| s == "valid"));
    assert!(stages("hrc", &params).iter().all(|s| s == "valid"));
    params_file(&pareto_hrc, &params);
    let outside = stages(SMALL_SPACE_TASK, &params);
    assert!(outside.iter().any(|s| s.ends_with("installation_space")), "{outside:?}");

    // Its selected designs are robot files of that task: each solves its own start pose.
    let designs: Vec<_> =
        std::fs::read_dir(small.join("designs")).expect("designs/").map(|e| e.unwrap().path()).collect();
    assert!(!designs.is_empty(), "the small-space run exports its selected designs");
    for file in designs {
        let text = String::from_utf8(read(&file)).expect("UTF-8 robot file");
        let pose = text
            .lines()
            .find_map(|l| l.split_once(" --pose=").map(|(_, p)| p.trim().to_owned()))
            .expect("the header names the start pose");
        let out = Command::new(env!("CARGO_BIN_EXE_prfit"))
            .arg("robot")
            .arg(&file)
            .arg(format!("--pose={pose}"))
            .arg("--json")
            .output()
            .expect("run prfit robot");
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}: {}",
            file.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        let robot: Value = serde_json::from_slice(&out.stdout).expect("robot JSON");
        assert_eq!(robot["converged"], true, "{}", file.display());
    }
    for d in [builtin, small] {
        let _ = std::fs::remove_dir_all(d);
    }
}
