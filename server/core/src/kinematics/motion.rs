//! Joint velocities and accelerations from the end-effector motion, time derivatives of the
//! Jacobians, and rigid-body transport between end effector and platform (docs/model.md §2.4 steps 2–3,
//! §2.5). Frame 0, Euler-angle rates, fixed-size and allocation-free.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

use super::closure::rotate_twist_rows;
use super::jacobian::{Lu6, PkmJacobians};
use super::leg_fk::LegFrames;
use crate::math::{Pose, euler_xyz, euler_xyz_dot_matrix, euler_xyz_matrix, skew};
use crate::robot::Robot;

/// Smallest `|cos φ2|` of a valid Euler pose (docs/model.md §1.1).
pub const MIN_COS_PHI2: f64 = 1e-3;

/// `(v, ω)` of a pose vector `x = [r; φ]` moving with `ẋ = [v; φ̇]`: `ω = T(φ)φ̇` (docs/model.md §1.1).
#[inline]
pub fn twist(x: &[f64; 6], xd: &[f64; 6]) -> (Vector3<f64>, Vector3<f64>) {
    let phi = Vector3::new(x[3], x[4], x[5]);
    let phid = Vector3::new(xd[3], xd[4], xd[5]);
    (Vector3::new(xd[0], xd[1], xd[2]), euler_xyz_matrix(&phi) * phid)
}

/// `(a, α)` from `ẍ = [a; φ̈]`: `α = T(φ)φ̈ + Ṫ(φ, φ̇)φ̇` (docs/model.md §1.1).
#[inline]
pub fn twist_dot(x: &[f64; 6], xd: &[f64; 6], xdd: &[f64; 6]) -> (Vector3<f64>, Vector3<f64>) {
    let phi = Vector3::new(x[3], x[4], x[5]);
    let phid = Vector3::new(xd[3], xd[4], xd[5]);
    let phidd = Vector3::new(xdd[3], xdd[4], xdd[5]);
    let alpha = euler_xyz_matrix(&phi) * phidd + euler_xyz_dot_matrix(&phi, &phid) * phid;
    (Vector3::new(xdd[0], xdd[1], xdd[2]), alpha)
}

/// `Φ̇_q,i` in frame 0 (docs/model.md §2.4 step 3) of leg `leg` (0-based) at joint rates `qd` (rad/s):
/// column j = `[ż_j × (O_6 − O_j) + z_j × (Ȯ_6 − Ȯ_j); ż_j]` with `ż_j = (Σ_{l<j} q̇_l z_l) × z_j`
/// and `Ȯ_j = Σ_{l<j} q̇_l z_l × (O_j − O_l)`.
pub fn phi_q_dot(robot: &Robot, leg: usize, frames: &LegFrames, qd: &Vector6<f64>) -> Matrix6<f64> {
    // Leg base frame: w = angular velocity of the frame carrying z_j (joints upstream of j),
    // od[j] = Ȯ_j.
    let mut od = [Vector3::zeros(); 7];
    let mut w = Vector3::zeros();
    for j in 1..=6 {
        od[j] = od[j - 1] + w.cross(&(frames.pos[j] - frames.pos[j - 1]));
        w += frames.axis(j) * qd[j - 1];
    }
    let mut m = Matrix6::zeros();
    let mut w = Vector3::zeros();
    for j in 1..=6 {
        let z = frames.axis(j);
        let zd = w.cross(&z);
        let col_t = zd.cross(&(frames.pos[6] - frames.pos[j])) + z.cross(&(od[6] - od[j]));
        m.fixed_view_mut::<3, 1>(0, j - 1).copy_from(&col_t);
        m.fixed_view_mut::<3, 1>(3, j - 1).copy_from(&zd);
        w += z * qd[j - 1];
    }
    rotate_twist_rows(&robot.base_frames[leg].rot, &m)
}

/// Joint motion of one leg (docs/model.md §2.4 step 2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegMotion {
    /// `q̇_i` (rad/s).
    pub qd: Vector6<f64>,
    /// `q̈_i` (rad/s²).
    pub qdd: Vector6<f64>,
    /// `Φ̇_q,i` (frame 0), reusable for [`jacobian_dot`].
    pub phi_q_dot: Matrix6<f64>,
}

