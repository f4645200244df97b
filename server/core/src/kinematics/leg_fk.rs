//! Forward kinematics of one leg on its MDH chain (docs/model.md §1.2, §2.1).
//!
//! All quantities are in the leg base frame `A_i` (= MDH frame 0).

use nalgebra::{Matrix3, Matrix6, Vector3};

use crate::robot::LegDh;

/// Frames 0..6 of one leg: orientation and origin `O_j` in the leg base frame (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegFrames {
    /// `R_0_j`, j = 0..6.
    pub rot: [Matrix3<f64>; 7],
    /// `O_j`, j = 0..6 (m).
    pub pos: [Vector3<f64>; 7],
}

impl Default for LegFrames {
    fn default() -> Self {
        Self { rot: [Matrix3::identity(); 7], pos: [Vector3::zeros(); 7] }
    }
}

impl LegFrames {
    /// Joint axis `z_j` of joint j = 1..6 (unit vector).
    #[inline]
    pub fn axis(&self, j: usize) -> Vector3<f64> {
        self.rot[j].column(2).into_owned()
    }
}

/// `(sin α_j, cos α_j)` of the six joint twists of `dh`: the part of [`leg_fk`] that does not
/// depend on `q`, computed once per IK solve by [`leg_fk_with`]'s callers.
#[inline]
pub fn twist_sin_cos(dh: &LegDh) -> [(f64, f64); 6] {
    dh.alpha.map(f64::sin_cos)
}

/// Computes all frames for joint angles `q` (rad):
/// `T_{j−1,j} = Rx(α_j)·Tx(a_j)·Rz(q_j)·Tz(d_j)`, so `O_j = O_{j−1} + a_j x_{j−1} + d_j z_j`.
#[inline]
pub fn leg_fk(dh: &LegDh, q: &[f64; 6], out: &mut LegFrames) {
    leg_fk_with(dh, &twist_sin_cos(dh), q, out);
}

/// [`leg_fk`] with the twists' `(sin α_j, cos α_j)` given ([`twist_sin_cos`] of `dh`): the same
/// operations, bit for bit, without the six twist sines and cosines per call.
#[inline]
pub fn leg_fk_with(dh: &LegDh, twist: &[(f64, f64); 6], q: &[f64; 6], out: &mut LegFrames) {
    out.rot[0] = Matrix3::identity();
    out.pos[0] = Vector3::zeros();
    for j in 0..6 {
        let (sa, ca) = twist[j];
        let (sq, cq) = q[j].sin_cos();
        // Rx(α)·Rz(q)
        let local = Matrix3::new(cq, -sq, 0.0, ca * sq, ca * cq, -sa, sa * sq, sa * cq, ca);
        let prev = out.rot[j];
        let rot = prev * local;
        let x_prev = prev.column(0).into_owned();
        let z = rot.column(2).into_owned();
        out.pos[j + 1] = out.pos[j] + x_prev * dh.a[j] + z * dh.d[j];
        out.rot[j + 1] = rot;
    }
}

/// Geometric Jacobian of frame 6 (docs/model.md §2.1): column j = `[z_j × (O_6 − O_j); z_j]`,
/// mapping `q̇` to `[v_O6; ω_6]` in the leg base frame.
#[inline]
pub fn leg_jacobian(frames: &LegFrames) -> Matrix6<f64> {
    let mut jac = Matrix6::zeros();
    let o6 = frames.pos[6];
    for j in 0..6 {
        let z = frames.axis(j + 1);
        let v = z.cross(&(o6 - frames.pos[j + 1]));
        jac.fixed_view_mut::<3, 1>(0, j).copy_from(&v);
        jac.fixed_view_mut::<3, 1>(3, j).copy_from(&z);
    }
    jac
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::LegChain;

    fn test_leg() -> LegDh {
        LegChain::Rrrs.mdh(&[0.2, 0.3, 0.25, 0.7, 1.1, 0.4, 0.05, 0.03, -0.04, 0.1])
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let dh = test_leg();
        let q = [0.3, -0.4, 1.2, 0.5, -0.9, 0.2];
        let mut f = LegFrames::default();
        leg_fk(&dh, &q, &mut f);
        let jac = leg_jacobian(&f);
        let h = 1e-6;
        for j in 0..6 {
            let (mut qp, mut qm) = (q, q);
            qp[j] += h;
            qm[j] -= h;
            let (mut fp, mut fm) = (LegFrames::default(), LegFrames::default());
            leg_fk(&dh, &qp, &mut fp);
            leg_fk(&dh, &qm, &mut fm);
            let v = (fp.pos[6] - fm.pos[6]) / (2.0 * h);
            let rd = (fp.rot[6] - fm.rot[6]) / (2.0 * h) * f.rot[6].transpose();
            let w = Vector3::new(rd[(2, 1)], rd[(0, 2)], rd[(1, 0)]);
            assert!((v - jac.fixed_view::<3, 1>(0, j)).norm() < 1e-8);
            assert!((w - jac.fixed_view::<3, 1>(3, j)).norm() < 1e-8);
        }
    }

    /// 6-RUUR (`S6RRRRRR6V2`): U(2,3) at O2 = O3, z4 ∥ z3, U(4,5) at O4 = O5, z6 ∥ z5, and the
    /// two reach conditions of its leg IK: with `w = O6 − d6·z6 − O2`, `w·z6 = a4 (x3·z6)` (|·| ≤ |a4|)
    /// and `w·z3 − d4 = a6 (x5·z3)` (|·| ≤ |a6|), since z3 ⟂ z6 and x5 ⟂ z6.
    #[test]
    fn ruur_joint_geometry() {
        use crate::math::SplitMix64;
        let mut rng = SplitMix64::new(6);
        for _ in 0..50 {
            let v: [f64; 7] = std::array::from_fn(|_| rng.uniform(-0.8, 0.8));
            let alpha2 = rng.uniform(0.0, std::f64::consts::FRAC_PI_2);
            let dh = LegChain::Ruur.mdh(&[v[0], v[1], v[2], alpha2, 0.0, v[3], v[4], v[5]]);
            let q: [f64; 6] = std::array::from_fn(|_| rng.uniform(-3.0, 3.0));
            let mut f = LegFrames::default();
            leg_fk(&dh, &q, &mut f);
            let z = |j: usize| f.axis(j);
            let x = |j: usize| f.rot[j].column(0).into_owned();
            assert!((f.pos[3] - f.pos[2]).norm() < 1e-12 && (f.pos[5] - f.pos[4]).norm() < 1e-12);
            assert!(z(4).cross(&z(3)).norm() < 1e-12 && z(6).cross(&z(5)).norm() < 1e-12);
            assert!(z(3).dot(&z(2)).abs() < 1e-12 && z(5).dot(&z(4)).abs() < 1e-12);
            assert!(z(3).dot(&z(6)).abs() < 1e-12 && x(5).dot(&z(6)).abs() < 1e-12);
            let (a4, a6, d4, d6) = (dh.a[3], dh.a[5], dh.d[3], dh.d[5]);
            let w = f.pos[6] - z(6) * d6 - f.pos[2];
            assert!((w.dot(&z(6)) - a4 * x(3).dot(&z(6))).abs() < 1e-12);
            assert!((w.dot(&z(3)) - d4 - a6 * x(5).dot(&z(3))).abs() < 1e-12);
            assert!(((f.pos[4] - f.pos[3]).norm() - dh.segment_length(3)).abs() < 1e-12);
        }
    }
}
