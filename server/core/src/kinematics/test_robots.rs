//! Test robots shared by the unit tests of the kinematics, dynamics and fitness modules:
//! the TUBS Hexa2 robot of SPEC.md §8 (Case A) and one generic robot per leg chain on several
//! coupling combinations, each with a reachable pose and its IK solution.

use std::f64::consts::FRAC_PI_2;

use nalgebra::Vector3;

use super::jacobian::PkmJacobians;
use super::leg_fk::{LegFrames, leg_fk, leg_jacobian};
use super::leg_ik::{IkRestarts, LEG_IK_MAX_ITER, PURPOSE_LEG_IK_RESTART, RestartSeed, leg_ik_error};
use super::pkm_ik::pkm_ik;
use crate::math::Pose;
use crate::robot::{CouplingParams, GRAVITY_WORLD, LegDh, Mounting, Robot, RobotDescription, Structure};

/// Case A end-effector pose `x = [0.15, 0.05, 0.45, 10°, −10°, 5°]` (SPEC.md §8.1).
pub(crate) fn case_a_pose() -> [f64; 6] {
    let d = std::f64::consts::PI / 180.0;
    [0.15, 0.05, 0.45, 10.0 * d, -10.0 * d, 5.0 * d]
}

/// Case A IK start of every leg: `q_1 = 60°`, `q_2 = −120°`, others 0 (SPEC.md §8.1).
pub(crate) fn case_a_start() -> [[f64; 6]; 6] {
    let d = std::f64::consts::PI / 180.0;
    [[60.0 * d, -120.0 * d, 0.0, 0.0, 0.0, 0.0]; 6]
}

/// Case A joint angles as printed (rad, wrapped; SPEC.md §8.2).
pub(crate) const CASE_A_Q: [[f64; 6]; 6] = [
    [1.3716783, 2.96562119, 0.995261125, -0.203278759, 0.953157972, -1.45455993],
    [1.28611482, 2.94797123, 1.07048804, -0.183647843, 0.93997879, -1.42861039],
    [0.607071827, -1.89635737, 1.28767646, -0.963429232, 0.905734801, -3.09790854],
    [0.627753749, -2.08205, 1.25555118, -0.917883084, 0.743715522, -2.97714032],
    [0.371494142, 1.47869807, 1.37491854, 1.43463008, 1.57072488, 0.286099036],
    [0.33373317, 1.24570928, 1.36586902, 1.42040203, 1.8038345, 0.321066524],
];

