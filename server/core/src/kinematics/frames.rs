//! World → base frame change of task geometry and of pose samples with their Euler-rate
//! derivatives (docs/model.md §4.1 last bullet).
//!
//! All task geometry is given in the world W; kinematics runs in the base frame 0. Per
//! particle one [`WorldToBase`] is formed from `T_W_0`; it maps points
//! `r_0 = R_W_0ᵀ(r_W − r_W_0)`, free vectors `v_0 = R_W_0ᵀv_W` and poses, velocities and
//! accelerations in Euler-rate coordinates:
//!
//! * `R_0_E = R_W_0ᵀR_W_E`, `φ_0 = φ_XYZ(R_0_E)`;
//! * `ω_0 = R_W_0ᵀT(φ_W)φ̇_W`, `φ̇_0 = T(φ_0)⁻¹ω_0`;
//! * `a_0 = R_W_0ᵀa_W`, `α_0 = R_W_0ᵀ(T(φ_W)φ̈_W + Ṫ_Wφ̇_W)`,
//!   `φ̈_0 = T(φ_0)⁻¹(α_0 − Ṫ(φ_0, φ̇_0)φ̇_0)`.
//!
//! Everything is fixed-size and allocation-free.

use std::f64::consts::TAU;

use nalgebra::{Matrix3, Vector3};

use super::motion::{FrameMotion, MIN_COS_PHI2, twist, twist_dot};
use crate::math::{Pose, euler_xyz, euler_xyz_dot_matrix};

/// The frame change world → base of one particle: `R_W_0ᵀ` and `r_W_0` (docs/model.md §4.1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldToBase {
    /// `R_W_0ᵀ`.
    rot_t: Matrix3<f64>,
    /// Base origin in the world `r_W_0` (m).
    origin: Vector3<f64>,
}

impl WorldToBase {
    /// From the base pose `T_W_0` (e.g. `Robot::t_w_0`).
    pub fn new(t_w_0: &Pose) -> Self {
        Self { rot_t: t_w_0.rot.transpose(), origin: t_w_0.pos }
    }

    /// The identity (world = base frame).
    pub fn identity() -> Self {
        Self::new(&Pose::IDENTITY)
    }

    /// `R_W_0ᵀ`.
    #[inline]
    pub fn rotation_transpose(&self) -> &Matrix3<f64> {
        &self.rot_t
    }

    /// A point: `r_0 = R_W_0ᵀ(r_W − r_W_0)` (m).
    #[inline]
    pub fn point(&self, r_w: &Vector3<f64>) -> Vector3<f64> {
        self.rot_t * (r_w - self.origin)
    }

    /// A free vector (direction, velocity, acceleration): `v_0 = R_W_0ᵀv_W`.
    #[inline]
    pub fn vector(&self, v_w: &Vector3<f64>) -> Vector3<f64> {
        self.rot_t * v_w
    }

    /// An orientation: `R_0_E = R_W_0ᵀR_W_E`.
    #[inline]
    pub fn rotation(&self, r_w_e: &Matrix3<f64>) -> Matrix3<f64> {
        self.rot_t * r_w_e
    }

    /// A pose vector `x_W = [r; φ]` (m; XYZ rad) in the base frame, `[r_0; φ_XYZ(R_0_E)]`.
    ///
    /// The Euler angles are the principal branch of docs/model.md §1.1; with `near` (a base-frame
    /// pose, e.g. of the previous sample) `φ1` and `φ3` are shifted by multiples of 2π to the
    /// values closest to `near`'s, so that poses along a path stay continuous (a ceiling
    /// base puts `φ1` near ±π). `None` if `|cos φ2| < 1e-3` (invalid pose, docs/model.md §1.1) or
    /// a value is not finite.
    pub fn pose(&self, x_w: &[f64; 6], near: Option<&[f64; 6]>) -> Option<[f64; 6]> {
        let pose_w = Pose::from_xyz_euler(x_w);
        let r = self.point(&pose_w.pos);
        let mut phi = euler_xyz(&self.rotation(&pose_w.rot));
        if let Some(n) = near {
            phi[0] = unwrap_near(phi[0], n[3]);
            phi[2] = unwrap_near(phi[2], n[5]);
        }
        let x = [r[0], r[1], r[2], phi[0], phi[1], phi[2]];
        (x.iter().all(|v| v.is_finite()) && phi[1].cos().abs() >= MIN_COS_PHI2).then_some(x)
    }

