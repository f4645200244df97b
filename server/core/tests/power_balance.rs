//! Acceptance tests of the closed-robot dynamics (docs/model.md §3) on Case A and every chain test robot:
//!
//! 1. virtual-power balance `τ_a·q̇_a = dE_kin/dt + dE_pot/dt` along a smooth pose path and along
//!    jerk-limited trajectories (docs/model.md §4.1), with gravity and, as a sharper test of the inertial
//!    terms, without;
//! 2. the mass matrix `M_x = H⁻ᵀR1ᵀM_full R1` of `pkm_mass_matrix` against differences of
//!    `pkm_inverse_dynamics` in `ẍ_P` at rest, and `½ẋ_Pᵀ(HᵀM_x)ẋ_P = E_kin` in motion;
//! 3. the cut-wrench consistency of §3.5, a finite positive `f_ms`, and the Newton–Euler balance of
//!    the platform under the coupling wrenches of all legs.
//!
//! The energies never touch the dynamics code: every massive body (leg bodies in their MDH frames,
//! platform with payload in frame P) is placed in frame 0 by `leg_fk` and the base frames or by the
//! platform pose `T_0_P = T_0_E·T_P_E⁻¹`, at IK solutions along the path; its centre-of-mass velocity
//! and angular velocity are O(h⁴) central differences of these poses in time, its mass and inertia
//! come from `BodyInertia::com`/`central_inertia`. `dE/dt` is the same difference of the energies.

use std::sync::OnceLock;

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

use prfit_core::dynamics::{
    InertialModel, LegState, PkmDynamics, RobotInertia, Wrench, coupling_wrench, cut_consistency_residual,
    cuts_consistent, leg_cut_wrenches, leg_stress_ratio, pkm_inverse_dynamics, pkm_mass_matrix,
};
use prfit_core::fixtures::case_a::{CASE_A_POSE, CASE_A_Q, case_a};
use prfit_core::fixtures::robots::{
    CHAIN_STRUCTURES, assemble, chain_robot, frames_of, polish, pose_path, pose_path_rates, solve_at,
};
use prfit_core::kinematics::{
    FrameMotion, LegFrames, PkmJacobians, leg_fk, leg_joint_motion, platform_motion, twist, twist_dot,
};
use prfit_core::math::{Pose, euler_xyz_matrix};
use prfit_core::robot::Robot;
use prfit_core::task::trajectory::{Trajectory, TrajectoryLimits};

/// Time step (s) of the central differences: O(h⁴) truncation ~1e-9 relative on these paths,
/// rounding of the IK poses (~1e-14 m) amplified by 1/h² stays far below.
const H: f64 = 2e-3;
/// Time scaling of the test pose path: `x(t) = pose_path(x0, RATE·t)`.
const RATE: f64 = 4.0;
/// Path parameters of the moving samples on the pose path.
const PATH_SAMPLES: [f64; 3] = [0.25, 0.5, 0.75];
/// Step of the warm-started IK walk along the pose path (path parameter).
const WALK_STEP: f64 = 0.05;
/// Relative tolerance of the power balance (of the path's power scale).
const POWER_TOL: f64 = 1e-5;
/// Displacement between the two key poses of the Case A test trajectory (m; rad): long enough for
/// a constant-acceleration phase that fits a difference stencil.
const TRAJECTORY_STEP: [f64; 6] = [0.03, -0.02, 0.025, 0.05, -0.04, 0.06];

/// O(h⁴) central difference `f′(0)` from samples at `−2h, −h, 0, h, 2h` (Richardson extrapolation
/// of the steps h and 2h).
fn ddt<T>(f: &[T], h: f64) -> T
where
    T: Copy + std::ops::Sub<Output = T> + std::ops::Mul<f64, Output = T>,
{
    ((f[3] - f[1]) * 8.0 - (f[4] - f[0])) * (1.0 / (12.0 * h))
}

/// Where a massive body sits: body k (1..6) of leg i (0-based), or the platform with payload.
#[derive(Clone, Copy, Debug)]
enum Carrier {
    Leg(usize, usize),
    Platform,
}

