//! Elementary rotations and intrinsic X-Y′-Z″ Euler angles (docs/model.md §1.1).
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

/// `R(φ) = Rx(φ1)·Ry(φ2)·Rz(φ3)` (docs/model.md §1.1).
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
/// `φ3 = atan2(−r12, r11)` (docs/model.md §1.1).
#[inline]
pub fn euler_xyz(r: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        (-r[(1, 2)]).atan2(r[(2, 2)]),
        r[(0, 2)].atan2(r[(1, 2)].hypot(r[(2, 2)])),
        (-r[(0, 1)]).atan2(r[(0, 0)]),
    )
}

/// `T(φ)` with `ω = T(φ)·φ̇` in the fixed frame (docs/model.md §1.1); `det T = cos φ2`.
#[inline]
pub fn euler_xyz_matrix(phi: &Vector3<f64>) -> Matrix3<f64> {
    let (s1, c1) = phi[0].sin_cos();
    let (s2, c2) = phi[1].sin_cos();
    Matrix3::new(1.0, 0.0, s2, 0.0, c1, -s1 * c2, 0.0, s1, c1 * c2)
}

/// `Ṫ(φ, φ̇)`, so that `α = T·φ̈ + Ṫ·φ̇` (docs/model.md §1.1).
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

/// Rotation vector (axis·angle, rad) of a rotation matrix, accurate near 0 (relative precision)
/// and near π (from the symmetric part).
pub fn rotation_vector(r: &Matrix3<f64>) -> Vector3<f64> {
    // v = 2 sin θ · axis, cos θ = (tr R − 1)/2.
    let v = Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]);
    let s = 0.5 * v.norm();
    let c = 0.5 * (r.trace() - 1.0);
    let theta = s.atan2(c);
    if c > -0.5 {
        // θ < 120°: θ/sin θ is well conditioned (→ 1 for θ → 0).
        if s > 0.0 { v * (0.5 * theta / s) } else { Vector3::zeros() }
    } else {
        // Near π: (R + Rᵀ)/2 − cos θ·I = (1 − cos θ)·a·aᵀ; take the column with the largest diagonal.
        let b = (r + r.transpose()) * 0.5 - Matrix3::identity() * c;
        let k = (0..3).fold(0, |k, i| if b[(i, i)] > b[(k, k)] { i } else { k });
        let col = b.column(k).into_owned();
        let n = col.norm();
        if n.is_nan() || n <= 0.0 {
            return Vector3::repeat(f64::NAN);
        }
        let mut axis = col / n;
        if axis.dot(&v) < 0.0 {
            axis = -axis;
        }
        axis * theta
    }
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

    #[test]
    fn rotation_vector_is_accurate_from_zero_to_pi() {
        let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
        for angle in
            [0.0, 1e-12, 3e-9, 1e-5, 0.7, 2.0, 3.0, std::f64::consts::PI - 1e-7, std::f64::consts::PI]
        {
            let r = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
            let v = rotation_vector(r.matrix());
            assert!((v - axis * angle).norm() <= 1e-15 + 1e-9 * angle, "angle {angle}: {v}");
        }
        // Near π the sign of the axis follows the skew part.
        let r = nalgebra::Rotation3::from_axis_angle(
            &nalgebra::Unit::new_normalize(-axis),
            std::f64::consts::PI - 1e-3,
        );
        assert!((rotation_vector(r.matrix()) + axis * (std::f64::consts::PI - 1e-3)).norm() < 1e-12);
    }
}