    /// A pose sample with its Euler-rate velocity and acceleration (world) in the base frame
    /// (docs/model.md §4.1); `near` as in [`WorldToBase::pose`]. `None` if the base-frame pose is
    /// invalid (`|cos φ_0,2| < 1e-3`) or a value is not finite.
    pub fn motion(&self, world: &FrameMotion, near: Option<&[f64; 6]>) -> Option<FrameMotion> {
        let x = self.pose(&world.x, near)?;
        let (v_w, w_w) = twist(&world.x, &world.xd);
        let (a_w, alpha_w) = twist_dot(&world.x, &world.xd, &world.xdd);
        let v = self.vector(&v_w);
        let w = self.vector(&w_w);
        let a = self.vector(&a_w);
        let alpha = self.vector(&alpha_w);

        let phi = Vector3::new(x[3], x[4], x[5]);
        let phid = euler_rates(&phi, &w);
        let phidd = euler_rates(&phi, &(alpha - euler_xyz_dot_matrix(&phi, &phid) * phid));
        let out = FrameMotion {
            x,
            xd: [v[0], v[1], v[2], phid[0], phid[1], phid[2]],
            xdd: [a[0], a[1], a[2], phidd[0], phidd[1], phidd[2]],
        };
        out.xd.iter().chain(&out.xdd).all(|v| v.is_finite()).then_some(out)
    }

    /// The base pose `T_W_0` this transform was built from.
    pub fn base_pose(&self) -> Pose {
        Pose::new(self.rot_t.transpose(), self.origin)
    }
}

/// `φ̇ = T(φ)⁻¹ω` in closed form: with `T = [[1, 0, s2], [0, c1, −s1c2], [0, s1, c1c2]]`,
/// `φ̇3 = (c1ω3 − s1ω2)/c2`, `φ̇2 = c1ω2 + s1ω3`, `φ̇1 = ω1 − s2φ̇3` (docs/model.md §1.1).
#[inline]
fn euler_rates(phi: &Vector3<f64>, w: &Vector3<f64>) -> Vector3<f64> {
    let (s1, c1) = phi[0].sin_cos();
    let (s2, c2) = phi[1].sin_cos();
    let r3 = (c1 * w[2] - s1 * w[1]) / c2;
    Vector3::new(w[0] - s2 * r3, c1 * w[1] + s1 * w[2], r3)
}