/// A massive body: mass (kg), centre of mass (m) and central inertia (kg·m²) in its own frame.
#[derive(Clone, Copy, Debug)]
struct Body {
    carrier: Carrier,
    mass: f64,
    com: Vector3<f64>,
    i_c: Matrix3<f64>,
}

/// The bodies of `inertia` with nonzero mass: leg bodies in leg order, then the platform.
fn massive_bodies(inertia: &RobotInertia) -> Vec<Body> {
    let mut out = Vec::new();
    let carriers = (0..6).flat_map(|i| (1..=6).map(move |k| Carrier::Leg(i, k)));
    for carrier in carriers.chain([Carrier::Platform]) {
        let b = match carrier {
            Carrier::Leg(i, k) => &inertia.legs[i][k - 1],
            Carrier::Platform => &inertia.platform,
        };
        if let (Some(com), Some(i_c)) = (b.com(), b.central_inertia()) {
            out.push(Body { carrier, mass: b.mass, com, i_c });
        }
    }
    out
}

/// Orientation and centre of mass in frame 0 of every body at joint angles `q` and end-effector
/// pose vector `x_e`.
fn body_poses(
    robot: &Robot,
    bodies: &[Body],
    q: &[[f64; 6]; 6],
    x_e: &[f64; 6],
) -> Vec<(Matrix3<f64>, Vector3<f64>)> {
    let mut frames = [LegFrames::default(); 6];
    for i in 0..6 {
        leg_fk(&robot.legs[i], &q[i], &mut frames[i]);
    }
    let t_0_p = robot.platform_pose(&Pose::from_xyz_euler(x_e));
    bodies
        .iter()
        .map(|b| {
            let frame = match b.carrier {
                Carrier::Leg(i, k) => {
                    robot.base_frames[i].compose(&Pose::new(frames[i].rot[k], frames[i].pos[k]))
                }
                Carrier::Platform => t_0_p,
            };
            (frame.rot, frame.transform_point(&b.com))
        })
        .collect()
}

/// `(E_kin, E_pot)` (J) at the middle of five pose sets spaced `h` in time, under gravity `g_0`.
fn energies(
    bodies: &[Body],
    poses: &[Vec<(Matrix3<f64>, Vector3<f64>)>],
    h: f64,
    g: &Vector3<f64>,
) -> (f64, f64) {
    let (mut e_kin, mut e_pot) = (0.0, 0.0);
    for (n, b) in bodies.iter().enumerate() {
        let rot: [Matrix3<f64>; 5] = std::array::from_fn(|s| poses[s][n].0);
        let com: [Vector3<f64>; 5] = std::array::from_fn(|s| poses[s][n].1);
        let v = ddt(&com, h);
        // Body-frame angular velocity: [ω]× = Rᵀ Ṙ (antisymmetric part).
        let w = rot[2].transpose() * ddt(&rot, h);
        let omega = Vector3::new(w[(2, 1)] - w[(1, 2)], w[(0, 2)] - w[(2, 0)], w[(1, 0)] - w[(0, 1)]) * 0.5;
        e_kin += 0.5 * b.mass * v.norm_squared() + 0.5 * omega.dot(&(b.i_c * omega));
        e_pot -= b.mass * g.dot(&com[2]);
    }
    (e_kin, e_pot)
}

/// One robot under test: with gravity, the same robot without gravity, inertia and bodies.
struct Subject {
    name: String,
    robot: Robot,
    free: Robot,
    inertia: RobotInertia,
    bodies: Vec<Body>,
}

impl Subject {
    fn new(name: &str, robot: Robot) -> Self {
        let inertia = RobotInertia::new(&robot, &InertialModel::default());
        let mut free = robot.clone();
        free.gravity_base = Vector3::zeros();
        free.gravity_legs = [Vector3::zeros(); 6];
        Subject { name: name.to_string(), bodies: massive_bodies(&inertia), robot, free, inertia }
    }
}

