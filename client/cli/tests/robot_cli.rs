//! End-to-end tests of `prfit robot` (docs/interfaces.md §1, §2): the binary is run on robot files
//! written to the temporary directory.

mod support;

use prfit_core::input::parse_robot_file;
use prfit_core::kinematics::{LegFrames, leg_fk};
use prfit_core::robot::Robot;
use prfit_testkit::case_a::{
    BODY_MASSES, CASE_A_Q, COND, EFFECTIVE_MASS, F_X, J_QA_X, J_X_QA, M_X, ROBOT_FILE as EXAMPLE, TAU,
    TAU_STATIC,
};
use serde_json::Value;
use support::{TempFile, prfit, stderr};

/// Case A exactly (docs/model.md §8.1): the example with the §3.4 default link section
/// (the example writes it rounded to 7 digits).
fn case_a_file() -> String {
    let start = EXAMPLE.find("[robot.links]").unwrap();
    let end = EXAMPLE.find("[robot.payload]").unwrap();
    format!("{}{}", &EXAMPLE[..start], &EXAMPLE[end..])
}

const CASE_A_POSE: &str = "0.15,0.05,0.45,10,-10,5";
const CASE_A_START: &str = "60,-120,0,0,0,0";
const CASE_A_VELOCITY: &str = "0.1,-0.05,0.2,0.3,-0.2,0.1";
const CASE_A_ACCELERATION: &str = "1.0,0.5,-2.0,2.0,1.0,-1.5";

/// `text` with one substitution (which must apply).
fn edit(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "test edit: `{from}` not in the file");
    text.replacen(from, to, 1)
}

