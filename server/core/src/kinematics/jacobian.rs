//! Jacobians of the parallel robot and their condition numbers (docs/model.md §2.5).
//!
//! Per leg `J_q,x,i = −Φ_q,i⁻¹Φ_x,i` (6×6 blocks of the 36×6 `J_q,x`); one LU of `Φ_q,i` per leg
//! and sample serves every solve with it (velocities, accelerations, `J̇_q,x`, platform coordinates).

use nalgebra::{Matrix3, Matrix6, U6, Vector3, Vector6};

use super::closure::{ee_coupling_point, phi_q, phi_x};
use super::leg_fk::LegFrames;
use crate::math::linalg::cond6;
use crate::math::{Pose, euler_xyz_matrix};
use crate::robot::Robot;

/// Actuator position resolution `Δq_a = 7″` (rad) of the position-error measure (docs/model.md §2.5).
pub const ACTUATOR_RESOLUTION: f64 = 7.0 / 3600.0 * std::f64::consts::PI / 180.0;

/// Partial-pivot LU of one 6×6 leg block.
pub type Lu6 = nalgebra::LU<f64, U6, U6>;

/// Why the Jacobians could not be formed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum JacobianError {
    /// Inputs (pose or leg frames) are not finite.
    #[error("non-finite pose or joint frames")]
    NonFinite,
    /// `Φ_q,i` of leg `leg` (1-based) is exactly singular (`cond(Φ_q,i) = ∞`).
    #[error("closure Jacobian of leg {leg} is singular")]
    LegSingular {
        /// 1-based leg index.
        leg: usize,
    },
}

/// `J_qa_x` from the leg blocks of `J_q,x` (or `J_P`): row 1 of each block = joint 1 of each leg
/// (rows 1, 7, …, 31 of the 36×6 matrix); columns `[v_x, v_y, v_z, φ̇1, φ̇2, φ̇3]` (docs/model.md §2.5).
#[inline]
pub fn jacobian_qa_x(blocks: &[Matrix6<f64>; 6]) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    for (i, b) in blocks.iter().enumerate() {
        m.set_row(i, &b.row(0));
    }
    m
}

/// Position error `e = ‖ |J_x_qa[1:3, :]|·Δq_a ‖₂` (m) with element-wise absolute values and
/// `Δq_a` = [`ACTUATOR_RESOLUTION`] on every actuator (docs/model.md §2.5).
#[inline]
pub fn position_error(j_x_qa: &Matrix6<f64>) -> f64 {
    let e = Vector3::from_fn(|r, _| (0..6).map(|c| j_x_qa[(r, c)].abs()).sum::<f64>());
    e.norm() * ACTUATOR_RESOLUTION
}

/// Velocity-level kinematics of the robot at one sample (docs/model.md §2.1, §2.5), end-effector
/// coordinates `x = [r_0_E; φ]`, frame 0.
#[derive(Clone, Debug)]
pub struct PkmJacobians {
    /// Euler angles `φ` of `R_0_E` (rad) the rates refer to.
    pub phi: Vector3<f64>,
    /// `T(φ)`.
    pub t: Matrix3<f64>,
    /// `r_i = R_0_E r_E_Bi` per leg (m, frame 0).
    pub r: [Vector3<f64>; 6],
    /// `Φ_q,i` per leg (frame 0).
    pub phi_q: [Matrix6<f64>; 6],
    /// LU of each `Φ_q,i`.
    pub lu: [Lu6; 6],
    /// Leg blocks `J_q,x,i = −Φ_q,i⁻¹Φ_x,i` (rad per m / rad per Euler rad).
    pub j_qx: [Matrix6<f64>; 6],
    /// `J_qa_x` (6×6, rows = legs).
    pub j_qa_x: Matrix6<f64>,
    /// `J_x_qa = J_qa_x⁻¹`; `None` if `J_qa_x` is exactly singular (then [`Self::cond`] is ∞).
    pub j_x_qa: Option<Matrix6<f64>>,
}