/// All quantities checked at one moving sample.
#[derive(Clone, Debug)]
struct SampleCheck {
    /// Robot and path.
    what: String,
    /// `τ_a·q̇_a` with gravity / without gravity (W).
    power: f64,
    power_free: f64,
    /// Independent `dE_kin/dt`, `dE_pot/dt` (W) and `E_kin` (J).
    de_kin: f64,
    de_pot: f64,
    e_kin: f64,
    /// `½ẋ_Pᵀ(HᵀM_x)ẋ_P` (J).
    e_kin_mass_matrix: f64,
    /// Largest deviation of the `ẍ_P` differences of `τ_x` from `HᵀM_x` and of `F_x` from `M_x`,
    /// relative to the largest entry.
    mass_matrix_err: f64,
    /// Asymmetry of `HᵀM_x` relative to its largest entry.
    asymmetry: f64,
    /// Worst §3.5 residual over the legs, and whether all legs pass `cuts_consistent`.
    cut_residual: f64,
    cuts_ok: bool,
    /// `max_i f_ms,i` at this sample.
    f_ms: f64,
    /// Platform Newton–Euler residual under the legs' coupling wrenches (relative).
    platform_balance_err: f64,
}

/// IK at the end-effector pose of `path(t)` from `q_guess`, polished.
fn ik_at(robot: &Robot, path: &dyn Fn(f64) -> FrameMotion, t: f64, q_guess: &[[f64; 6]; 6]) -> [[f64; 6]; 6] {
    solve_at(robot, &path(t).x, q_guess)
}

