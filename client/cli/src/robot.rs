//! `prfit robot FILE --pose ...`: kinematics and dynamics of one robot at one pose
//! (docs/interfaces.md §2).

use std::fs;
use std::io::{self, Write};
use std::path::PathBuf;

use nalgebra::Matrix6;
use prfit_core::analysis::{PoseAnalysis, PoseError, PoseQuery, analyze_pose};
use prfit_core::input::parse_robot_file;
use serde::Serialize;

use crate::error::CliError;
use crate::lists::parse_list;
use crate::table::{labelled, write_row, write_table};

/// Arguments of `prfit robot`. List values may begin with `-` (`--pose -0.1,0,1,0,0,0`).
#[derive(Debug, clap::Args)]
pub struct RobotArgs {
    /// Robot file (TOML, docs/interfaces.md §1).
    #[arg(value_name = "FILE")]
    file: PathBuf,

    /// End-effector pose in the base frame: position X,Y,Z (m) and XYZ Euler angles RX,RY,RZ (deg).
    #[arg(long, value_name = "X,Y,Z,RX,RY,RZ", allow_hyphen_values = true, value_parser = parse_list::<6>)]
    pose: [f64; 6],

    /// Pose velocity: VX,VY,VZ (m/s) and Euler-angle rates WX,WY,WZ (rad/s).
    #[arg(
        long,
        value_name = "VX,VY,VZ,WX,WY,WZ",
        allow_hyphen_values = true,
        value_parser = parse_list::<6>,
        default_value = "0,0,0,0,0,0"
    )]
    velocity: [f64; 6],

    /// Pose acceleration: AX,AY,AZ (m/s²) and Euler-angle accelerations BX,BY,BZ (rad/s²).
    #[arg(
        long,
        value_name = "AX,AY,AZ,BX,BY,BZ",
        allow_hyphen_values = true,
        value_parser = parse_list::<6>,
        default_value = "0,0,0,0,0,0"
    )]
    acceleration: [f64; 6],

    /// IK start angles Q1..Q6 for every leg (deg); they pick the assembly mode. Default: the
    /// per-leg start angles of the file's `[robot.assembly]`, else all zero.
    #[arg(long = "start-deg", value_name = "Q1,..,Q6", allow_hyphen_values = true, value_parser = parse_list::<6>)]
    start_deg: Option<[f64; 6]>,

    /// Print one JSON object (SI units, radians) instead of tables.
    #[arg(long)]
    json: bool,
}

impl RobotArgs {
    /// The query in SI units and radians (pose angles and start angles are given in degrees).
    fn query(&self) -> PoseQuery {
        let mut pose = self.pose;
        for phi in &mut pose[3..] {
            *phi = phi.to_radians();
        }
        PoseQuery {
            pose,
            velocity: self.velocity,
            acceleration: self.acceleration,
            start: self.start_deg.unwrap_or_default().map(f64::to_radians),
        }
    }
}

/// Runs `prfit robot`: reads and parses the robot file, analyses the pose, prints the result.
/// An unreachable pose is an error (exit status 1); so is a result whose IK did not converge,
/// which is still printed.
pub fn run(args: &RobotArgs) -> Result<(), CliError> {
    let path = args.file.display();
    let text = fs::read_to_string(&args.file)
        .map_err(|e| CliError::Input(format!("cannot read robot file `{path}`: {e}")))?;
    let mut spec = parse_robot_file(&text).map_err(|e| CliError::Input(format!("{path}: {e}")))?;
    if args.start_deg.is_some() {
        // The flag's start angles replace the file's per-leg ones.
        spec.ik_start = None;
    }
    let query = args.query();
    let analysis = analyze_pose(&spec, &query).map_err(|e| {
        if matches!(e, PoseError::Unreachable { .. }) {
            CliError::Unreachable(e.to_string())
        } else {
            CliError::Input(e.to_string())
        }
    })?;
    let mut out = io::stdout().lock();
    if args.json {
        serde_json::to_writer(&mut out, &RobotJson::new(&analysis)).map_err(io::Error::from)?;
        writeln!(out)?;
    } else {
        write_report(&mut out, &spec.description.structure.to_string(), &query, &analysis)?;
    }
    out.flush()?;
    if !analysis.converged {
        // The result is printed for inspection, but the contract is a non-zero exit.
        return Err(CliError::Unreachable(format!(
            "pose not reachable: inverse kinematics did not converge for all legs (residual {:e})",
            analysis.residual
        )));
    }
    Ok(())
}