/// A robot description with zero base/EE offsets on the floor.
pub(crate) fn description(
    structure: &str,
    leg: LegDh,
    base: CouplingParams,
    platform: CouplingParams,
) -> RobotDescription {
    RobotDescription {
        structure: structure.parse::<Structure>().expect("valid test structure"),
        leg,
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

/// The TUBS Hexa2 robot `6-RUS:G6P4` of SPEC.md §8.1.
pub(crate) fn case_a_description() -> RobotDescription {
    let structure: Structure = "6-RUS:G6P4".parse().expect("valid structure");
    let leg = structure.chain.mdh(&[0.240, 0.564, FRAC_PI_2, FRAC_PI_2, 0.0, 0.0, 0.0]);
    description(
        "6-RUS:G6P4",
        leg,
        CouplingParams { radius: 0.360, pair_distance: 0.1032, angle: 0.0 },
        CouplingParams { radius: 0.05196, pair_distance: 0.1032, angle: 0.0 },
    )
}

/// The Case A robot.
pub(crate) fn case_a() -> Robot {
    Robot::new(&case_a_description())
}

/// Structures covered by the per-chain test robots: every chain with a pairwise and a conic
/// (G4/G8 or P8) coupling among at least three combinations.
pub(crate) const CHAIN_STRUCTURES: [&str; 17] = [
    "6-RUS:G1P1",
    "6-RUS:G6P4",
    "6-RUS:G4P4",
    "6-RUS:G8P1",
    "6-RRRS:G2P1",
    "6-RRRS:G5P4",
    "6-RRRS:G8P1",
    "6-RURU:G2P2",
    "6-RURU:G6P5",
    "6-RURU:G4P3",
    "6-RUUR:G1P8",
    "6-RUUR:G7P6",
    "6-RUUR:G4P2",
    "6-RUUR:G6P2:mirror",
    "6-RRUU:G3P3",
    "6-RRUU:G5P5",
    "6-RRUU:G8P8",
];

/// A generic robot of the given structure with plausible dimensions (m, rad): nonzero offsets
/// everywhere so that no special geometry hides errors.
pub(crate) fn chain_robot(structure: &str) -> Robot {
    use crate::robot::LegChain::*;
    let s: Structure = structure.parse().expect("valid test structure");
    let pkin: &[f64] = match s.chain {
        Rus => &[0.22, 0.5, 1.3, 1.4, 0.0, 0.03, 0.02],
        Rrrs => &[0.2, 0.25, 0.2, 1.2, 0.7, 1.0, 0.0, 0.03, 0.02, 0.04],
        Ruru => &[0.15, 0.3, 0.25, 1.2, 0.0, 0.03, 0.02, 0.01],
        Ruur => &[0.15, 0.45, 0.05, 1.3, 0.0, 0.02, 0.03, 0.02],
        Rruu => &[0.15, 0.2, 0.35, 1.2, 0.8, 0.0, 0.02, 0.03, 0.02],
    };
    let leg = s.chain.mdh(pkin);
    let base = CouplingParams { radius: 0.3, pair_distance: 0.15, angle: 0.8 };
    let platform = CouplingParams { radius: 0.12, pair_distance: 0.06, angle: 0.3 };
    let mut d = description(structure, leg, base, platform);
    d.ee_position = Vector3::new(0.01, -0.02, 0.05);
    d.ee_rotation = Vector3::new(0.1, -0.05, 0.2);
    Robot::new(&d)
}

/// Newton steps without safeguards from a converged solution, to push the closure error to
/// rounding level (for finite-difference comparisons).
pub(crate) fn polish(robot: &Robot, t_0_e: &Pose, q: &mut [[f64; 6]; 6]) {
    let t_0_p = robot.platform_pose(t_0_e);
    let mut f = LegFrames::default();
    for i in 0..6 {
        let target = robot.leg_target(i, &t_0_p);
        for _ in 0..3 {
            leg_fk(&robot.legs[i], &q[i], &mut f);
            let e = leg_ik_error(&f, &target);
            if let Some(dq) = leg_jacobian(&f).lu().solve(&(-e)) {
                for j in 0..6 {
                    q[i][j] += dq[j];
                }
            }
        }
    }
}

/// Searches a well-conditioned reachable pose for `robot` among a fixed list of candidates
/// (deterministic restarts) and returns the pose vector of E with the IK solution. Accepted are
/// configurations with `cond(Φ_q,i) < 500`, `cond(J_qa_x) < 5000` along which the test path
/// [`pose_path`] can be followed for t ∈ [0, 1] by plain Newton steps.
pub(crate) fn assemble(robot: &Robot) -> Option<([f64; 6], [[f64; 6]; 6])> {
    let heights = [0.35, 0.45, 0.25, 0.55, 0.3, 0.4, 0.5, 0.2];
    let tilts = [[0.0, 0.0, 0.0], [0.05, -0.04, 0.1], [-0.08, 0.06, -0.15]];
    let mut frames = [LegFrames::default(); 6];
    for seed in 0..4u64 {
        for (k, z) in heights.iter().enumerate() {
            for (m, phi) in tilts.iter().enumerate() {
                let x = [0.02, -0.015, *z, phi[0], phi[1], phi[2]];
                let t_0_e = Pose::from_xyz_euler(&x);
                let restarts = IkRestarts {
                    count: 40,
                    limits: None,
                    seed: RestartSeed {
                        seed,
                        purpose: PURPOSE_LEG_IK_RESTART,
                        start: 0,
                        point: (k * 3 + m) as u64,
                    },
                };
                let Ok(sol) = pkm_ik(robot, &t_0_e, &[[0.3; 6]; 6], LEG_IK_MAX_ITER, &restarts, &mut frames)
                else {
                    continue;
                };
                if well_conditioned(robot, &x, &sol.q) && trackable(robot, &x, &sol.q) {
                    return Some((x, sol.q));
                }
            }
        }
    }
    None
}

fn well_conditioned(robot: &Robot, x: &[f64; 6], q: &[[f64; 6]; 6]) -> bool {
    match PkmJacobians::new(robot, x, &frames_of(robot, q)) {
        Ok(j) => j.cond() < 5000.0 && (0..6).all(|i| j.cond_phi_q(i) < 500.0),
        Err(_) => false,
    }
}

fn trackable(robot: &Robot, x0: &[f64; 6], q0: &[[f64; 6]; 6]) -> bool {
    let mut frames = [LegFrames::default(); 6];
    let mut q = *q0;
    for k in 1..=20 {
        let x = pose_path(x0, 0.05 * k as f64);
        match pkm_ik(robot, &Pose::from_xyz_euler(&x), &q, LEG_IK_MAX_ITER, &IkRestarts::NONE, &mut frames) {
            Ok(s) if well_conditioned(robot, &x, &s.q) => q = s.q,
            _ => return false,
        }
    }
    true
}

/// Forward kinematics of all legs.
pub(crate) fn frames_of(robot: &Robot, q: &[[f64; 6]; 6]) -> [LegFrames; 6] {
    let mut f = [LegFrames::default(); 6];
    for i in 0..6 {
        leg_fk(&robot.legs[i], &q[i], &mut f[i]);
    }
    f
}

/// IK at the end-effector pose vector `x` from `q_guess` (Newton, no restarts), polished.
///
/// # Panics
/// If a leg does not converge (test robots are chosen so that it does).
pub(crate) fn solve_at(robot: &Robot, x: &[f64; 6], q_guess: &[[f64; 6]; 6]) -> [[f64; 6]; 6] {
    let t_0_e = Pose::from_xyz_euler(x);
    let mut frames = [LegFrames::default(); 6];
    let sol = pkm_ik(robot, &t_0_e, q_guess, LEG_IK_MAX_ITER, &IkRestarts::NONE, &mut frames)
        .expect("test pose reachable from the guess");
    let mut q = sol.q;
    polish(robot, &t_0_e, &mut q);
    q
}

const AMP: [f64; 6] = [0.02, 0.015, 0.02, 0.05, 0.04, 0.06];
const FREQ: [f64; 6] = [1.1, 0.7, 1.3, 0.9, 1.2, 0.8];
const PHASE: [f64; 6] = [0.3, 1.0, 2.0, 0.5, 1.5, 2.5];

/// A smooth end-effector path through `x0` at t = 0 with all six coordinates moving.
pub(crate) fn pose_path(x0: &[f64; 6], t: f64) -> [f64; 6] {
    std::array::from_fn(|k| x0[k] + AMP[k] * ((FREQ[k] * t + PHASE[k]).sin() - PHASE[k].sin()))
}

/// `(ẋ, ẍ)` of [`pose_path`].
pub(crate) fn pose_path_rates(t: f64) -> ([f64; 6], [f64; 6]) {
    let xd = std::array::from_fn(|k| AMP[k] * FREQ[k] * (FREQ[k] * t + PHASE[k]).cos());
    let xdd = std::array::from_fn(|k| -AMP[k] * FREQ[k] * FREQ[k] * (FREQ[k] * t + PHASE[k]).sin());
    (xd, xdd)
}

/// Largest absolute entry of `a − b` relative to the largest absolute entry of `b` (floor `floor`).
pub(crate) fn rel_err<'a>(
    a: impl IntoIterator<Item = &'a f64>,
    b: impl IntoIterator<Item = &'a f64> + Clone,
    floor: f64,
) -> f64 {
    let scale = b.clone().into_iter().fold(floor, |m, v| m.max(v.abs()));
    a.into_iter().zip(b).fold(0.0_f64, |m, (x, y)| m.max((x - y).abs())) / scale
}

/// Name, robot, end-effector pose vector and polished IK solution.
pub(crate) type ClosedRobot = (String, Robot, [f64; 6], [[f64; 6]; 6]);

/// Robots with a polished closed configuration: Case A at its pose, and every chain test robot at
/// a generic (tilted) pose near its assembled one.
pub(crate) fn closed_robots() -> Vec<ClosedRobot> {
    let mut out = Vec::new();
    let robot = case_a();
    let x = case_a_pose();
    let mut q = CASE_A_Q;
    polish(&robot, &Pose::from_xyz_euler(&x), &mut q);
    out.push(("Case A".to_string(), robot, x, q));
    for name in CHAIN_STRUCTURES {
        let robot = chain_robot(name);
        let (x0, q0) = assemble(&robot).expect("reachable test pose");
        let mut q = q0;
        for k in 1..=10 {
            q = solve_at(&robot, &pose_path(&x0, 0.1 * k as f64), &q);
        }
        let x = pose_path(&x0, 1.0);
        out.push((name.to_string(), robot, x, q));
    }
    out
}
