//! SPEC.md §8 reference case A (TUBS Hexa2, `6-RUS:G6P4`) through the public pose analysis,
//! exactly as `prfit robot` computes it.

use nalgebra::{Matrix6, Vector3};
use prfit_core::analysis::{PoseQuery, analyze_pose};
use prfit_core::kinematics::{LegFrames, leg_fk, position_error};
use prfit_core::robot::Robot;
use prfit_testkit::robots::{CASE_A_POSE, CASE_A_START, case_a_spec};

/// Tolerance of SPEC.md §8: `|actual − expected| ≤ tol·max(1, |expected|)`, relaxed to the printed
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
    let (xd, xdd) = if motion {
        ([0.1, -0.05, 0.2, 0.3, -0.2, 0.1], [1.0, 0.5, -2.0, 2.0, 1.0, -1.5])
    } else {
        ([0.0; 6], [0.0; 6])
    };
    PoseQuery { pose: CASE_A_POSE, velocity: xd, acceleration: xdd, start: CASE_A_START }
}

const Q: [[f64; 6]; 6] = [
    [1.3716783, 2.96562119, 0.995261125, -0.203278759, 0.953157972, -1.45455993],
    [1.28611482, 2.94797123, 1.07048804, -0.183647843, 0.93997879, -1.42861039],
    [0.607071827, -1.89635737, 1.28767646, -0.963429232, 0.905734801, -3.09790854],
    [0.627753749, -2.08205, 1.25555118, -0.917883084, 0.743715522, -2.97714032],
    [0.371494142, 1.47869807, 1.37491854, 1.43463008, 1.57072488, 0.286099036],
    [0.33373317, 1.24570928, 1.36586902, 1.42040203, 1.8038345, 0.321066524],
];

const J_QA_X: [[f64; 6]; 6] = [
    [3.43320638, -0.47326236, -3.55786001, 0.170977778, 0.223114809, 0.0696564849],
    [3.31560785, -0.43830511, -3.37115747, -0.173087445, 0.178203348, -0.199196733],
    [-2.81635416, 2.58096179, -2.05849416, -0.183352152, 0.0242914442, 0.258385234],
    [-2.90769571, 2.66610851, -1.9091143, -0.00167106978, -0.129913003, -0.122932151],
    [-2.64037938, -2.92676231, -1.58338231, -0.0111016744, -0.0396290544, 0.146619306],
    [-2.63379781, -2.92054932, -1.62622385, 0.0890065497, 0.0153895328, -0.270154244],
];

const J_X_QA: [[f64; 6]; 6] = [
    [0.0234250488, 0.0997995851, -0.188597474, 0.0810956258, 0.112256104, -0.223906143],
    [0.0387369862, -0.0492434434, 0.0925307584, 0.073949147, -0.189763703, -0.00184247789],
    [-0.0874703193, -0.0945172976, 0.0696792352, -0.197027219, -0.189897901, 0.100376098],
    [2.21991456, -2.30056184, -0.827782964, 0.807697224, -0.723758348, 0.716627823],
    [0.901002311, -1.16704249, 4.71433021, -4.72473774, -5.09404775, 4.9870823],
    [0.662100047, -0.696095119, 0.414748885, -0.407072689, 1.57153415, -1.58278472],
];

const M_X: [[f64; 6]; 6] = [
    [4.03194615, -0.00448561612, -0.00318081036, 0.00284035139, 0.0147149016, -0.00367998263],
    [-0.00448561612, 3.94536361, 0.0189579618, -0.00737511211, -0.00345050962, 0.00650684473],
    [-0.00318081036, 0.0189579618, 4.01445568, 0.00246026783, -0.0106389031, 0.00289945711],
    [0.00284035139, -0.00737511211, 0.00246026783, 0.00662875962, 3.80418059e-05, -0.00150989179],
    [0.0150532611, -0.0043196034, -0.0110638574, 0.000100733472, 0.00647172066, -0.00156194328],
    [-0.000631544936, 0.00462699524, 0.001479252, -0.000352213877, 0.00106941788, 0.00841960769],
];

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

    // Compare joint positions, not U/S angle representations (SPEC.md §8.5).
    let robot = Robot::new(&spec.description);
    for (i, q_ref) in Q.iter().enumerate() {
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
    assert!(close(a.cond_j, 73.3967, 1e-6), "cond {}", a.cond_j);
    let e = position_error(&a.j_x_qa);
    assert!(close(e, 3.83444e-5, 1e-5), "position error {e}");
}

#[test]
fn dynamics_match_reference() {
    let spec = case_a_spec();
    let a = analyze_pose(&spec, &query(true)).expect("Case A pose is reachable");
    assert_all_close(
        &a.body_masses,
        &[0.0848230016, 0.0, 0.199334054, 0.0, 0.0, 0.0, 3.22900867],
        TOL,
        "body masses",
    );
    assert_all_close(
        &a.f_x,
        &[3.59644683, 1.85866462, 32.9014249, 0.036373441, -0.0673269564, -0.000310720985],
        TOL,
        "F_x dynamic",
    );
    assert_all_close(
        &a.tau,
        &[-2.69745329, -2.8520017, 1.44533647, -5.71246334, -5.87749563, 2.18120924],
        TOL,
        "tau dynamic",
    );
    assert_all_close(
        &a.tau_static,
        &[-3.61179637, -3.86950672, 2.42513983, -7.59345518, -7.25076211, 3.65884129],
        TOL,
        "tau static",
    );
    assert_all_close(&rows(&a.m_x), M_X.as_flattened(), TOL, "M_x");
    assert!(close(a.effective_mass, 4.0333374, 1e-7), "effective mass {}", a.effective_mass);

    let stat = analyze_pose(&spec, &query(false)).unwrap();
    assert_all_close(&stat.tau, &stat.tau_static, 1e-12, "tau at rest = tau_static");
}