/// Row-major nested arrays of a 6×6 matrix.
fn rows(m: &Matrix6<f64>) -> [[f64; 6]; 6] {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

/// The JSON object of docs/interfaces.md §2, keys in table order (non-finite numbers print as `null`).
#[derive(Serialize)]
#[allow(non_snake_case)]
struct RobotJson<'a> {
    converged: bool,
    residual: f64,
    q: &'a [[f64; 6]; 6],
    qd: &'a [[f64; 6]; 6],
    qdd: &'a [[f64; 6]; 6],
    J_qa_x: [[f64; 6]; 6],
    J_x_qa: [[f64; 6]; 6],
    cond_J: f64,
    tau_static: &'a [f64; 6],
    tau: &'a [f64; 6],
    F_x: &'a [f64; 6],
    M_x: [[f64; 6]; 6],
    effective_mass: f64,
    body_masses: &'a [f64; 7],
    joint_positions: &'a [[[f64; 3]; 7]; 6],
}

impl<'a> RobotJson<'a> {
    fn new(a: &'a PoseAnalysis) -> Self {
        Self {
            converged: a.converged,
            residual: a.residual,
            q: &a.q,
            qd: &a.qd,
            qdd: &a.qdd,
            J_qa_x: rows(&a.j_qa_x),
            J_x_qa: rows(&a.j_x_qa),
            cond_J: a.cond_j,
            tau_static: &a.tau_static,
            tau: &a.tau,
            F_x: &a.f_x,
            M_x: rows(&a.m_x),
            effective_mass: a.effective_mass,
            body_masses: &a.body_masses,
            joint_positions: &a.joint_positions,
        }
    }
}

const LEGS: [&str; 6] = ["leg 1", "leg 2", "leg 3", "leg 4", "leg 5", "leg 6"];
const JOINTS: [&str; 6] = ["q1", "q2", "q3", "q4", "q5", "q6"];
const POSE: [&str; 6] = ["x", "y", "z", "phi1", "phi2", "phi3"];
const POSE_RATE: [&str; 6] = ["vx", "vy", "vz", "phid1", "phid2", "phid3"];
const POSE_ACCELERATION: [&str; 6] = ["ax", "ay", "az", "phidd1", "phidd2", "phidd3"];
const WRENCH: [&str; 6] = ["Fx", "Fy", "Fz", "Mx", "My", "Mz"];

