//! Criterion benches of the kinematics and dynamics kernels (docs/model.md §10.3), for 6-RUS (Case A)
//! and 6-RRRS: cold and warm leg IK, full 6-leg IK with `J_qa_x`, and dynamics per sample.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use prfit_core::analysis::RobotSpec;
use prfit_core::dynamics::{LegState, RobotInertia, effective_mass, pkm_inverse_dynamics, pkm_mass_matrix};
use prfit_core::kinematics::{
    FrameMotion, IkRestarts, LEG_IK_MAX_ITER, LegFrames, PkmJacobians, TRAJ_IK_MAX_ITER, leg_ik, pkm_ik,
    pkm_joint_motion, platform_motion,
};
use prfit_core::math::Pose;
use prfit_core::robot::Robot;
use prfit_testkit::case_a::case_a_spec;
use prfit_testkit::robots::{reachable_pose, rrrs_spec};
use prfit_testkit::sample::evaluate_sample;

/// A small joint offset (rad) as left by one trajectory sample of smooth motion.
const WARM_OFFSET: f64 = 2e-3;

fn bench_robot(c: &mut Criterion, name: &str, spec: &RobotSpec) {
    let robot = Robot::new(&spec.description);
    let inertia = RobotInertia::new(&robot, &spec.inertia);
    let (x, q) = reachable_pose(&robot).expect("reachable bench pose");
    let t_0_e = Pose::from_xyz_euler(&x);
    let target = robot.leg_target(0, &robot.platform_pose(&t_0_e));
    let warm: [[f64; 6]; 6] = q.map(|leg| leg.map(|v| v + WARM_OFFSET));
    let mut frames = [LegFrames::default(); 6];
    let mut group = c.benchmark_group(name);

    group.bench_function("leg_ik_cold", |b| {
        b.iter(|| leg_ik(&robot.legs[0], black_box(&target), &[0.3; 6], LEG_IK_MAX_ITER, &mut frames[0]))
    });
    group.bench_function("leg_ik_warm", |b| {
        b.iter(|| leg_ik(&robot.legs[0], black_box(&target), &warm[0], TRAJ_IK_MAX_ITER, &mut frames[0]))
    });
    group.bench_function("pkm_ik_warm_and_j_qa_x", |b| {
        b.iter(|| {
            let sol =
                pkm_ik(&robot, black_box(&t_0_e), &warm, TRAJ_IK_MAX_ITER, &IkRestarts::NONE, &mut frames);
            let jac = PkmJacobians::new(&robot, &x, &frames).expect("regular pose");
            (sol.is_ok(), jac.cond())
        })
    });

    let ee = FrameMotion { x, xd: [0.1, -0.05, 0.2, 0.3, -0.2, 0.1], xdd: [1.0, 0.5, -2.0, 2.0, 1.0, -1.5] };
    pkm_ik(&robot, &t_0_e, &q, LEG_IK_MAX_ITER, &IkRestarts::NONE, &mut frames).expect("reachable");
    let jac = PkmJacobians::new(&robot, &x, &frames).expect("regular pose");
    group.bench_function("dynamics_tau_and_m_x", |b| {
        b.iter(|| {
            let legs = pkm_joint_motion(&robot, &jac, &frames, &ee.xd, &ee.xdd);
            let platform = platform_motion(&robot, black_box(&ee)).expect("regular");
            let j_p = jac.platform_blocks(&robot, &platform.x);
            let states: [LegState; 6] =
                std::array::from_fn(|i| LegState { q: q[i], qd: legs[i].qd.into(), qdd: legs[i].qdd.into() });
            let d = pkm_inverse_dynamics(&robot, &inertia, &j_p, &states, &platform).expect("regular");
            let m_x = pkm_mass_matrix(&robot, &inertia, &j_p, &q, &platform.x).expect("regular");
            (d.tau_a, effective_mass(&m_x))
        })
    });
    group.bench_function("full_sample", |b| {
        b.iter(|| {
            evaluate_sample(
                &robot,
                &inertia,
                spec.inertia.yield_strength,
                &spec.inertia.section,
                black_box(&ee),
                &warm,
                &mut frames,
            )
        })
    });
    group.finish();
}

fn kinematics(c: &mut Criterion) {
    bench_robot(c, "6-RUS", &case_a_spec());
    bench_robot(c, "6-RRRS", &rrrs_spec());
}

criterion_group!(benches, kinematics);
criterion_main!(benches);
