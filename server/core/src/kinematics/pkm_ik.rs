//! Inverse kinematics of the whole parallel robot at one end-effector pose (docs/model.md §2.2): six
//! independent leg problems, solved in leg order; the first failing leg stops the solve.

use super::leg_fk::LegFrames;
use super::leg_ik::{IkRestarts, LegIkRestartFailure, leg_ik_restarts};
use crate::math::Pose;
use crate::robot::Robot;

/// Joint angles of all legs that close the robot at one pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PkmIkSolution {
    /// `q[i][j]` = joint j + 1 of leg i + 1 (rad, not wrapped).
    pub q: [[f64; 6]; 6],
    /// Iterations of the successful attempt per leg.
    pub iterations: [usize; 6],
}

/// A leg whose IK failed; legs after it were not attempted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PkmIkFailure {
    /// 1-based index of the failed leg.
    pub leg: usize,
    /// Details of the failure.
    pub failure: LegIkRestartFailure,
}

/// IK of all six legs at the end-effector pose `t_0_e` (frame 0), from the start angles `q0[i]`
/// of each leg, with the restart policy `restarts` (use [`IkRestarts::NONE`] for plain Newton).
/// Legs are solved in order 1..6 (docs/model.md §2.2); on success `frames[i]` holds the forward
/// kinematics of leg i in its base frame `A_i`.
pub fn pkm_ik(
    robot: &Robot,
    t_0_e: &Pose,
    q0: &[[f64; 6]; 6],
    max_iter: usize,
    restarts: &IkRestarts,
    frames: &mut [LegFrames; 6],
) -> Result<PkmIkSolution, PkmIkFailure> {
    let t_0_p = robot.platform_pose(t_0_e);
    let mut sol = PkmIkSolution { q: [[0.0; 6]; 6], iterations: [0; 6] };
    for i in 0..6 {
        let target = robot.leg_target(i, &t_0_p);
        match leg_ik_restarts(&robot.legs[i], &target, &q0[i], max_iter, restarts, i + 1, &mut frames[i]) {
            Ok(leg) => {
                sol.q[i] = leg.q;
                sol.iterations[i] = leg.iterations;
            }
            Err(failure) => return Err(PkmIkFailure { leg: i + 1, failure }),
        }
    }
    Ok(sol)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::case_a::{CASE_A_POSE, CASE_A_Q, CASE_A_START, case_a};
    use crate::fixtures::robots::{CHAIN_STRUCTURES, assemble, chain_robot, frames_of};
    use crate::kinematics::closure::closure_residual;
    use crate::kinematics::leg_ik::{LEG_IK_MAX_ITER, LegIkFailureKind};
    use crate::math::{SplitMix64, wrap_angle};

    /// Largest distance between corresponding joint points (frame origins, frame 0) of two solutions.
    fn joint_point_distance(robot: &Robot, a: &[[f64; 6]; 6], b: &[[f64; 6]; 6]) -> f64 {
        let (fa, fb) = (frames_of(robot, a), frames_of(robot, b));
        let mut d = 0.0_f64;
        for i in 0..6 {
            for j in 0..7 {
                d = d.max((fa[i].pos[j] - fb[i].pos[j]).norm());
            }
        }
        d
    }

    #[test]
    fn case_a_joint_angles_match_reference() {
        let robot = case_a();
        let t_0_e = Pose::from_xyz_euler(&CASE_A_POSE);
        let mut frames = [LegFrames::default(); 6];
        let sol = pkm_ik(&robot, &t_0_e, &[CASE_A_START; 6], LEG_IK_MAX_ITER, &IkRestarts::NONE, &mut frames)
            .expect("Case A is reachable from its start");
        assert!(closure_residual(&robot, &t_0_e, &frames) < 1e-9);
        // Printed values leave a closure residual of up to 9e-9, amplified by cond(Φ_q,i) ≤ 50 into
        // angle differences of up to 2.6e-7 (leg 6): docs/model.md §8 tolerance 1e-6·max(1, |q|), and 5e-7.
        for i in 0..6 {
            for j in 0..6 {
                let d = wrap_angle(sol.q[i][j]) - CASE_A_Q[i][j];
                assert!(
                    d.abs() <= 1e-6 * CASE_A_Q[i][j].abs().max(1.0),
                    "leg {} joint {}: {d:e}",
                    i + 1,
                    j + 1
                );
                assert!(d.abs() < 5e-7, "leg {} joint {}: {d:e}", i + 1, j + 1);
            }
        }
        // Polished reference = the same root.
        let mut polished = [LegFrames::default(); 6];
        let p = pkm_ik(&robot, &t_0_e, &CASE_A_Q, LEG_IK_MAX_ITER, &IkRestarts::NONE, &mut polished).unwrap();
        assert!(closure_residual(&robot, &t_0_e, &polished) < 1e-12);
        for i in 0..6 {
            for j in 0..6 {
                assert!((wrap_angle(sol.q[i][j]) - wrap_angle(p.q[i][j])).abs() < 1e-8);
            }
        }
        assert!(joint_point_distance(&robot, &sol.q, &p.q) < 1e-9);
    }

    #[test]
    fn case_a_noisy_start_returns_the_same_solution() {
        let robot = case_a();
        let t_0_e = Pose::from_xyz_euler(&CASE_A_POSE);
        let mut frames = [LegFrames::default(); 6];
        let q = pkm_ik(&robot, &t_0_e, &CASE_A_Q, LEG_IK_MAX_ITER, &IkRestarts::NONE, &mut frames).unwrap().q;
        let mut rng = SplitMix64::new(2024);
        for _ in 0..5 {
            let noisy = q.map(|leg| leg.map(|v| v + if rng.next_f64() < 0.5 { -0.05 } else { 0.05 }));
            let s = pkm_ik(&robot, &t_0_e, &noisy, LEG_IK_MAX_ITER, &IkRestarts::NONE, &mut frames).unwrap();
            for i in 0..6 {
                for j in 0..6 {
                    assert!((s.q[i][j] - q[i][j]).abs() < 1e-8, "leg {} joint {}", i + 1, j + 1);
                }
            }
        }
    }

    #[test]
    fn every_test_robot_assembles_with_small_closure_residual() {
        for name in CHAIN_STRUCTURES {
            let robot = chain_robot(name);
            let (x, q) = assemble(&robot).unwrap_or_else(|| panic!("{name} has no reachable test pose"));
            let t_0_e = Pose::from_xyz_euler(&x);
            let frames = frames_of(&robot, &q);
            let r = closure_residual(&robot, &t_0_e, &frames);
            assert!(r < 1e-9, "{name}: residual {r:e}");
        }
    }

    #[test]
    fn failing_leg_is_reported_by_index() {
        let robot = case_a();
        // Far above the base: no leg reaches; leg 1 is the first and stops the solve.
        let t_0_e = Pose::from_xyz_euler(&[0.0, 0.0, 3.0, 0.0, 0.0, 0.0]);
        let mut frames = [LegFrames::default(); 6];
        let e = pkm_ik(&robot, &t_0_e, &[CASE_A_START; 6], LEG_IK_MAX_ITER, &IkRestarts::NONE, &mut frames)
            .unwrap_err();
        assert_eq!(e.leg, 1);
        assert_ne!(e.failure.last.kind, LegIkFailureKind::OutsideLimits);
        // Only leg 6 is given an impossible iteration budget through a far start: legs 1..5 from
        // the solution, leg 6 from a distant start with one iteration.
        let t_0_e = Pose::from_xyz_euler(&CASE_A_POSE);
        let mut q0 = CASE_A_Q;
        q0[5] = [3.0, -2.0, 1.0, 0.0, 0.5, 2.0];
        let e = pkm_ik(&robot, &t_0_e, &q0, 1, &IkRestarts::NONE, &mut frames).unwrap_err();
        assert_eq!(e.leg, 6);
    }
}