/// Runs `prfit robot` on a bad file and checks: exit status 2, one line on stderr naming the
/// file, the key and the reason.
fn assert_rejected(contents: &str, key: &str, reason: &str) {
    let file = TempFile::new("toml", contents);
    let out = prfit(&["robot", file.path(), "--pose", "0,0,0.5,0,0,0"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(out.stdout.is_empty());
    assert_eq!(err.trim_end().lines().count(), 1, "one line expected: {err}");
    assert!(err.starts_with(&format!("prfit: {}: {key}: ", file.path())), "{err}");
    assert!(err.contains(reason), "`{reason}` not in: {err}");
}

#[test]
fn unknown_keys_are_rejected() {
    assert_rejected(&edit(EXAMPLE, "[robot.base]", "[robot.bse]"), "robot.bse", "unknown key");
    assert_rejected(&edit(EXAMPLE, "d4 = 0.0", "a7 = 0.1"), "robot.leg.a7", "unknown key");
}

#[test]
fn wrong_types_are_rejected() {
    assert_rejected(
        &edit(EXAMPLE, "radius = 0.360", "radius = \"0.360\""),
        "robot.base.radius",
        "expected a number, found a string",
    );
    assert_rejected(
        &edit(EXAMPLE, "position = [0.0, 0.0, 0.0]", "position = [0.0, 0.0]"),
        "robot.base.position",
        "expected an array of 3 numbers",
    );
}

#[test]
fn missing_keys_are_rejected() {
    assert_rejected(&edit(EXAMPLE, "leg_chain = \"RUS\"", ""), "robot.leg_chain", "missing required key");
    assert_rejected(&edit(EXAMPLE, "radius = 0.05196", ""), "robot.platform.radius", "missing required key");
}

#[test]
fn out_of_range_values_are_rejected() {
    assert_rejected(
        &edit(EXAMPLE, "radius = 0.360", "radius = -0.360"),
        "robot.base.radius",
        "must be positive",
    );
    assert_rejected(
        &edit(EXAMPLE, "wall_thickness = 0.0016667", "wall_thickness = 0.02"),
        "robot.links.wall_thickness",
        "must not exceed",
    );
}

#[test]
fn parameters_not_used_by_the_structure_are_rejected() {
    assert_rejected(
        &edit(EXAMPLE, "d4 = 0.0", "a3 = 0.1"),
        "robot.leg.a3",
        "not a free parameter of the 6-RUS",
    );
    let g1 = edit(&edit(EXAMPLE, "\"G6\"", "\"G1\""), "\"P4\"", "\"P1\"");
    assert_rejected(&g1, "robot.base.pair_distance", "G5..G8 only");
}

#[test]
fn coupling_not_defined_for_the_chain_is_rejected() {
    let text = edit(&edit(EXAMPLE, "\"P4\"", "\"P2\""), "pair_distance = 0.1032     # P4..P6 only\n", "");
    assert_rejected(&text, "robot.platform_coupling", "not defined for 6-RUS");
}

#[test]
fn rank_deficient_combination_is_rejected() {
    let text = edit(&edit(&edit(EXAMPLE, "\"RUS\"", "\"RURU\""), "alpha4 = 90.0\n", ""), "\"P4\"", "\"P1\"");
    let text = edit(&text, "pair_distance = 0.1032     # P4..P6 only\n", "");
    assert_rejected(&text, "robot.platform_coupling", "rank-deficient");
}

#[test]
fn syntax_errors_and_unreadable_files_are_rejected() {
    let file = TempFile::new("toml", "[robot\nleg_chain = \"RUS\"\n");
    let out = prfit(&["robot", file.path(), "--pose", "0,0,0.5,0,0,0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("TOML syntax error at line 1"), "{}", stderr(&out));

    let missing = std::env::temp_dir().join(format!("prfit-robot-cli-{}-missing.toml", std::process::id()));
    let out = prfit(&["robot", missing.to_str().unwrap(), "--pose", "0,0,0.5,0,0,0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).starts_with("prfit: cannot read robot file"), "{}", stderr(&out));
}

#[test]
fn list_values_may_begin_with_a_hyphen() {
    // The file is invalid, so a run that gets past argument parsing fails on its key: every
    // hyphen-leading list value below was accepted by the argument parser.
    let file = TempFile::new("toml", &edit(EXAMPLE, "[robot.base]", "[robot.bse]"));
    for args in [
        vec!["--pose", "-0.1,0,1,0,0,0"],
        vec!["--pose=-0.1,0,1,0,0,0"],
        vec!["--pose", "-0.1,-0,1,-10,0,-5", "--velocity", "-1,0,0,0,0,-0.1"],
        vec!["--pose", "0,0,1,0,0,0", "--acceleration=-1,-2,-3,0,0,0", "--start-deg", "-60,-120,0,0,0,0"],
        vec!["--start-deg", "-60,120,0,0,0,0", "--pose", "-0.1,0,1,0,0,0", "--json"],
    ] {
        let mut all = vec!["robot", file.path()];
        all.extend(args.iter().copied());
        let out = prfit(&all);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(stderr(&out).contains("robot.bse: unknown key"), "{args:?}: {}", stderr(&out));
    }
}

#[test]
fn malformed_list_values_are_usage_errors() {
    let file = TempFile::new("toml", EXAMPLE);
    for args in [["--pose", "0,0,1"], ["--pose", "0,0,1,0,0,x"], ["--pose", "0,0,1,0,0,nan"]] {
        let out = prfit(&["robot", file.path(), args[0], args[1]]);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(stderr(&out).contains("--pose"), "{}", stderr(&out));
    }
    let out = prfit(&["robot", file.path()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("--pose"));
}

#[test]
fn help_documents_the_exit_status() {
    let out = prfit(&["robot", "--help"]);
    assert_eq!(out.status.code(), Some(0));
    let help = String::from_utf8_lossy(&out.stdout);
    assert!(help.contains("Exit status:") && help.contains("not reachable"), "{help}");
    assert!(help.contains("--start-deg") && help.contains("--json"));
}

// --- Tests that need `analyze_pose` -----------------------------------------------------------

/// Runs Case A with `--json` (static unless `motion`) and returns the parsed object.
fn case_a_json(motion: bool) -> serde_json::Map<String, Value> {
    let file = TempFile::new("toml", &case_a_file());
    let mut args = vec!["robot", file.path(), "--pose", CASE_A_POSE, "--start-deg", CASE_A_START, "--json"];
    if motion {
        args.extend(["--velocity", CASE_A_VELOCITY, "--acceleration", CASE_A_ACCELERATION]);
    }
    let out = prfit(&args);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    match serde_json::from_slice(&out.stdout).expect("stdout is one JSON object") {
        Value::Object(map) => map,
        other => panic!("expected an object, got {other}"),
    }
}

fn numbers(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(items) => items.iter().flat_map(numbers).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap()],
        other => panic!("expected numbers, got {other}"),
    }
}

fn shape(v: &Value) -> Vec<usize> {
    match v {
        Value::Array(items) => {
            let mut s = vec![items.len()];
            s.extend(items.first().map(shape).unwrap_or_default());
            s
        }
        _ => Vec::new(),
    }
}

/// docs/model.md §8 tolerance: `|actual − expected| ≤ 1e-6·max(1, |expected|)` per entry.
fn assert_close(name: &str, actual: &[f64], expected: &[f64]) {
    assert_eq!(actual.len(), expected.len(), "{name}");
    for (i, (a, e)) in actual.iter().zip(expected).enumerate() {
        assert!((a - e).abs() <= 1e-6 * e.abs().max(1.0), "{name}[{i}]: {a} vs {e}");
    }
}

#[test]
fn json_has_exactly_the_interface_keys() {
    let obj = case_a_json(false);
    let mut keys: Vec<&str> = obj.keys().map(String::as_str).collect();
    keys.sort_unstable();
    let mut expected = [
        "converged",
        "residual",
        "q",
        "qd",
        "qdd",
        "J_qa_x",
        "J_x_qa",
        "cond_J",
        "tau_static",
        "tau",
        "F_x",
        "M_x",
        "effective_mass",
        "body_masses",
        "joint_positions",
    ];
    expected.sort_unstable();
    assert_eq!(keys, expected);
    assert_eq!(obj["converged"], Value::Bool(true));
    for (key, s) in [
        ("residual", vec![]),
        ("q", vec![6, 6]),
        ("qd", vec![6, 6]),
        ("qdd", vec![6, 6]),
        ("J_qa_x", vec![6, 6]),
        ("J_x_qa", vec![6, 6]),
        ("cond_J", vec![]),
        ("tau_static", vec![6]),
        ("tau", vec![6]),
        ("F_x", vec![6]),
        ("M_x", vec![6, 6]),
        ("effective_mass", vec![]),
        ("body_masses", vec![7]),
        ("joint_positions", vec![6, 7, 3]),
    ] {
        assert_eq!(shape(&obj[key]), s, "{key}");
    }
    // At rest, joint velocities and accelerations vanish.
    assert!(numbers(&obj["qd"]).iter().chain(&numbers(&obj["qdd"])).all(|v| v.abs() < 1e-12));
}

#[test]
fn case_a_kinematics_match_spec() {
    let obj = case_a_json(true);
    assert!(numbers(&obj["residual"])[0] < 1e-9);

    // q: U/S representations may differ, so compare joint positions (docs/model.md §8.5); the
    // actuated angle q1 is unique and is compared directly.
    let q = numbers(&obj["q"]);
    assert!(q.iter().all(|v| *v > -std::f64::consts::PI && *v <= std::f64::consts::PI), "q wrapped");
    let q1: Vec<f64> = (0..6).map(|i| q[6 * i]).collect();
    assert_close("q1", &q1, &CASE_A_Q.map(|leg| leg[0]));

    let robot = Robot::new(&parse_robot_file(&case_a_file()).unwrap().description);
    let mut frames = LegFrames::default();
    let mut expected = Vec::new();
    for (i, leg_q) in CASE_A_Q.iter().enumerate() {
        leg_fk(&robot.legs[i], leg_q, &mut frames);
        for p in &frames.pos {
            expected.extend(robot.base_frames[i].transform_point(p).iter());
        }
    }
    assert_close("joint_positions", &numbers(&obj["joint_positions"]), &expected);

    assert_close("J_qa_x", &numbers(&obj["J_qa_x"]), J_QA_X.as_flattened());
    assert_close("J_x_qa", &numbers(&obj["J_x_qa"]), J_X_QA.as_flattened());
    // Printed with 4 decimals in docs/model.md §8.2.
    let cond = numbers(&obj["cond_J"])[0];
    assert!((cond - COND).abs() < 1e-4, "cond_J = {cond}");
}

#[test]
fn case_a_dynamics_match_spec() {
    let obj = case_a_json(true);
    assert_close("body_masses", &numbers(&obj["body_masses"]), &BODY_MASSES);
    assert_close("F_x", &numbers(&obj["F_x"]), &F_X);
    assert_close("tau", &numbers(&obj["tau"]), &TAU);
    assert_close("tau_static", &numbers(&obj["tau_static"]), &TAU_STATIC);
    assert_close("effective_mass", &numbers(&obj["effective_mass"]), &[EFFECTIVE_MASS]);
    assert_close("M_x", &numbers(&obj["M_x"]), M_X.as_flattened());

    // The static torques do not depend on the motion flags.
    let at_rest = case_a_json(false);
    assert_close("tau_static at rest", &numbers(&at_rest["tau_static"]), &numbers(&obj["tau_static"]));
    assert_close("tau at rest", &numbers(&at_rest["tau"]), &numbers(&obj["tau_static"]));
}

#[test]
fn readable_output_without_json() {
    let file = TempFile::new("toml", &case_a_file());
    let out = prfit(&["robot", file.path(), "--pose", CASE_A_POSE, "--start-deg", CASE_A_START]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    for heading in
        ["converged", "cond_J", "joint angles q", "J_qa_x", "J_x_qa", "tau_static", "M_x", "joint positions"]
    {
        assert!(text.contains(heading), "`{heading}` missing:\n{text}");
    }
    assert!(text.contains("73.39"), "{text}");
}

#[test]
fn unreachable_pose_exits_with_status_1() {
    let file = TempFile::new("toml", &case_a_file());
    let out = prfit(&["robot", file.path(), "--pose", "3,0,0.45,0,0,0"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(out.stdout.is_empty());
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("not reachable"), "{err}");
}