/// `q̇_i = Φ_q,i⁻¹[v_E + ω × r; ω]` and
/// `q̈_i = Φ_q,i⁻¹([a_E + α × r + ω × (ω × r); α] − Φ̇_q,i q̇_i)` with `r = R_0_E r_E_Bi`,
/// `ω = Tφ̇`, `α = Tφ̈ + Ṫφ̇` (docs/model.md §2.4 step 2), for leg `leg` (0-based) at the
/// end-effector rates `xd` and accelerations `xdd` (Euler-angle rates).
pub fn leg_joint_motion(
    robot: &Robot,
    jac: &PkmJacobians,
    leg: usize,
    frames: &LegFrames,
    xd: &[f64; 6],
    xdd: &[f64; 6],
) -> LegMotion {
    leg_motion(robot, jac, leg, frames, &EeRates::new(jac, xd, xdd))
}

/// [`leg_joint_motion`] for all legs, with the end-effector twist formed once.
pub fn pkm_joint_motion(
    robot: &Robot,
    jac: &PkmJacobians,
    frames: &[LegFrames; 6],
    xd: &[f64; 6],
    xdd: &[f64; 6],
) -> [LegMotion; 6] {
    let rates = EeRates::new(jac, xd, xdd);
    std::array::from_fn(|i| leg_motion(robot, jac, i, &frames[i], &rates))
}

/// The end-effector twist `(v, ω = Tφ̇)` and its derivative `(a, α = Tφ̈ + Ṫφ̇)` (frame 0), which
/// every leg's joint motion shares.
struct EeRates {
    v: Vector3<f64>,
    w: Vector3<f64>,
    a: Vector3<f64>,
    alpha: Vector3<f64>,
}

impl EeRates {
    #[inline]
    fn new(jac: &PkmJacobians, xd: &[f64; 6], xdd: &[f64; 6]) -> Self {
        let phid = Vector3::new(xd[3], xd[4], xd[5]);
        let phidd = Vector3::new(xdd[3], xdd[4], xdd[5]);
        Self {
            v: Vector3::new(xd[0], xd[1], xd[2]),
            w: jac.t * phid,
            a: Vector3::new(xdd[0], xdd[1], xdd[2]),
            alpha: jac.t * phidd + euler_xyz_dot_matrix(&jac.phi, &phid) * phid,
        }
    }
}

/// [`leg_joint_motion`] from the shared end-effector rates.
#[inline]
fn leg_motion(robot: &Robot, jac: &PkmJacobians, leg: usize, frames: &LegFrames, e: &EeRates) -> LegMotion {
    let (w, alpha) = (e.w, e.alpha);
    let r = jac.r[leg];
    let vb = e.v + w.cross(&r);
    let qd = jac.solve_phi_q(leg, &stack(&vb, &w));
    let pqd = phi_q_dot(robot, leg, frames, &qd);
    let ab = e.a + alpha.cross(&r) + w.cross(&w.cross(&r));
    let qdd = jac.solve_phi_q(leg, &(stack(&ab, &alpha) - pqd * qd));
    LegMotion { qd, qdd, phi_q_dot: pqd }
}

/// `[u; w]`.
#[inline]
fn stack(u: &Vector3<f64>, w: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(u[0], u[1], u[2], w[0], w[1], w[2])
}

/// `J̇ = −Φ_q⁻¹(Φ̇_q J + Φ̇_x)` with `Φ̇_x = [[0, [ω × r]×T + [r]×Ṫ], [0, −Ṫ]]` — equal to
/// `Φ_q⁻¹Φ̇_qΦ_q⁻¹Φ_x − Φ_q⁻¹Φ̇_x` (docs/model.md §2.5).
fn jacobian_dot_block(
    lu: &Lu6,
    phi_q_dot: &Matrix6<f64>,
    j: &Matrix6<f64>,
    r: &Vector3<f64>,
    t: &Matrix3<f64>,
    tdot: &Matrix3<f64>,
    w: &Vector3<f64>,
) -> Matrix6<f64> {
    let mut phi_x_dot = Matrix6::zeros();
    phi_x_dot.fixed_view_mut::<3, 3>(0, 3).copy_from(&(skew(&w.cross(r)) * t + skew(r) * tdot));
    phi_x_dot.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-tdot));
    let rhs = -(phi_q_dot * j + phi_x_dot);
    lu.solve(&rhs).unwrap_or_else(|| Matrix6::repeat(f64::NAN))
}