/// Evaluates every check at time `t` of the end-effector motion `path` (frame 0), from the IK
/// solution `q` at `t`.
fn check_sample(
    s: &Subject,
    what: &str,
    path: &dyn Fn(f64) -> FrameMotion,
    t: f64,
    q: &[[f64; 6]; 6],
) -> SampleCheck {
    let robot = &s.robot;
    // Independent energies on the stencil t + nH, n = −4..4.
    let stencil: Vec<_> = (-4..=4)
        .map(|n| {
            let tn = t + f64::from(n) * H;
            let qn = if n == 0 { *q } else { ik_at(robot, path, tn, q) };
            body_poses(robot, &s.bodies, &qn, &path(tn).x)
        })
        .collect();
    let e: Vec<(f64, f64)> =
        (0..5).map(|a| energies(&s.bodies, &stencil[a..a + 5], H, &robot.gravity_base)).collect();
    let de_kin = ddt(&e.iter().map(|e| e.0).collect::<Vec<_>>(), H);
    let de_pot = ddt(&e.iter().map(|e| e.1).collect::<Vec<_>>(), H);

    // The dynamics pipeline at t.
    let ee = path(t);
    let frames = frames_of(robot, q);
    let jac = PkmJacobians::new(robot, &ee.x, &frames).expect("regular test pose");
    let plf = platform_motion(robot, &ee).expect("regular platform pose");
    let j_p = jac.platform_blocks(robot, &plf.x);
    let legs: [LegState; 6] = std::array::from_fn(|i| {
        let m = leg_joint_motion(robot, &jac, i, &frames[i], &ee.xd, &ee.xdd);
        LegState { q: q[i], qd: m.qd.into(), qdd: m.qdd.into() }
    });
    let dynamics = |r: &Robot, legs: &[LegState; 6], plf: &FrameMotion| -> PkmDynamics {
        pkm_inverse_dynamics(r, &s.inertia, &j_p, legs, plf).expect("regular dynamics")
    };
    let full = dynamics(robot, &legs, &plf);
    let qd_a = Vector6::from_fn(|i, _| legs[i].qd[0]);
    let power = full.tau_a.dot(&qd_a);
    let power_free = dynamics(&s.free, &legs, &plf).tau_a.dot(&qd_a);

    // Mass matrix: HᵀM_x = R1ᵀM_full R1 from differences in ẍ_P at rest (q̈ = J_P ẍ_P).
    let m_x = pkm_mass_matrix(robot, &s.inertia, &j_p, q, &plf.x).expect("regular mass matrix");
    let t_p = euler_xyz_matrix(&Vector3::new(plf.x[3], plf.x[4], plf.x[5]));
    let mut h_t = Matrix6::identity();
    h_t.fixed_view_mut::<3, 3>(3, 3).copy_from(&t_p.transpose());
    let m_red = h_t * m_x;
    let at_rest = |xdd_p: &Vector6<f64>| {
        let legs: [LegState; 6] =
            std::array::from_fn(|i| LegState { q: q[i], qd: [0.0; 6], qdd: (j_p[i] * xdd_p).into() });
        dynamics(robot, &legs, &FrameMotion { x: plf.x, xd: [0.0; 6], xdd: (*xdd_p).into() })
    };
    let rest = at_rest(&Vector6::zeros());
    let mut mass_matrix_err = 0.0_f64;
    for c in 0..6 {
        let unit = Vector6::from_fn(|r, _| if r == c { 1.0 } else { 0.0 });
        let d = at_rest(&unit);
        let col_red = (d.tau_x - rest.tau_x - m_red.column(c)).amax() / m_red.amax();
        let col_x = (d.f_x - rest.f_x - m_x.column(c)).amax() / m_x.amax();
        mass_matrix_err = mass_matrix_err.max(col_red).max(col_x);
    }
    let asymmetry = (m_red - m_red.transpose()).amax() / m_red.amax();
    let xd_p = Vector6::from(plf.xd);
    let e_kin_mass_matrix = 0.5 * xd_p.dot(&(m_red * xd_p));

    // §3.5 on every leg, and the platform balance under the coupling wrenches (own Newton–Euler).
    let model = InertialModel::default();
    let t_0_p = Pose::from_xyz_euler(&plf.x);
    let (mut sum_f, mut sum_n) = (Vector3::zeros(), Vector3::zeros());
    let (mut force_scale, mut moment_scale) = (0.0_f64, 0.0_f64);
    let (mut cut_residual, mut cuts_ok, mut f_ms) = (0.0_f64, true, 0.0_f64);
    for i in 0..6 {
        let w = coupling_wrench(&jac.phi_q[i], &full.tau_leg[i], full.tau_a[i]).expect("regular leg");
        let mut cuts = [Wrench::ZERO; 6];
        let (dh, rot_0_a) = (&robot.legs[i], &robot.base_frames[i].rot);
        leg_cut_wrenches(dh, &s.inertia.legs[i], &legs[i], &robot.gravity_legs[i], rot_0_a, &w, &mut cuts);
        cut_residual = cut_residual.max(cut_consistency_residual(&cuts, full.tau_a[i]));
        cuts_ok &= cuts_consistent(&cuts, full.tau_a[i]);
        f_ms = f_ms.max(leg_stress_ratio(dh, &cuts, &model.section, model.yield_strength));
        // The leg acts on the platform with −w at B_i = O_6.
        let arm = t_0_p.rot * robot.platform_frames[i].pos;
        sum_f -= w.force;
        sum_n -= w.moment + arm.cross(&w.force);
        force_scale = force_scale.max(w.force.norm());
        moment_scale = moment_scale.max(w.moment.norm() + arm.norm() * w.force.norm());
    }
    let plf_body = s.inertia.platform;
    let (com, i_c) = (plf_body.com().expect("massive platform"), plf_body.central_inertia().unwrap());
    let (_, omega) = twist(&plf.x, &plf.xd);
    let (acc, alpha) = twist_dot(&plf.x, &plf.xd, &plf.xdd);
    let d = t_0_p.rot * com;
    let i_w = t_0_p.rot * i_c * t_0_p.rot.transpose();
    let a_c = acc + alpha.cross(&d) + omega.cross(&omega.cross(&d));
    let force = (a_c - robot.gravity_base) * plf_body.mass;
    let moment = i_w * alpha + omega.cross(&(i_w * omega)) + d.cross(&force);
    let platform_balance_err = ((sum_f - force).amax() / force_scale.max(force.norm()))
        .max((sum_n - moment).amax() / moment_scale.max(moment.norm()));

    SampleCheck {
        what: format!("{} {what} t = {t:.4}", s.name),
        power,
        power_free,
        de_kin,
        de_pot,
        e_kin: e[2].0,
        e_kin_mass_matrix,
        mass_matrix_err,
        asymmetry,
        cut_residual,
        cuts_ok,
        f_ms,
        platform_balance_err,
    }
}

