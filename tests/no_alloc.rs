//! The per-sample kinematics/dynamics path performs no heap allocation (docs/model.md §10.2 rule 1).

use prfit_core::dynamics::RobotInertia;
use prfit_core::evaluation::{Model, Stage, Workspace, evaluate};
use prfit_core::kinematics::{FrameMotion, LegFrames};
use prfit_core::math::SplitMix64;
use prfit_core::robot::Robot;
use prfit_core::task::Task;
use prfit_testkit::alloc_counter::{CountingAllocator, allocations_during};
use prfit_testkit::case_a::case_a_spec;
use prfit_testkit::robots::{reachable_pose, rrrs_spec};
use prfit_testkit::sample::evaluate_sample;
use prfit_testkit::valid::VALID;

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
fn particle_evaluation_does_not_allocate() {
    let model = Model::compile("6-RUS:G6P4", Task::hrc(), "hrc").expect("admitted structure");
    let mut ws = Workspace::new(&model);
    let layout = model.layout();
    let mut rng = SplitMix64::new(11);
    let valid = VALID.iter().find(|s| s.structure == "6-RUS:G6P4").expect("valid 6-RUS:G6P4 particles");
    let mut particles: Vec<Vec<f64>> = valid.particles.iter().map(|p| p.to_vec()).collect();
    for _ in 0..40 {
        particles.push(layout.parameters().iter().map(|p| rng.uniform(p.lower, p.upper)).collect());
    }
    particles.push(vec![f64::NAN; 13]);
    // Warm-up: the workspace is allocated at construction; evaluation must reuse it.
    let first = evaluate(&model, valid.particles[0], &mut ws);
    assert_eq!(first.stage, Stage::Valid, "{first:?}");
    for p in &particles {
        let (n, e) = allocations_during(|| evaluate(&model, p, &mut ws));
        assert_eq!(n, 0, "{:?} allocated {n} times", e.stage);
    }
}

#[test]
fn counter_sees_allocations() {
    let (n, v) = allocations_during(|| vec![1.0_f64; 16]);
    assert!(n >= 1 && v.len() == 16);
}
