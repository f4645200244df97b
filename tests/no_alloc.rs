//! The per-sample kinematics/dynamics path performs no heap allocation (SPEC.md §10.2 rule 1).

use prfit_core::dynamics::RobotInertia;
use prfit_core::kinematics::{FrameMotion, LegFrames};
use prfit_core::robot::Robot;
use prfit_testkit::alloc_counter::{CountingAllocator, allocations_during};
use prfit_testkit::robots::{case_a_spec, reachable_pose, rrrs_spec};
use prfit_testkit::sample::evaluate_sample;

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

#[test]
fn per_sample_path_does_not_allocate() {
    for spec in [case_a_spec(), rrrs_spec()] {
        let robot = Robot::new(&spec.description);
        let inertia = RobotInertia::new(&robot, &spec.inertia);
        let (x0, q0) = reachable_pose(&robot).expect("reachable pose");
        let mut frames = [LegFrames::default(); 6];
        let mut q = q0;
        let mut total = 0;
        for k in 1..=50 {
            let t = 0.01 * k as f64;
            let mut ee = FrameMotion { x: x0, xd: [0.05, -0.02, 0.03, 0.1, -0.05, 0.08], xdd: [0.5; 6] };
            for c in 0..6 {
                ee.x[c] += ee.xd[c] * t;
            }
            let (n, out) = allocations_during(|| {
                evaluate_sample(
                    &robot,
                    &inertia,
                    spec.inertia.yield_strength,
                    &spec.inertia.section,
                    &ee,
                    &q,
                    &mut frames,
                )
            });
            let out = out.expect("sample evaluates");
            assert!(out.stress_ratio.is_finite() && out.effective_mass > 0.0);
            q = out.q;
            total += n;
        }
        assert_eq!(total, 0, "{}: heap allocations on the per-sample path", spec.description.structure);
    }
}

#[test]
fn counter_sees_allocations() {
    let (n, v) = allocations_during(|| vec![1.0_f64; 16]);
    assert!(n >= 1 && v.len() == 16);
}