/// `J̇_q,x,i` (docs/model.md §2.5) of leg `leg` (0-based) for the end-effector rates `xd`, given
/// `Φ̇_q,i` (e.g. [`LegMotion::phi_q_dot`]); so that `q̈_i = J_q,x,i ẍ + J̇_q,x,i ẋ`.
pub fn jacobian_dot(jac: &PkmJacobians, leg: usize, phi_q_dot: &Matrix6<f64>, xd: &[f64; 6]) -> Matrix6<f64> {
    let phid = Vector3::new(xd[3], xd[4], xd[5]);
    let w = jac.t * phid;
    let tdot = euler_xyz_dot_matrix(&jac.phi, &phid);
    jacobian_dot_block(&jac.lu[leg], phi_q_dot, &jac.j_qx[leg], &jac.r[leg], &jac.t, &tdot, &w)
}

/// `J̇_P,i` (docs/model.md §2.5): [`jacobian_dot`] for platform coordinates, with the platform pose
/// vector `x_p`, its rates `xd_p`, the leg block `j_p` of [`PkmJacobians::platform_blocks`] and
/// `Φ̇_q,i`; so that `q̈_i = J_P,i ẍ_P + J̇_P,i ẋ_P`.
pub fn platform_jacobian_dot(
    robot: &Robot,
    jac: &PkmJacobians,
    leg: usize,
    j_p: &Matrix6<f64>,
    phi_q_dot: &Matrix6<f64>,
    x_p: &[f64; 6],
    xd_p: &[f64; 6],
) -> Matrix6<f64> {
    let phi = Vector3::new(x_p[3], x_p[4], x_p[5]);
    let phid = Vector3::new(xd_p[3], xd_p[4], xd_p[5]);
    let t = euler_xyz_matrix(&phi);
    let w = t * phid;
    let tdot = euler_xyz_dot_matrix(&phi, &phid);
    let r = Pose::from_xyz_euler(x_p).rot * robot.platform_frames[leg].pos;
    jacobian_dot_block(&jac.lu[leg], phi_q_dot, j_p, &r, &t, &tdot, &w)
}

/// Pose vector, Euler-rate velocity and acceleration of one frame in frame 0 (docs/model.md §0.2).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameMotion {
    /// `x = [r; φ]` (m; rad).
    pub x: [f64; 6],
    /// `ẋ = [v; φ̇]` (m/s; rad/s).
    pub xd: [f64; 6],
    /// `ẍ = [a; φ̈]` (m/s²; rad/s²).
    pub xdd: [f64; 6],
}

/// Rigid-body transport to the frame `B = A·t_a_b` attached to the moving frame A:
/// `R_0_B = R_0_A R_A_B`, `d = R_0_A r_A_B`, `r_0_B = r_0_A + d`, `v_B = v_A + ω × d`,
/// `a_B = a_A + α × d + ω × (ω × d)`, same ω and α; the Euler angles of B are
/// `φ_XYZ(R_0_B)` (principal branch) and its rates `T(φ_B)⁻¹ω`, `T(φ_B)⁻¹(α − Ṫφ̇_B)`.
/// `None` if `|cos φ_B2| < 1e-3` or the inputs are not finite.
pub fn transport(a: &FrameMotion, t_a_b: &Pose) -> Option<FrameMotion> {
    let pose_a = Pose::from_xyz_euler(&a.x);
    let (v, w) = twist(&a.x, &a.xd);
    let (acc, alpha) = twist_dot(&a.x, &a.xd, &a.xdd);
    let d = pose_a.rot * t_a_b.pos;
    let rot_b = pose_a.rot * t_a_b.rot;
    let r_b = pose_a.pos + d;
    let v_b = v + w.cross(&d);
    let a_b = acc + alpha.cross(&d) + w.cross(&w.cross(&d));
    let phi = euler_xyz(&rot_b);
    if !phi.iter().all(|v| v.is_finite()) || phi[1].cos().abs() < MIN_COS_PHI2 {
        return None;
    }
    let t_inv = euler_xyz_matrix(&phi).try_inverse()?;
    let phid = t_inv * w;
    let phidd = t_inv * (alpha - euler_xyz_dot_matrix(&phi, &phid) * phid);
    let out = FrameMotion {
        x: [r_b[0], r_b[1], r_b[2], phi[0], phi[1], phi[2]],
        xd: [v_b[0], v_b[1], v_b[2], phid[0], phid[1], phid[2]],
        xdd: [a_b[0], a_b[1], a_b[2], phidd[0], phidd[1], phidd[2]],
    };
    let finite = out.x.iter().chain(&out.xd).chain(&out.xdd).all(|v| v.is_finite());
    finite.then_some(out)
}