/// `a + 2πk` with the integer k that brings it closest to `reference`.
#[inline]
fn unwrap_near(a: f64, reference: f64) -> f64 {
    if !reference.is_finite() {
        return a;
    }
    let k = ((reference - a) / TAU).round();
    if k == 0.0 { a } else { a + k * TAU }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::*;
    use crate::math::{euler_xyz_matrix, rot_x, rot_xyz, rot_z};

    /// A smooth world path `x(t)` (m; rad) with analytic first and second derivatives.
    fn path(t: f64) -> FrameMotion {
        let c = [0.1, -0.2, 1.0, 0.3, -0.4, 2.5];
        let a = [0.2, 0.1, -0.15, 0.5, 0.4, -0.7];
        let w = [1.3, 0.7, 2.1, 1.1, 1.7, 0.9];
        let mut m = FrameMotion::default();
        for j in 0..6 {
            let (s, co) = (w[j] * t).sin_cos();
            m.x[j] = c[j] + a[j] * s;
            m.xd[j] = a[j] * w[j] * co;
            m.xdd[j] = -a[j] * w[j] * w[j] * s;
        }
        m
    }

    fn bases() -> [Pose; 3] {
        [
            Pose::IDENTITY,
            // Ceiling mounting with a z rotation (docs/model.md §1.5): φ_0,1 near ±π.
            Pose::new(rot_x(PI) * rot_z(0.7), Vector3::new(0.05, -0.02, 2.6)),
            // Tilted floor base.
            Pose::new(rot_xyz(&Vector3::new(0.2, -0.3, 1.1)), Vector3::new(0.3, 0.1, -0.2)),
        ]
    }

    #[test]
    fn points_vectors_and_rotations() {
        for base in bases() {
            let f = WorldToBase::new(&base);
            let p = Vector3::new(0.3, -0.7, 1.9);
            // r_W = R_W_0 r_0 + r_W_0.
            assert!((base.transform_point(&f.point(&p)) - p).norm() < 1e-14);
            let v = Vector3::new(-1.0, 0.5, 2.0);
            assert!((base.rot * f.vector(&v) - v).norm() < 1e-14);
            let r = rot_xyz(&Vector3::new(0.1, 0.2, 0.3));
            assert!((base.rot * f.rotation(&r) - r).norm() < 1e-14);
            assert!((f.base_pose().rot - base.rot).norm() < 1e-15 && f.base_pose().pos == base.pos);
        }
        assert_eq!(WorldToBase::identity().point(&Vector3::new(1.0, 2.0, 3.0)), Vector3::new(1.0, 2.0, 3.0));
    }

    #[test]
    fn pose_is_the_relative_transform() {
        for base in bases() {
            let f = WorldToBase::new(&base);
            let x_w = path(0.4).x;
            let x_0 = f.pose(&x_w, None).unwrap();
            let t_0_e = base.inverse().compose(&Pose::from_xyz_euler(&x_w));
            let got = Pose::from_xyz_euler(&x_0);
            assert!((got.rot - t_0_e.rot).norm() < 1e-14 && (got.pos - t_0_e.pos).norm() < 1e-14);
        }
        // Invalid base-frame pose: φ2 = 90°.
        let f = WorldToBase::identity();
        assert_eq!(f.pose(&[0.0, 0.0, 0.0, 0.0, PI / 2.0, 0.0], None), None);
        assert_eq!(f.pose(&[f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0], None), None);
    }

    #[test]
    fn continuity_reference_shifts_by_full_turns() {
        let f = WorldToBase::new(&bases()[1]);
        let x_w = [0.0, 0.0, 1.0, 0.0, 0.0, 0.3];
        let x0 = f.pose(&x_w, None).unwrap();
        assert!((x0[3].abs() - PI).abs() < 1e-9, "ceiling: φ1 near ±π, got {}", x0[3]);
        // A reference on the other side of ±π pulls φ1 over; the rotation is unchanged.
        let mut near = x0;
        near[3] = -x0[3].signum() * (PI - 0.01);
        near[5] = x0[5] + 4.0 * PI + 0.2;
        let x1 = f.pose(&x_w, Some(&near)).unwrap();
        assert!((x1[3] - near[3]).abs() < 0.02 && (x1[5] - near[5]).abs() < 0.3);
        assert!((x1[3] - x0[3]).abs() > 6.0 && ((x1[5] - x0[5]) - 4.0 * PI).abs() < 1e-12);
        let (r0, r1) = (Pose::from_xyz_euler(&x0).rot, Pose::from_xyz_euler(&x1).rot);
        assert!((r0 - r1).norm() < 1e-12);
        assert_eq!(x1[..3], x0[..3]);
        assert_eq!(x1[4], x0[4]);
    }

    #[test]
    fn euler_rates_invert_t() {
        let phi = Vector3::new(0.4, -1.2, 2.0);
        let w = Vector3::new(0.3, -0.8, 1.7);
        let phid = euler_rates(&phi, &w);
        assert!((euler_xyz_matrix(&phi) * phid - w).norm() < 1e-14);
    }

    /// Richardson-extrapolated central differences of the base-frame pose reproduce the
    /// transformed velocities and accelerations.
    #[test]
    fn motion_matches_finite_differences() {
        let h = 1e-3;
        for base in bases() {
            let f = WorldToBase::new(&base);
            for t in [0.0, 0.37, 1.4, 2.9] {
                let m = f.motion(&path(t), None).unwrap();
                let xs: [[f64; 6]; 5] =
                    [-2.0, -1.0, 0.0, 1.0, 2.0].map(|k| f.pose(&path(t + k * h).x, Some(&m.x)).unwrap());
                assert_eq!(xs[2], m.x);
                for j in 0..6 {
                    let d1 = |s: usize, hh: f64| (xs[2 + s][j] - xs[2 - s][j]) / (2.0 * hh);
                    let d2 = |s: usize, hh: f64| (xs[2 + s][j] - 2.0 * xs[2][j] + xs[2 - s][j]) / (hh * hh);
                    let fd1 = (4.0 * d1(1, h) - d1(2, 2.0 * h)) / 3.0;
                    let fd2 = (4.0 * d2(1, h) - d2(2, 2.0 * h)) / 3.0;
                    assert!((fd1 - m.xd[j]).abs() < 1e-8, "ẋ_{j} at t = {t}: fd {fd1} vs {}", m.xd[j]);
                    assert!((fd2 - m.xdd[j]).abs() < 1e-6, "ẍ_{j} at t = {t}: fd {fd2} vs {}", m.xdd[j]);
                }
            }
        }
    }

    #[test]
    fn identity_base_keeps_the_sample() {
        let f = WorldToBase::identity();
        let w = path(5.0);
        // φ3 of the path exceeds π here: the continuity reference keeps its branch.
        assert!(w.x[5] > PI);
        let m = f.motion(&w, Some(&w.x)).unwrap();
        for j in 0..6 {
            assert!((m.x[j] - w.x[j]).abs() < 1e-14);
            assert!((m.xd[j] - w.xd[j]).abs() < 1e-13);
            assert!((m.xdd[j] - w.xdd[j]).abs() < 1e-12);
        }
        let mut bad = w;
        bad.xdd[4] = f64::INFINITY;
        assert_eq!(f.motion(&bad, None), None);
    }
}