/// The smooth test path `x(t) = pose_path(x0, RATE·t)` with its Euler-rate derivatives.
fn smooth_path(x0: [f64; 6]) -> impl Fn(f64) -> FrameMotion {
    move |t| {
        let (d1, d2) = pose_path_rates(RATE * t);
        FrameMotion {
            x: pose_path(&x0, RATE * t),
            xd: d1.map(|v| v * RATE),
            xdd: d2.map(|v| v * RATE * RATE),
        }
    }
}

/// Checks on the smooth path from the IK solution `q0` at `x0`, walking the IK warm-started.
fn smooth_path_checks(s: &Subject, x0: [f64; 6], q0: [[f64; 6]; 6]) -> Vec<SampleCheck> {
    let path = smooth_path(x0);
    let (mut q, mut at) = (q0, 0.0);
    let mut out = Vec::new();
    for p in PATH_SAMPLES {
        while at < p - 1e-12 {
            at = (at + WALK_STEP).min(p);
            q = ik_at(&s.robot, &path, at / RATE, &q);
        }
        out.push(check_sample(s, "pose path", &path, p / RATE, &q));
    }
    out
}

/// Checks on the jerk-limited trajectory (HRC limits) from `x0` (IK solution `q0`) to `x1`, at
/// samples in the acceleration, cruise and deceleration phases whose stencils avoid the profile's
/// jerk switching times. The test robots have `T_W_0 = I`: world and base frame coincide.
fn trajectory_checks(s: &Subject, x0: [f64; 6], q0: [[f64; 6]; 6], x1: [f64; 6]) -> Vec<SampleCheck> {
    assert!((s.robot.t_w_0.rot - Matrix3::identity()).amax() == 0.0 && s.robot.t_w_0.pos.amax() == 0.0);
    let limits = TrajectoryLimits::HRC;
    let traj = Trajectory::new(&[x0, x1], &limits).expect("valid trajectory");
    let seg = traj.segments()[0];
    let t0 = seg.start_time(limits.ts);
    let path = move |t: f64| {
        let p = seg.profile.eval(t - t0);
        FrameMotion {
            x: std::array::from_fn(|j| x0[j] + seg.delta[j] * p.s),
            xd: seg.delta.map(|d| d * p.sd),
            xdd: seg.delta.map(|d| d * p.sdd),
        }
    };
    let (t1, t2, tv) = (seg.profile.t1, seg.profile.t2, seg.profile.tv);
    let knots: Vec<f64> = (0..8)
        .map(|e| f64::from(e & 1) * t1 + f64::from((e >> 1) & 1) * t2 + f64::from(e >> 2) * tv)
        .collect();
    let smooth = |m: usize| knots.iter().all(|k| (m as f64 * limits.ts - k).abs() > 4.5 * H);
    let mut chosen: Vec<usize> = Vec::new();
    for fraction in [0.1, 0.5, 0.9] {
        let target = (fraction * seg.samples as f64).round() as usize;
        let m = (1..seg.samples).filter(|&m| smooth(m)).min_by_key(|&m| m.abs_diff(target)).unwrap();
        if !chosen.contains(&m) {
            chosen.push(m);
        }
    }
    let mut out = Vec::new();
    let mut q = q0;
    let mut walked = 0;
    for m in chosen {
        let sample = &traj.samples()[seg.first_sample + m];
        let own = path(sample.t);
        let same = (0..6).all(|j| {
            (own.x[j] - sample.x[j]).abs() < 1e-14
                && (own.xd[j] - sample.xd[j]).abs() < 1e-13
                && (own.xdd[j] - sample.xdd[j]).abs() < 1e-12
        });
        assert!(same, "{}: trajectory sample {m} differs from its profile", s.name);
        while walked < m {
            walked += 1;
            q = ik_at(&s.robot, &path, traj.samples()[seg.first_sample + walked].t, &q);
        }
        out.push(check_sample(s, "trajectory", &path, sample.t, &q));
    }
    out
}

/// Per robot and path, the samples of that path (the balance is scaled per path).
type PathChecks = Vec<Vec<SampleCheck>>;