impl PkmJacobians {
    /// Forms all leg blocks at the end-effector pose vector `x = [r_0_E; φ]` (m; rad) from the
    /// legs' forward kinematics `frames` (leg base frames), e.g. as left by
    /// [`super::pkm_ik::pkm_ik`].
    pub fn new(robot: &Robot, x: &[f64; 6], frames: &[LegFrames; 6]) -> Result<Self, JacobianError> {
        if !x.iter().all(|v| v.is_finite()) {
            return Err(JacobianError::NonFinite);
        }
        let pose = Pose::from_xyz_euler(x);
        let phi = Vector3::new(x[3], x[4], x[5]);
        let t = euler_xyz_matrix(&phi);
        let r: [Vector3<f64>; 6] = std::array::from_fn(|i| pose.rot * ee_coupling_point(robot, i));
        let phi_q: [Matrix6<f64>; 6] = std::array::from_fn(|i| phi_q(robot, i, &frames[i]));
        let lu: [Lu6; 6] = std::array::from_fn(|i| phi_q[i].lu());
        for i in 0..6 {
            if !phi_q[i].iter().all(|v| v.is_finite()) {
                return Err(JacobianError::NonFinite);
            }
            if !lu[i].is_invertible() {
                return Err(JacobianError::LegSingular { leg: i + 1 });
            }
        }
        let j_qx = leg_blocks(&lu, &r, &t);
        let j_qa_x = jacobian_qa_x(&j_qx);
        let j_x_qa = j_qa_x.lu().try_inverse().filter(|m| m.iter().all(|v| v.is_finite()));
        Ok(Self { phi, t, r, phi_q, lu, j_qx, j_qa_x, j_x_qa })
    }

    /// `Φ_q,i⁻¹·rhs` for leg `leg` (0-based) with the stored LU.
    #[inline]
    pub fn solve_phi_q(&self, leg: usize, rhs: &Vector6<f64>) -> Vector6<f64> {
        self.lu[leg].solve(rhs).unwrap_or_else(|| Vector6::repeat(f64::NAN))
    }

    /// `Φ_q,i⁻¹·rhs` for a 6×6 right-hand side.
    #[inline]
    pub fn solve_phi_q_mat(&self, leg: usize, rhs: &Matrix6<f64>) -> Matrix6<f64> {
        self.lu[leg].solve(rhs).unwrap_or_else(|| Matrix6::repeat(f64::NAN))
    }

    /// `cond(J_qa_x) = σ_max/σ_min` (= `cond(J_x_qa)`, mixed m/rad, docs/model.md §2.5).
    #[inline]
    pub fn cond(&self) -> f64 {
        cond6(&self.j_qa_x)
    }

    /// `cond(Φ_q,i)` of leg `leg` (0-based; docs/model.md §2.4 step 5, §4.3).
    #[inline]
    pub fn cond_phi_q(&self, leg: usize) -> f64 {
        cond6(&self.phi_q[leg])
    }

    /// `cond(J_q,x leg rows)` = condition number of the leg block `J_q,x,i` (docs/model.md §2.4 step 5).
    #[inline]
    pub fn cond_leg(&self, leg: usize) -> f64 {
        cond6(&self.j_qx[leg])
    }

    /// `J_qi_qa = J_q,x,i·J_x_qa`: actuator rates → all joint rates of leg `leg` (0-based),
    /// coordinate-free (docs/model.md §2.5); `None` if `J_qa_x` is singular.
    #[inline]
    pub fn j_qi_qa(&self, leg: usize) -> Option<Matrix6<f64>> {
        self.j_x_qa.map(|m| self.j_qx[leg] * m)
    }

    /// Position error of [`position_error`] (m); ∞ if `J_qa_x` is singular.
    #[inline]
    pub fn position_error(&self) -> f64 {
        self.j_x_qa.as_ref().map_or(f64::INFINITY, position_error)
    }

