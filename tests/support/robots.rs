//! Reference robots for integration tests and benches: the TUBS Hexa2 robot of SPEC.md §8
//! (Case A) and a generic 6-RRRS robot, each with a reachable, well-conditioned pose.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::Vector3;
use prfit_core::analysis::RobotSpec;
use prfit_core::dynamics::InertialModel;
use prfit_core::kinematics::{
    IkRestarts, LEG_IK_MAX_ITER, LegFrames, PkmJacobians, RestartSeed, leg_ik::PURPOSE_LEG_IK_RESTART, pkm_ik,
};
use prfit_core::math::Pose;
use prfit_core::robot::{CouplingParams, GRAVITY_WORLD, Mounting, Robot, RobotDescription};

const DEG: f64 = PI / 180.0;

/// A floor-mounted robot description without base or end-effector offsets.
fn description(
    structure: &str,
    pkin: &[f64],
    base: CouplingParams,
    platform: CouplingParams,
) -> RobotDescription {
    let structure: prfit_core::robot::Structure = structure.parse().expect("valid structure name");
    RobotDescription {
        structure,
        leg: structure.chain.mdh(pkin),
        base,
        platform,
        mounting: Mounting::Floor,
        base_position: Vector3::zeros(),
        base_rotation: Vector3::zeros(),
        ee_position: Vector3::zeros(),
        ee_rotation: Vector3::zeros(),
        gravity: GRAVITY_WORLD,
    }
}

/// TUBS Hexa2 `6-RUS:G6P4` with the SPEC.md §3.4 inertial defaults (SPEC.md §8.1).
pub fn case_a_spec() -> RobotSpec {
    RobotSpec {
        description: description(
            "6-RUS:G6P4",
            &[0.240, 0.564, FRAC_PI_2, FRAC_PI_2, 0.0, 0.0, 0.0],
            CouplingParams { radius: 0.360, pair_distance: 0.1032, angle: 0.0 },
            CouplingParams { radius: 0.05196, pair_distance: 0.1032, angle: 0.0 },
        ),
        inertia: InertialModel::default(),
        joint_limits: None,
    }
}

/// Case A pose `x = [0.15, 0.05, 0.45, 10°, −10°, 5°]` (m; rad, SPEC.md §8.1).
pub const CASE_A_POSE: [f64; 6] = [0.15, 0.05, 0.45, 10.0 * DEG, -10.0 * DEG, 5.0 * DEG];

/// Case A IK start of every leg: `q_1 = 60°`, `q_2 = −120°`, others 0 (SPEC.md §8.1).
pub const CASE_A_START: [f64; 6] = [60.0 * DEG, -120.0 * DEG, 0.0, 0.0, 0.0, 0.0];

/// A generic `6-RRRS:G2P1` robot with nonzero offsets everywhere.
pub fn rrrs_spec() -> RobotSpec {
    RobotSpec {
        description: description(
            "6-RRRS:G2P1",
            &[0.2, 0.25, 0.2, 1.2, 0.7, 1.0, 0.0, 0.03, 0.02, 0.04],
            CouplingParams { radius: 0.3, pair_distance: 0.0, angle: 0.0 },
            CouplingParams { radius: 0.12, pair_distance: 0.0, angle: 0.0 },
        ),
        inertia: InertialModel::default(),
        joint_limits: None,
    }
}

/// A reachable end-effector pose of `robot` with `cond(J_qa_x) < 1000`, and its IK solution:
/// searched deterministically over a few heights and tilts with seeded restarts.
pub fn reachable_pose(robot: &Robot) -> Option<([f64; 6], [[f64; 6]; 6])> {
    let mut frames = [LegFrames::default(); 6];
    for (k, z) in [0.35, 0.45, 0.25, 0.55, 0.3, 0.4, 0.5, 0.2].into_iter().enumerate() {
        for (m, tilt) in [[0.0, 0.0, 0.0], [0.05, -0.04, 0.1]].into_iter().enumerate() {
            let x = [0.02, -0.015, z, tilt[0], tilt[1], tilt[2]];
            let restarts = IkRestarts {
                count: 40,
                limits: None,
                seed: RestartSeed {
                    seed: 7,
                    purpose: PURPOSE_LEG_IK_RESTART,
                    start: 0,
                    point: (2 * k + m) as u64,
                },
            };
            let t_0_e = Pose::from_xyz_euler(&x);
            let Ok(sol) = pkm_ik(robot, &t_0_e, &[[0.3; 6]; 6], LEG_IK_MAX_ITER, &restarts, &mut frames)
            else {
                continue;
            };
            if PkmJacobians::new(robot, &x, &frames).is_ok_and(|j| j.cond() < 1000.0) {
                return Some((x, sol.q));
            }
        }
    }
    None
}