/// The readable report: the same quantities as the JSON object, as tables.
fn write_report(
    out: &mut impl Write,
    structure: &str,
    query: &PoseQuery,
    a: &PoseAnalysis,
) -> io::Result<()> {
    writeln!(out, "structure   {structure}")?;
    let motion = [query.pose, query.velocity, query.acceleration];
    write_table(
        out,
        "pose x, xd, xdd (m, rad; Euler-angle rates)",
        &POSE,
        labelled(&["x", "xd", "xdd"], &motion),
    )?;
    writeln!(out)?;
    writeln!(out, "{:<12}{:>14}", "converged", if a.converged { "yes" } else { "no" })?;
    write_row(out, "residual", &[a.residual])?;
    write_row(out, "cond_J", &[a.cond_j])?;
    write_row(out, "eff. mass kg", &[a.effective_mass])?;

    write_table(out, "joint angles q (rad)", &JOINTS, labelled(&LEGS, &a.q))?;
    write_table(out, "joint velocities qd (rad/s)", &JOINTS, labelled(&LEGS, &a.qd))?;
    write_table(out, "joint accelerations qdd (rad/s^2)", &JOINTS, labelled(&LEGS, &a.qdd))?;
    write_table(out, "J_qa_x (rows = legs)", &POSE_RATE, labelled(&LEGS, &rows(&a.j_qa_x)))?;
    write_table(out, "J_x_qa (columns = legs)", &LEGS, labelled(&POSE_RATE, &rows(&a.j_x_qa)))?;
    let torques = [a.tau_static, a.tau];
    write_table(out, "actuator torques (Nm)", &LEGS, labelled(&["tau_static", "tau"], &torques))?;
    write_table(out, "platform wrench (N; Nm about P; base frame)", &WRENCH, labelled(&["F_x"], &[a.f_x]))?;
    write_table(out, "platform mass matrix M_x", &POSE_ACCELERATION, labelled(&WRENCH, &rows(&a.m_x)))?;
    let bodies = ["body 1", "body 2", "body 3", "body 4", "body 5", "body 6", "platform"];
    write_table(out, "body masses (kg)", &bodies, labelled(&["m"], &[a.body_masses]))?;
    let points = a.joint_positions.iter().enumerate().flat_map(|(i, leg)| {
        leg.iter().enumerate().map(move |(j, p)| (format!("leg {} O{j}", i + 1), &p[..]))
    });
    write_table(out, "joint positions (m, base frame; O0 = leg base)", &["x", "y", "z"], points)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> PoseAnalysis {
        let m = Matrix6::from_fn(|i, j| (10 * i + j) as f64);
        PoseAnalysis {
            converged: true,
            residual: 1e-13,
            q: [[0.5; 6]; 6],
            qd: [[0.0; 6]; 6],
            qdd: [[0.0; 6]; 6],
            j_qa_x: m,
            j_x_qa: m.transpose(),
            cond_j: f64::NAN,
            tau_static: [1.0; 6],
            tau: [2.0; 6],
            f_x: [3.0; 6],
            m_x: m,
            effective_mass: 4.0,
            body_masses: [0.1; 7],
            joint_positions: [[[0.25; 3]; 7]; 6],
        }
    }

    #[test]
    fn json_keys_order_and_layout() {
        let a = sample();
        let v = serde_json::to_value(RobotJson::new(&a)).unwrap();
        let text = serde_json::to_string(&RobotJson::new(&a)).unwrap();
        // docs/interfaces.md §2 order.
        let keys: Vec<&str> = "converged residual q qd qdd J_qa_x J_x_qa cond_J tau_static tau F_x M_x \
                               effective_mass body_masses joint_positions"
            .split_whitespace()
            .collect();
        assert_eq!(v.as_object().unwrap().len(), keys.len());
        let mut at = 0;
        for k in keys {
            let pos = text.find(&format!("\"{k}\":")).unwrap_or_else(|| panic!("{k} missing"));
            assert!(pos >= at, "{k} out of order");
            at = pos;
        }
        // Row-major matrices; non-finite numbers become null.
        assert_eq!(v["J_qa_x"][1][2], 12.0);
        assert_eq!(v["J_x_qa"][1][2], 21.0);
        assert!(v["cond_J"].is_null());
        assert_eq!(v["joint_positions"].as_array().unwrap().len(), 6);
        assert_eq!(v["joint_positions"][5].as_array().unwrap().len(), 7);
    }

    #[test]
    fn readable_report_has_every_quantity() {
        let mut out = Vec::new();
        write_report(&mut out, "6-RUS:G6P4", &PoseQuery::default(), &sample()).unwrap();
        let text = String::from_utf8(out).unwrap();
        for heading in [
            "6-RUS:G6P4",
            "converged",
            "residual",
            "cond_J",
            "joint angles q",
            "qd",
            "qdd",
            "J_qa_x",
            "J_x_qa",
            "tau_static",
            "F_x",
            "M_x",
            "body masses",
            "leg 6 O6",
        ] {
            assert!(text.contains(heading), "`{heading}` missing:\n{text}");
        }
    }

    #[test]
    fn query_converts_degrees() {
        let args = RobotArgs {
            file: PathBuf::from("x.toml"),
            pose: [0.1, 0.2, 0.3, 90.0, -180.0, 45.0],
            velocity: [1.0; 6],
            acceleration: [2.0; 6],
            start_deg: Some([60.0, -120.0, 0.0, 0.0, 0.0, 0.0]),
            json: false,
        };
        let q = args.query();
        let d = std::f64::consts::PI / 180.0;
        assert_eq!(q.pose[..3], [0.1, 0.2, 0.3]);
        assert!((q.pose[3] - 90.0 * d).abs() < 1e-15 && (q.pose[4] + 180.0 * d).abs() < 1e-15);
        // Velocity and acceleration angular parts are rad/s Euler rates: passed unchanged.
        assert_eq!((q.velocity, q.acceleration), ([1.0; 6], [2.0; 6]));
        assert!((q.start[1] + 120.0 * d).abs() < 1e-15);
        let zeros = RobotArgs { start_deg: None, ..args };
        assert_eq!(zeros.query().start, [0.0; 6]);
    }
}
