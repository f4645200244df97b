//! docs/model.md §8 reference case A (TUBS Hexa2, `6-RUS:G6P4`) through the public pose analysis,
//! exactly as `prfit robot` computes it.

use nalgebra::{Matrix6, Vector3};
use prfit_core::analysis::{PoseQuery, analyze_pose};
use prfit_core::kinematics::{LegFrames, leg_fk, position_error};
use prfit_core::robot::Robot;
use prfit_testkit::case_a::{
    BODY_MASSES, CASE_A_MOTION, CASE_A_POSE, CASE_A_Q, CASE_A_START, COND, EFFECTIVE_MASS, F_X, J_QA_X,
    J_X_QA, M_X, POSITION_ERROR, TAU, TAU_STATIC, case_a_spec,
};

/// Tolerance of docs/model.md §8: `|actual − expected| ≤ tol·max(1, |expected|)`, relaxed to the printed
/// precision of the reference tables (9 significant digits).
fn close(actual: f64, expected: f64, tol: f64) -> bool {
    (actual - expected).abs() <= tol * expected.abs().max(1.0)
}

fn assert_all_close(actual: &[f64], expected: &[f64], tol: f64, what: &str) {
    assert_eq!(actual.len(), expected.len(), "{what}");
    for (k, (a, e)) in actual.iter().zip(expected).enumerate() {
        assert!(close(*a, *e, tol), "{what}[{k}]: {a} vs {e}");
    }
}

fn query(motion: bool) -> PoseQuery {
    let (xd, xdd) = if motion { CASE_A_MOTION } else { ([0.0; 6], [0.0; 6]) };
    PoseQuery { pose: CASE_A_POSE, velocity: xd, acceleration: xdd, start: CASE_A_START }
}

fn rows(m: &Matrix6<f64>) -> Vec<f64> {
    (0..6).flat_map(|r| (0..6).map(move |c| m[(r, c)])).collect()
}

/// Printed reference values carry 9 significant digits and the printed q leaves a 9e-9 residual.
const TOL: f64 = 2e-7;

#[test]
fn kinematics_match_reference() {
    let spec = case_a_spec();
    let a = analyze_pose(&spec, &query(false)).expect("Case A pose is reachable");
    assert!(a.converged);
    assert!(a.residual < 1e-10, "closure residual {}", a.residual);

    // Compare joint positions, not U/S angle representations (docs/model.md §8.5).
    let robot = Robot::new(&spec.description);
    for (i, q_ref) in CASE_A_Q.iter().enumerate() {
        let mut f = LegFrames::default();
        leg_fk(&robot.legs[i], q_ref, &mut f);
        for j in 0..7 {
            let p_ref = robot.base_frames[i].transform_point(&f.pos[j]);
            let p = Vector3::from(a.joint_positions[i][j]);
            assert!((p - p_ref).norm() < 1e-7, "leg {} point {j}: {p} vs {p_ref}", i + 1);
        }
        // The actuated angle is unique.
        assert!(close(a.q[i][0], q_ref[0], TOL), "leg {} q1", i + 1);
    }
    assert_all_close(&rows(&a.j_qa_x), J_QA_X.as_flattened(), TOL, "J_qa_x");
    assert_all_close(&rows(&a.j_x_qa), J_X_QA.as_flattened(), TOL, "J_x_qa");
    assert!(close(a.cond_j, COND, 1e-6), "cond {}", a.cond_j);
    let e = position_error(&a.j_x_qa);
    assert!(close(e, POSITION_ERROR, 1e-5), "position error {e}");
}

#[test]
fn dynamics_match_reference() {
    let spec = case_a_spec();
    let a = analyze_pose(&spec, &query(true)).expect("Case A pose is reachable");
    assert_all_close(&a.body_masses, &BODY_MASSES, TOL, "body masses");
    assert_all_close(&a.f_x, &F_X, TOL, "F_x dynamic");
    assert_all_close(&a.tau, &TAU, TOL, "tau dynamic");
    assert_all_close(&a.tau_static, &TAU_STATIC, TOL, "tau static");
    assert_all_close(&rows(&a.m_x), M_X.as_flattened(), TOL, "M_x");
    assert!(close(a.effective_mass, EFFECTIVE_MASS, 1e-7), "effective mass {}", a.effective_mass);

    let stat = analyze_pose(&spec, &query(false)).unwrap();
    assert_all_close(&stat.tau, &stat.tau_static, 1e-12, "tau at rest = tau_static");
}