/// All checks, computed once for the three tests.
fn all_checks() -> &'static PathChecks {
    static CHECKS: OnceLock<PathChecks> = OnceLock::new();
    CHECKS.get_or_init(|| {
        let mut out = Vec::new();
        // Case A: pose path and a short trajectory between two nearby poses.
        let case_a = Subject::new("Case A", case_a());
        let x0 = CASE_A_POSE;
        let mut q0 = CASE_A_Q;
        polish(&case_a.robot, &Pose::from_xyz_euler(&x0), &mut q0);
        out.push(smooth_path_checks(&case_a, x0, q0));
        let x1 = std::array::from_fn(|j| x0[j] + TRAJECTORY_STEP[j]);
        out.push(trajectory_checks(&case_a, x0, q0, x1));
        // Chain robots (with end-effector offset) at their assembled poses.
        for name in CHAIN_STRUCTURES {
            let s = Subject::new(name, chain_robot(name));
            let (x0, mut q0) = assemble(&s.robot).expect("reachable test pose");
            polish(&s.robot, &Pose::from_xyz_euler(&x0), &mut q0);
            out.push(smooth_path_checks(&s, x0, q0));
            // The mirrored robot also on a trajectory to the end of its pose path.
            if name.ends_with(":mirror") {
                out.push(trajectory_checks(&s, x0, q0, pose_path(&x0, 1.0)));
            }
        }
        out
    })
}

/// docs/model.md §3: `τ_a·q̇_a = dE_kin/dt + dE_pot/dt` with independently computed energies, with and
/// without gravity (the latter isolates the inertial terms).
#[test]
fn virtual_power_balances_energy_rate() {
    for path in all_checks() {
        let max = |f: &dyn Fn(&SampleCheck) -> f64| path.iter().map(f).fold(0.0_f64, f64::max);
        let kinetic = max(&|c| c.de_kin.abs());
        let scale = max(&|c| c.power.abs()) + kinetic;
        let scale_free = max(&|c| c.power_free.abs()) + kinetic;
        assert!(kinetic > 1e-3 * scale, "{}: too little motion", path[0].what);
        for c in path {
            let err = (c.power - c.de_kin - c.de_pot).abs() / scale;
            let err_free = (c.power_free - c.de_kin).abs() / scale_free;
            assert!(err < POWER_TOL, "{}: power balance rel err {err:e}", c.what);
            assert!(err_free < POWER_TOL, "{}: zero-gravity power balance rel err {err_free:e}", c.what);
        }
    }
}

/// docs/model.md §3.1: `τ_x(ẍ_P) − τ_x(0) = HᵀM_x ẍ_P` at rest (and `F_x` with `M_x`), `HᵀM_x`
/// symmetric, and `½ẋ_Pᵀ(HᵀM_x)ẋ_P` equal to the independently computed kinetic energy.
#[test]
fn mass_matrix_matches_inverse_dynamics_and_kinetic_energy() {
    for c in all_checks().iter().flatten() {
        assert!(c.mass_matrix_err < 1e-12, "{}: M_x vs ẍ_P differences {:e}", c.what, c.mass_matrix_err);
        assert!(c.asymmetry < 1e-12, "{}: HᵀM_x asymmetry {:e}", c.what, c.asymmetry);
        let err = (c.e_kin_mass_matrix - c.e_kin).abs() / c.e_kin;
        assert!(c.e_kin > 0.0 && err < 1e-7, "{}: E_kin rel err {err:e}", c.what);
    }
}

/// docs/model.md §3.5: cut wrenches consistent with the actuation on every leg, finite positive `f_ms`,
/// and the coupling wrenches of all legs balance the platform's Newton–Euler equations.
#[test]
fn cut_wrenches_are_consistent_and_balance_the_platform() {
    for c in all_checks().iter().flatten() {
        assert!(c.cuts_ok && c.cut_residual <= 1e-9, "{}: cut residual {:e}", c.what, c.cut_residual);
        assert!(c.f_ms.is_finite() && c.f_ms > 0.0, "{}: f_ms {}", c.what, c.f_ms);
        assert!(c.platform_balance_err < 1e-9, "{}: platform balance {:e}", c.what, c.platform_balance_err);
    }
}
