//! Trajectory IK (docs/model.md §2.4) along jerk-limited task trajectories (docs/model.md §4.1) on Case A and
//! every chain test robot: no events, rounding-level closure residuals, bounded condition numbers.

use prfit_core::fixtures::robots::{assembled_robots, pose_path};
use prfit_core::kinematics::{FrameMotion, TrajEventLog, TrajIkLimits, TrajIkState, closure_residual};
use prfit_core::math::Pose;
use prfit_core::task::{Trajectory, TrajectoryLimits, TrajectorySample};

fn sample_motion(s: &TrajectorySample) -> FrameMotion {
    FrameMotion { x: s.x, xd: s.xd, xdd: s.xdd }
}

#[test]
fn follows_jerk_limited_trajectories_with_rounding_level_residuals() {
    let limits = TrajIkLimits::DEFAULT;
    let (mut iterations, mut legs_solved) = (0usize, 0usize);
    let clock = std::time::Instant::now();
    for (name, robot, x0, q0) in assembled_robots() {
        let keys = [x0, pose_path(&x0, 0.5), pose_path(&x0, 1.0), x0];
        let traj = Trajectory::new(&keys, &TrajectoryLimits::HRC).unwrap();
        let samples = traj.samples();
        let mut state = TrajIkState::new();
        let mut log = TrajEventLog::default();
        log.record(0, state.start(&robot, &sample_motion(&samples[0]), &q0, &limits));
        let mut max_jump = 0.0_f64;
        for (k, s) in samples.iter().enumerate().skip(1) {
            let ev = state.step(&robot, &sample_motion(s), traj.limits().ts, &limits);
            log.record(k, ev);
            assert!(ev.is_empty(), "{name} sample {k}: {ev:?}");
            assert_eq!(state.sample, k);
            let r = closure_residual(&robot, &Pose::from_xyz_euler(&s.x), &state.frames);
            assert!(r < 1e-10, "{name} sample {k}: residual {r:e}");
            max_jump = max_jump.max(state.jump);
            iterations += state.iterations.iter().sum::<usize>();
            legs_solved += 6;
            assert!(state.fallback.iter().all(|f| !f));
            let jac = state.jac.as_ref().unwrap();
            let (c, e) = (state.cond, jac.cond());
            assert!(c >= e * (1.0 - 1e-12) && c <= 6.0 * e, "{name}: κ_F bound {c} vs {e}");
            for i in 0..6 {
                let (c, e) = (state.cond_phi_q[i], jac.cond_phi_q(i));
                assert!(c >= e * (1.0 - 1e-12) && c <= 6.0 * e, "{name}: κ_F bound {c} vs {e}");
                let (c, e) = (state.cond_leg[i], jac.cond_leg(i));
                assert!(c >= e * (1.0 - 1e-12) && c <= 6.0 * e, "{name}: κ_F bound {c} vs {e}");
            }
        }
        assert_eq!(log.earliest(), None);
        assert!(max_jump < 1e-3, "{name}: jump {max_jump:e}");
    }
    let average = iterations as f64 / legs_solved as f64;
    let per_sample = clock.elapsed().as_secs_f64() * 6e6 / legs_solved as f64;
    println!(
        "trajectory IK: {average:.3} Newton iterations per leg and sample, {per_sample:.1} µs per sample"
    );
    assert!(average <= 2.0, "average {average}");
}