    /// Leg blocks of `J_P` (docs/model.md §2.5): the same Jacobian for the platform pose vector
    /// `x_P = [r_0_P; φ_P]` (with `r = R_0_P r_P_Bi`, `T(φ_P)`), reusing the stored LUs.
    pub fn platform_blocks(&self, robot: &Robot, x_p: &[f64; 6]) -> [Matrix6<f64>; 6] {
        let pose = Pose::from_xyz_euler(x_p);
        let t = euler_xyz_matrix(&Vector3::new(x_p[3], x_p[4], x_p[5]));
        let r: [Vector3<f64>; 6] = std::array::from_fn(|i| pose.rot * robot.platform_frames[i].pos);
        leg_blocks(&self.lu, &r, &t)
    }
}

/// `−Φ_q,i⁻¹Φ_x,i` for all legs.
fn leg_blocks(lu: &[Lu6; 6], r: &[Vector3<f64>; 6], t: &Matrix3<f64>) -> [Matrix6<f64>; 6] {
    std::array::from_fn(|i| {
        let m = -phi_x(&r[i], t);
        lu[i].solve(&m).unwrap_or_else(|| Matrix6::repeat(f64::NAN))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::case_a::{CASE_A_POSE, CASE_A_Q, COND, J_QA_X, J_X_QA, POSITION_ERROR, case_a};
    use crate::fixtures::robots::{closed_robots, frames_of, rel_err, solve_at};
    use crate::kinematics::motion::{FrameMotion, platform_motion};

    /// Printed to 9 significant digits: relative 1e-8 per entry covers the rounding.
    fn assert_printed(actual: &Matrix6<f64>, expected: &[[f64; 6]; 6], what: &str) {
        for r in 0..6 {
            for c in 0..6 {
                let (a, e) = (actual[(r, c)], expected[r][c]);
                assert!((a - e).abs() <= 1e-8 * e.abs(), "{what}[{r}][{c}]: {a} vs {e}");
            }
        }
    }

    #[test]
    fn case_a_jacobians_match_reference() {
        let robot = case_a();
        let x = CASE_A_POSE;
        let q = solve_at(&robot, &x, &CASE_A_Q);
        let jac = PkmJacobians::new(&robot, &x, &frames_of(&robot, &q)).unwrap();
        assert_printed(&jac.j_qa_x, &J_QA_X, "J_qa_x");
        let j_x_qa = jac.j_x_qa.unwrap();
        assert_printed(&j_x_qa, &J_X_QA, "J_x_qa");
        // cond = 73.3967, e = 3.83444e-5 m (6 digits: half a unit of the last digit).
        assert!((jac.cond() - COND).abs() <= 0.5e-4, "cond {}", jac.cond());
        assert!((jac.position_error() - POSITION_ERROR).abs() <= 0.5e-10, "e {}", jac.position_error());
        assert!((ACTUATOR_RESOLUTION - 3.3937e-5).abs() < 1e-9);
        // E = P in Case A: the platform blocks are the same.
        let jp = jac.platform_blocks(&robot, &x);
        for i in 0..6 {
            assert!((jp[i] - jac.j_qx[i]).amax() < 1e-14);
        }
    }

    #[test]
    fn derived_matrices_are_consistent() {
        for (name, robot, x, q) in closed_robots() {
            let jac = PkmJacobians::new(&robot, &x, &frames_of(&robot, &q)).unwrap();
            let j_x_qa = jac.j_x_qa.unwrap();
            assert!((jac.j_qa_x * j_x_qa - Matrix6::identity()).amax() < 1e-10, "{name}");
            assert!((cond6(&j_x_qa) / jac.cond() - 1.0).abs() < 1e-8, "{name}");
            for i in 0..6 {
                let jq = jac.j_qi_qa(i).unwrap();
                // Joint 1 of leg i is actuator i.
                let e_i = Matrix6::<f64>::identity().row(i).into_owned();
                assert!((jq.row(0) - e_i).amax() < 1e-10, "{name} leg {i}");
                assert!((jq * jac.j_qa_x - jac.j_qx[i]).amax() < 1e-9 * jac.j_qx[i].amax(), "{name}");
                assert!(jac.cond_phi_q(i) >= 1.0 && jac.cond_leg(i) >= 1.0);
                let solved = jac.solve_phi_q_mat(i, &jac.phi_q[i]);
                assert!((solved - Matrix6::identity()).amax() < 1e-10);
            }
        }
    }

    #[test]
    fn position_error_sums_absolute_rows() {
        let mut m = Matrix6::zeros();
        m[(0, 0)] = 1.0;
        m[(0, 1)] = -2.0;
        m[(2, 5)] = -2.0;
        m[(4, 4)] = 100.0; // rotational rows do not count
        let e = position_error(&m);
        assert!((e - 13.0f64.sqrt() * ACTUATOR_RESOLUTION).abs() < 1e-18);
    }

    #[test]
    fn leg_blocks_match_finite_differences_of_the_ik() {
        let h = 1e-5;
        for (name, robot, x, q) in closed_robots() {
            let jac = PkmJacobians::new(&robot, &x, &frames_of(&robot, &q)).unwrap();
            // Platform pose vector of this sample and its Jacobian.
            let xp = platform_motion(&robot, &FrameMotion { x, ..Default::default() }).unwrap().x;
            let jp = jac.platform_blocks(&robot, &xp);
            let ee_of = |xp: &[f64; 6]| {
                let t_0_e = Pose::from_xyz_euler(xp).compose(&robot.t_p_e);
                t_0_e.to_xyz_euler()
            };
            let mut fd = [Matrix6::zeros(); 6];
            let mut fd_p = [Matrix6::zeros(); 6];
            for k in 0..6 {
                let (mut a, mut b) = (x, x);
                a[k] += h;
                b[k] -= h;
                let (qa, qb) = (solve_at(&robot, &a, &q), solve_at(&robot, &b, &q));
                let (mut pa, mut pb) = (xp, xp);
                pa[k] += h;
                pb[k] -= h;
                let (ra, rb) = (solve_at(&robot, &ee_of(&pa), &q), solve_at(&robot, &ee_of(&pb), &q));
                for i in 0..6 {
                    for j in 0..6 {
                        fd[i][(j, k)] = (qa[i][j] - qb[i][j]) / (2.0 * h);
                        fd_p[i][(j, k)] = (ra[i][j] - rb[i][j]) / (2.0 * h);
                    }
                }
            }
            for i in 0..6 {
                let e = rel_err(jac.j_qx[i].iter(), fd[i].iter(), 1e-3);
                assert!(e < 1e-6, "{name} leg {}: J_q,x rel err {e:e}", i + 1);
                let e = rel_err(jp[i].iter(), fd_p[i].iter(), 1e-3);
                assert!(e < 1e-6, "{name} leg {}: J_P rel err {e:e}", i + 1);
            }
        }
    }

    #[test]
    fn singular_inputs_are_reported() {
        let robot = case_a();
        let x = CASE_A_POSE;
        let frames = frames_of(&robot, &CASE_A_Q);
        let mut bad = x;
        bad[2] = f64::NAN;
        assert_eq!(PkmJacobians::new(&robot, &bad, &frames).unwrap_err(), JacobianError::NonFinite);
        // Leg 3 in its wrist singularity with all joint axes through one point is not needed:
        // a zero-length leg makes Φ_q,i exactly singular.
        let mut f = frames;
        f[2] = LegFrames::default();
        assert_eq!(PkmJacobians::new(&robot, &x, &f).unwrap_err(), JacobianError::LegSingular { leg: 3 });
    }
}
