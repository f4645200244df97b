//! Closure equations of the parallel robot (docs/model.md §2.1): the test residual "constr1" and the
//! velocity-level matrices `Φ_q,i`, `Φ_x,i` of each leg (frame 0). The 36×36 `Φ_q` is block
//! diagonal and is only ever handled per leg.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

use super::leg_fk::{LegFrames, leg_jacobian};
use crate::math::{Pose, euler_xyz, skew};
use crate::robot::Robot;

/// `r_E_Bi = R_P_Eᵀ(r_P_Bi − r_P_E)`: coupling point `B_i` in the end-effector frame (m, docs/model.md §2.1).
#[inline]
pub fn ee_coupling_point(robot: &Robot, leg: usize) -> Vector3<f64> {
    robot.t_p_e.rot.transpose() * (robot.platform_frames[leg].pos - robot.t_p_e.pos)
}

/// Closure residual of leg `leg` (0-based) at the end-effector pose `t_0_e` (docs/model.md §2.1):
/// `[Φ_t,i; Φ_r,i]` with `Φ_t,i = r_0_Ci(q_i) − r_0_E − R_0_E r_E_Bi` (m) and
/// `Φ_r,i = φ_XYZ(R_0_E(q_i)·R_0_E(x)ᵀ)` (rad), `R_0_E(q_i) = R_0_Ai R_Ai_Ci(q_i) R_P_Biᵀ R_P_E`.
/// `frames` is the leg's forward kinematics in its base frame.
pub fn leg_closure_residual(robot: &Robot, leg: usize, t_0_e: &Pose, frames: &LegFrames) -> Vector6<f64> {
    let a = &robot.base_frames[leg];
    let r_0_c = a.transform_point(&frames.pos[6]);
    let phi_t = r_0_c - t_0_e.pos - t_0_e.rot * ee_coupling_point(robot, leg);
    let r_0_e_q = a.rot * frames.rot[6] * robot.platform_frames[leg].rot.transpose() * robot.t_p_e.rot;
    let phi_r = euler_xyz(&(r_0_e_q * t_0_e.rot.transpose()));
    Vector6::new(phi_t[0], phi_t[1], phi_t[2], phi_r[0], phi_r[1], phi_r[2])
}

/// Test residual "constr1" (`residual` of `prfit robot`): largest absolute entry of
/// `[Φ_t,i; Φ_r,i]` over all legs (m and rad mixed, docs/model.md §2.1). NaN if any entry is NaN.
pub fn closure_residual(robot: &Robot, t_0_e: &Pose, frames: &[LegFrames; 6]) -> f64 {
    let mut m = 0.0_f64;
    for (i, f) in frames.iter().enumerate() {
        for v in leg_closure_residual(robot, i, t_0_e, f).iter() {
            if v.is_nan() {
                return f64::NAN;
            }
            m = m.max(v.abs());
        }
    }
    m
}

/// `Φ_q,i = [R_0_Ai J_t,i; R_0_Ai J_ω,i]` (frame 0; column j = `[z_j × (O_6 − O_j); z_j]`,
/// docs/model.md §2.1) of leg `leg` (0-based) from its forward kinematics.
#[inline]
pub fn phi_q(robot: &Robot, leg: usize, frames: &LegFrames) -> Matrix6<f64> {
    rotate_twist_rows(&robot.base_frames[leg].rot, &leg_jacobian(frames))
}

/// `blkdiag(R, R)·M`: maps the twist rows of `M` from a leg base frame to frame 0.
#[inline]
pub(crate) fn rotate_twist_rows(r: &Matrix3<f64>, m: &Matrix6<f64>) -> Matrix6<f64> {
    let mut out = Matrix6::zeros();
    out.fixed_view_mut::<3, 6>(0, 0).copy_from(&(r * m.fixed_view::<3, 6>(0, 0)));
    out.fixed_view_mut::<3, 6>(3, 0).copy_from(&(r * m.fixed_view::<3, 6>(3, 0)));
    out
}

/// `Φ_x,i = [[−I₃, [r]× T(φ)], [0, −T(φ)]]` (docs/model.md §2.1) with `r = R_0_E r_E_Bi` (m, frame 0)
/// and `t = T(φ)` of the end-effector Euler angles. With `r = R_0_P r_P_Bi` and `T(φ_P)` it is the
/// same matrix for platform coordinates (docs/model.md §2.5).
#[inline]
pub fn phi_x(r: &Vector3<f64>, t: &Matrix3<f64>) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-Matrix3::identity()));
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&(skew(r) * t));
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-t));
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::robots::{closed_robots, frames_of};
    use crate::kinematics::leg_fk::leg_fk;
    use crate::math::euler_xyz_matrix;

    #[test]
    fn residual_vanishes_at_solutions_and_sees_perturbations() {
        for (name, robot, x, q) in closed_robots() {
            let t_0_e = Pose::from_xyz_euler(&x);
            let r = closure_residual(&robot, &t_0_e, &frames_of(&robot, &q));
            assert!(r < 1e-12, "{name}: {r:e}");
            let mut qp = q;
            qp[3][2] += 1e-6;
            let rp = closure_residual(&robot, &t_0_e, &frames_of(&robot, &qp));
            assert!(rp > 1e-8 && rp < 1e-5, "{name}: {rp:e}");
            qp[0][0] = f64::NAN;
            assert!(closure_residual(&robot, &t_0_e, &frames_of(&robot, &qp)).is_nan());
        }
    }

    #[test]
    fn phi_q_and_phi_x_are_derivatives_of_the_residual() {
        // At a closed configuration Φ_r ≈ rotation vector, so ∂Φ/∂q = Φ_q,i and ∂Φ/∂x = Φ_x,i.
        let h = 1e-6;
        for (name, robot, x, q) in closed_robots() {
            let t_0_e = Pose::from_xyz_euler(&x);
            let t = euler_xyz_matrix(&nalgebra::Vector3::new(x[3], x[4], x[5]));
            for i in 0..6 {
                let mut f = LegFrames::default();
                leg_fk(&robot.legs[i], &q[i], &mut f);
                let pq = phi_q(&robot, i, &f);
                let px = phi_x(&(t_0_e.rot * ee_coupling_point(&robot, i)), &t);
                let mut fd_q = Matrix6::zeros();
                let mut fd_x = Matrix6::zeros();
                for k in 0..6 {
                    let (mut qp, mut qm) = (q[i], q[i]);
                    qp[k] += h;
                    qm[k] -= h;
                    let (mut fp, mut fm) = (LegFrames::default(), LegFrames::default());
                    leg_fk(&robot.legs[i], &qp, &mut fp);
                    leg_fk(&robot.legs[i], &qm, &mut fm);
                    let d = (leg_closure_residual(&robot, i, &t_0_e, &fp)
                        - leg_closure_residual(&robot, i, &t_0_e, &fm))
                        / (2.0 * h);
                    fd_q.set_column(k, &d);
                    let (mut xp, mut xm) = (x, x);
                    xp[k] += h;
                    xm[k] -= h;
                    let d = (leg_closure_residual(&robot, i, &Pose::from_xyz_euler(&xp), &f)
                        - leg_closure_residual(&robot, i, &Pose::from_xyz_euler(&xm), &f))
                        / (2.0 * h);
                    fd_x.set_column(k, &d);
                }
                assert!((fd_q - pq).amax() < 1e-8 * pq.amax().max(1.0), "{name} leg {i}: Φ_q");
                assert!((fd_x - px).amax() < 1e-8 * px.amax().max(1.0), "{name} leg {i}: Φ_x");
            }
        }
    }
}
