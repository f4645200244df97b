//! docs/model.md §8.4: the f1 kernel values of reference case A (`|f| = 140` N, no interaction-space
//! filter, world = base frame) — platform point E and the contact points of leg 1's crank (body 1)
//! and rod (body 3), sampled and exact — with the tolerance of §8:
//! `|actual − expected| ≤ 1e-6·max(1, |expected|)`, after polishing `q` (§8.5).

use nalgebra::{Matrix3, Matrix6, Matrix6x3, Vector3};
use prfit_core::evaluation::DetectionKernel;
use prfit_core::evaluation::detection::{
    contact_jacobian, contact_matrix_in_world, leg_contact_matrix, platform_contact_matrix,
    segment_contact_points,
};
use prfit_core::fixtures::case_a::{CASE_A_POSE, CASE_A_Q, case_a};
use prfit_core::kinematics::{
    IkRestarts, LEG_IK_MAX_ITER, LegFrames, PkmJacobians, closure_residual, pkm_ik,
};
use prfit_core::math::Pose;
use prfit_core::task::F1Mode;

/// Contact force magnitude (N, docs/model.md §8.4).
const FORCE: f64 = 140.0;

/// §8.4 platform point E: (sampled, exact) (Nm).
const PLATFORM: (f64, f64) = (11.9417352, 11.2127962);

/// §8.4 leg 1 rod (body 3) at 1/6, 1/2, 5/6 of its length: (sampled, exact) (Nm).
const ROD: [(f64, f64); 3] = [(2.97513825, 2.71157422), (8.92541475, 8.13472267), (14.8756912, 13.5578711)];

/// Tolerance of docs/model.md §8.
fn assert_close(actual: f64, expected: f64, what: &str) {
    assert!(
        (actual - expected).abs() <= 1e-6 * expected.abs().max(1.0),
        "{what}: {actual} vs {expected} (difference {:e})",
        actual - expected
    );
}

/// The Case A configuration, polished to a closure residual below 1e-12 (docs/model.md §8.5): the
/// leg frames (leg base frames) and the Jacobians.
fn polished() -> (prfit_core::robot::Robot, [LegFrames; 6], PkmJacobians) {
    let robot = case_a();
    let mut frames = [LegFrames::default(); 6];
    let t_0_e = Pose::from_xyz_euler(&CASE_A_POSE);
    pkm_ik(&robot, &t_0_e, &CASE_A_Q, LEG_IK_MAX_ITER, &IkRestarts::NONE, &mut frames)
        .expect("Case A is reachable");
    let residual = closure_residual(&robot, &t_0_e, &frames);
    assert!(residual < 1e-12, "closure residual {residual}");
    let jac = PkmJacobians::new(&robot, &CASE_A_POSE, &frames).expect("regular Jacobians");
    (robot, frames, jac)
}

fn kernels() -> [DetectionKernel; 2] {
    [DetectionKernel::new(FORCE, F1Mode::Sampled), DetectionKernel::new(FORCE, F1Mode::Exact)]
}

/// `B_C` (world = frame 0) and the segment vector (frame 0) of the contact points of `body` of leg 1.
fn leg1_contacts(body: usize) -> ([Matrix6x3<f64>; 3], Vector3<f64>) {
    let (robot, frames, jac) = polished();
    let f = &frames[0];
    let j_x_qa = jac.j_x_qa.expect("regular J_qa_x");
    let j_qi_qa: Matrix6<f64> = jac.j_qx[0] * j_x_qa;
    let r_0_a: Matrix3<f64> = robot.base_frames[0].rot;
    let b = segment_contact_points(f, body).map(|c| {
        contact_matrix_in_world(&leg_contact_matrix(&j_qi_qa, &contact_jacobian(f, body, &c)), &r_0_a)
    });
    (b, r_0_a * (f.pos[body + 1] - f.pos[body]))
}

#[test]
fn platform_point() {
    let (_, _, jac) = polished();
    let b = platform_contact_matrix(&jac.j_x_qa.expect("regular J_qa_x"));
    let [sampled, exact] = kernels();
    assert_close(sampled.platform(&b), PLATFORM.0, "E sampled");
    assert_close(exact.platform(&b), PLATFORM.1, "E exact");
    // World = base frame: rotating by R_W_0 = I changes nothing.
    assert_eq!(sampled.platform(&contact_matrix_in_world(&b, &Matrix3::identity())), sampled.platform(&b));
}

#[test]
fn leg1_rod_points() {
    let (b, segment) = leg1_contacts(3);
    let [sampled, exact] = kernels();
    for (k, (b, (want_sampled, want_exact))) in b.iter().zip(ROD).enumerate() {
        assert_close(sampled.segment(b, &segment), want_sampled, &format!("rod point {k} sampled"));
        assert_close(exact.segment(b, &segment), want_exact, &format!("rod point {k} exact"));
    }
}

#[test]
fn leg1_crank_points() {
    let (b, segment) = leg1_contacts(1);
    let [sampled, exact] = kernels();
    for (k, b) in b.iter().enumerate() {
        let s = sampled.segment(b, &segment);
        assert!(s.abs() <= 1e-6, "crank point {k} sampled: {s}");
        assert_eq!(exact.segment(b, &segment), 0.0, "crank point {k} exact");
    }
}
