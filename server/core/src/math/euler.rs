//! Elementary rotations and intrinsic X-Y′-Z″ Euler angles (SPEC.md §1.1).
//!
//! All angles in rad. `R(φ) = Rx(φ1)·Ry(φ2)·Rz(φ3)`; the angular velocity in the
//! fixed frame is `ω = T(φ)·φ̇`.

use nalgebra::{Matrix3, Vector3};

/// Rotation about x by `a` (rad).
#[inline]
pub fn rot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Rotation about y by `a` (rad).
#[inline]
pub fn rot_y(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Rotation about z by `a` (rad).
#[inline]
pub fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// `R(φ) = Rx(φ1)·Ry(φ2)·Rz(φ3)` (SPEC.md §1.1).
#[inline]
pub fn rot_xyz(phi: &Vector3<f64>) -> Matrix3<f64> {
    let (s1, c1) = phi[0].sin_cos();
    let (s2, c2) = phi[1].sin_cos();
    let (s3, c3) = phi[2].sin_cos();
    Matrix3::new(
        c2 * c3,
        -c2 * s3,
        s2,
        c1 * s3 + s1 * s2 * c3,
        c1 * c3 - s1 * s2 * s3,
        -s1 * c2,
        s1 * s3 - c1 * s2 * c3,
        s1 * c3 + c1 * s2 * s3,
        c1 * c2,
    )
}

/// Inverse of [`rot_xyz`]: `φ1 = atan2(−r23, r33)`, `φ2 = atan2(r13, √(r23² + r33²))`,
/// `φ3 = atan2(−r12, r11)` (SPEC.md §1.1).
#[inline]
pub fn euler_xyz(r: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        (-r[(1, 2)]).atan2(r[(2, 2)]),
        r[(0, 2)].atan2(r[(1, 2)].hypot(r[(2, 2)])),
        (-r[(0, 1)]).atan2(r[(0, 0)]),
    )
}

/// `T(φ)` with `ω = T(φ)·φ̇` in the fixed frame (SPEC.md §1.1); `det T = cos φ2`.
#[inline]
pub fn euler_xyz_matrix(phi: &Vector3<f64>) -> Matrix3<f64> {
    let (s1, c1) = phi[0].sin_cos();
    let (s2, c2) = phi[1].sin_cos();
    Matrix3::new(1.0, 0.0, s2, 0.0, c1, -s1 * c2, 0.0, s1, c1 * c2)
}

/// `Ṫ(φ, φ̇)`, so that `α = T·φ̈ + Ṫ·φ̇` (SPEC.md §1.1).
#[inline]
pub fn euler_xyz_dot_matrix(phi: &Vector3<f64>, phid: &Vector3<f64>) -> Matrix3<f64> {
    let (s1, c1) = phi[0].sin_cos();
    let (s2, c2) = phi[1].sin_cos();
    let (p1, p2) = (phid[0], phid[1]);
    Matrix3::new(
        0.0,
        0.0,
        c2 * p2,
        0.0,
        -s1 * p1,
        -c1 * c2 * p1 + s1 * s2 * p2,
        0.0,
        c1 * p1,
        -s1 * c2 * p1 - c1 * s2 * p2,
    )
}

/// Skew matrix `[v]×` with `[v]× w = v × w`.
#[inline]
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v[2], v[1], v[2], 0.0, -v[0], -v[1], v[0], 0.0)
}

/// Rotation vector (axis·angle, rad) of a rotation matrix; robust near 0 and π.
pub fn rotation_vector(r: &Matrix3<f64>) -> Vector3<f64> {
    nalgebra::Rotation3::from_matrix_unchecked(*r).scaled_axis()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_roundtrip_and_product() {
        let phi = Vector3::new(0.3, -0.7, 1.9);
        let r = rot_xyz(&phi);
        assert!((r - rot_x(phi[0]) * rot_y(phi[1]) * rot_z(phi[2])).norm() < 1e-15);
        assert!((euler_xyz(&r) - phi).norm() < 1e-14);
    }

    #[test]
    fn t_matrix_maps_rates_to_angular_velocity() {
        let phi = Vector3::new(0.4, 0.2, -1.1);
        let phid = Vector3::new(0.3, -0.5, 0.8);
        let h = 1e-6;
        let rd = (rot_xyz(&(phi + phid * h)) - rot_xyz(&(phi - phid * h))) / (2.0 * h);
        let w_skew = rd * rot_xyz(&phi).transpose();
        let w = Vector3::new(w_skew[(2, 1)], w_skew[(0, 2)], w_skew[(1, 0)]);
        assert!((w - euler_xyz_matrix(&phi) * phid).norm() < 1e-9);
        let td = (euler_xyz_matrix(&(phi + phid * h)) - euler_xyz_matrix(&(phi - phid * h))) / (2.0 * h);
        assert!((td - euler_xyz_dot_matrix(&phi, &phid)).norm() < 1e-9);
    }
}
