//! Task files beyond the evaluation limits (docs/model.md §4.5, §10.2): `prfit eval` refuses them at
//! load with exit status 2 and one line naming the limit, instead of aborting on an allocation or
//! spending minutes per particle.

use std::path::PathBuf;
use std::process::{Command, Output};

use prfit_core::task::HRC_TASK_TOML;
use prfit_core::task::definition::MAX_IK_POINTS;

/// A task file in the temporary directory, removed on drop.
struct TaskFile(PathBuf);

impl TaskFile {
    fn new(name: &str, text: &str) -> Self {
        let path = std::env::temp_dir().join(format!("prfit-task-limits-{}-{name}.toml", std::process::id()));
        std::fs::write(&path, text).expect("write the task file");
        Self(path)
    }
}

impl Drop for TaskFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// `prfit eval` of one particle on `task`; must fail with exit status 2 and one stderr line,
/// which is returned.
fn refused(task: &TaskFile) -> String {
    let out: Output = Command::new(env!("CARGO_BIN_EXE_prfit"))
        .args(["eval", "--structure", "6-RUS:G6P4", "--params", "0.1"])
        .arg("--task")
        .arg(&task.0)
        .output()
        .expect("run prfit");
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(out.stdout.is_empty(), "output on failure");
    assert_eq!(err.trim_end().lines().count(), 1, "one line expected: {err}");
    err
}

#[test]
fn tiny_sampling_period_is_refused_by_the_memory_budget() {
    assert!(HRC_TASK_TOML.contains("ts = 0.01\n"));
    let task = TaskFile::new("ts", &HRC_TASK_TOML.replacen("ts = 0.01\n", "ts = 6e-7\n", 1));
    let err = refused(&task);
    for part in ["evaluation memory for", "trajectory samples", "limit ", "`ts`"] {
        assert!(err.contains(part), "{part:?} missing in {err}");
    }
}

#[test]
fn two_hundred_thousand_reference_points_are_refused() {
    let points = vec!["[0, 0, 1, 0, 0, 0]"; 200_000].join(", ");
    let task = TaskFile::new(
        "points",
        &format!("[task]\nmounting = \"floor\"\n[reference_points]\npoints = [{points}]\n"),
    );
    let err = refused(&task);
    assert!(err.contains(&format!("200000 reference points, limit {MAX_IK_POINTS}")), "{err}");
}