/// Platform motion from the end-effector motion (docs/model.md §2.5): `R_0_P = R_0_E R_P_Eᵀ`,
/// `r_0_P = r_0_E − R_0_P r_P_E`, velocities by rigid-body transport ([`transport`]).
pub fn platform_motion(robot: &Robot, ee: &FrameMotion) -> Option<FrameMotion> {
    transport(ee, &robot.t_p_e.inverse())
}

/// End-effector motion from the platform motion (inverse of [`platform_motion`]).
pub fn ee_motion(robot: &Robot, platform: &FrameMotion) -> Option<FrameMotion> {
    transport(platform, &robot.t_p_e)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::case_a::case_a;
    use crate::fixtures::robots::{closed_robots, frames_of, pose_path, pose_path_rates, rel_err, solve_at};
    use crate::kinematics::closure::phi_q;
    use crate::kinematics::leg_fk::leg_fk;

    /// Richardson-extrapolated central differences `(f′(0), f″(0))` from samples at
    /// `−2h, −h, 0, h, 2h`.
    fn richardson(f: &[f64; 5], h: f64) -> (f64, f64) {
        let d1 = |k: usize, s: f64| (f[2 + k] - f[2 - k]) / (2.0 * s);
        let d2 = |k: usize, s: f64| (f[2 + k] - 2.0 * f[2] + f[2 - k]) / (s * s);
        ((4.0 * d1(1, h) - d1(2, 2.0 * h)) / 3.0, (4.0 * d2(1, h) - d2(2, 2.0 * h)) / 3.0)
    }

    const H: f64 = 1e-3;
    const OFFSETS: [f64; 5] = [-2.0 * H, -H, 0.0, H, 2.0 * H];

    #[test]
    fn phi_q_dot_matches_finite_differences() {
        let robot = case_a();
        let q = [0.3, -0.8, 1.1, 0.4, -0.6, 0.9];
        let qd = Vector6::new(0.7, -0.3, 0.5, 1.1, -0.9, 0.4);
        for leg in [0, 3] {
            let mut samples = [Matrix6::zeros(); 5];
            for (s, o) in samples.iter_mut().zip(OFFSETS) {
                let qs: [f64; 6] = std::array::from_fn(|j| q[j] + qd[j] * o);
                let mut f = LegFrames::default();
                leg_fk(&robot.legs[leg], &qs, &mut f);
                *s = phi_q(&robot, leg, &f);
            }
            let fd = Matrix6::from_fn(|r, c| richardson(&samples.map(|m| m[(r, c)]), H).0);
            let mut f = LegFrames::default();
            leg_fk(&robot.legs[leg], &q, &mut f);
            let e = rel_err(phi_q_dot(&robot, leg, &f, &qd).iter(), fd.iter(), 1e-3);
            assert!(e < 1e-8, "leg {leg}: {e:e}");
        }
    }

    #[test]
    fn joint_rates_and_jacobian_derivatives_match_finite_differences_along_a_path() {
        for (name, robot, x, q) in closed_robots() {
            // Path through x at s = 0; IK samples from the solution at x.
            let xs = OFFSETS.map(|s| pose_path(&x, s));
            let qs = xs.map(|xk| solve_at(&robot, &xk, &q));
            let frames = qs.map(|qk| frames_of(&robot, &qk));
            let jacs: Vec<PkmJacobians> =
                (0..5).map(|k| PkmJacobians::new(&robot, &xs[k], &frames[k]).unwrap()).collect();
            let (xd, xdd) = pose_path_rates(0.0);
            let jac = &jacs[2];
            let motion = pkm_joint_motion(&robot, jac, &frames[2], &xd, &xdd);
            // Platform coordinates along the same path.
            let pm: Vec<FrameMotion> = OFFSETS
                .iter()
                .map(|&s| {
                    let (xd, xdd) = pose_path_rates(s);
                    platform_motion(&robot, &FrameMotion { x: pose_path(&x, s), xd, xdd }).unwrap()
                })
                .collect();
            let jps: Vec<[Matrix6<f64>; 6]> =
                (0..5).map(|k| jacs[k].platform_blocks(&robot, &pm[k].x)).collect();
            for i in 0..6 {
                let (mut fd_qd, mut fd_qdd) = (Vector6::zeros(), Vector6::zeros());
                for j in 0..6 {
                    let (d1, d2) = richardson(&qs.map(|qk| qk[i][j]), H);
                    fd_qd[j] = d1;
                    fd_qdd[j] = d2;
                }
                let m = &motion[i];
                let e1 = rel_err(m.qd.iter(), fd_qd.iter(), 1e-3);
                let e2 = rel_err(m.qdd.iter(), fd_qdd.iter(), 1e-3);
                assert!(e1 < 1e-6 && e2 < 1e-6, "{name} leg {}: q̇ {e1:e}, q̈ {e2:e}", i + 1);
                // J̇_q,x against differences of J_q,x; q̈ = J ẍ + J̇ ẋ.
                let jd = jacobian_dot(jac, i, &m.phi_q_dot, &xd);
                let fd = Matrix6::from_fn(|r, c| {
                    richardson(&[0, 1, 2, 3, 4].map(|k| jacs[k].j_qx[i][(r, c)]), H).0
                });
                let e = rel_err(jd.iter(), fd.iter(), 1e-3);
                assert!(e < 1e-6, "{name} leg {}: J̇_q,x {e:e}", i + 1);
                let (vxd, vxdd) = (Vector6::from(xd), Vector6::from(xdd));
                let qdd = jac.j_qx[i] * vxdd + jd * vxd;
                assert!((qdd - m.qdd).amax() < 1e-10 * m.qdd.amax().max(1.0), "{name}");
                // Platform coordinates: J̇_P and q̈ = J_P ẍ_P + J̇_P ẋ_P.
                let jpd =
                    platform_jacobian_dot(&robot, jac, i, &jps[2][i], &m.phi_q_dot, &pm[2].x, &pm[2].xd);
                let fd =
                    Matrix6::from_fn(|r, c| richardson(&[0, 1, 2, 3, 4].map(|k| jps[k][i][(r, c)]), H).0);
                let e = rel_err(jpd.iter(), fd.iter(), 1e-3);
                assert!(e < 1e-6, "{name} leg {}: J̇_P {e:e}", i + 1);
                let (pxd, pxdd) = (Vector6::from(pm[2].xd), Vector6::from(pm[2].xdd));
                let qdd = jps[2][i] * pxdd + jpd * pxd;
                assert!((qdd - m.qdd).amax() < 1e-9 * m.qdd.amax().max(1.0), "{name} leg {}", i + 1);
                assert!((jps[2][i] * pxd - m.qd).amax() < 1e-10 * m.qd.amax().max(1.0), "{name}");
            }
        }
    }

    #[test]
    fn transport_matches_finite_differences_and_round_trips() {
        for (name, robot, x, _) in closed_robots() {
            let motion_at = |s: f64| {
                let (xd, xdd) = pose_path_rates(s);
                FrameMotion { x: pose_path(&x, s), xd, xdd }
            };
            let p: Vec<FrameMotion> =
                OFFSETS.iter().map(|&s| platform_motion(&robot, &motion_at(s)).unwrap()).collect();
            // Pose: T_0_P = T_0_E·T_P_E⁻¹.
            let t_0_p = robot.platform_pose(&Pose::from_xyz_euler(&x));
            let pp = Pose::from_xyz_euler(&p[2].x);
            assert!((pp.rot - t_0_p.rot).amax() < 1e-14 && (pp.pos - t_0_p.pos).amax() < 1e-14, "{name}");
            for k in 0..6 {
                let (d1, d2) = richardson(&[0, 1, 2, 3, 4].map(|m| p[m].x[k]), H);
                assert!((d1 - p[2].xd[k]).abs() < 1e-8, "{name} ẋ_P[{k}]");
                assert!((d2 - p[2].xdd[k]).abs() < 1e-7, "{name} ẍ_P[{k}]");
            }
            let back = ee_motion(&robot, &p[2]).unwrap();
            let e = motion_at(0.0);
            for k in 0..6 {
                assert!((back.x[k] - e.x[k]).abs() < 1e-13, "{name}");
                assert!((back.xd[k] - e.xd[k]).abs() < 1e-13, "{name}");
                assert!((back.xdd[k] - e.xdd[k]).abs() < 1e-12, "{name}");
            }
        }
    }

    #[test]
    fn transport_rejects_euler_singular_and_non_finite_poses() {
        let robot = case_a();
        let m =
            FrameMotion { x: [0.0, 0.0, 0.4, 0.2, std::f64::consts::FRAC_PI_2, 0.1], ..Default::default() };
        assert!(platform_motion(&robot, &m).is_none());
        let m = FrameMotion { x: [f64::NAN, 0.0, 0.4, 0.2, 0.1, 0.1], ..Default::default() };
        assert!(platform_motion(&robot, &m).is_none());
    }
}
