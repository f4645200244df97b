//! Dynamics of the free platform in Euler coordinates `x_P = [r_0_P; φ_P]` (docs/model.md §3.3).
//!
//! The platform body (with payload) is given about P in the platform frame; all results
//! are generalized forces dual to `ẋ_P = [v_P; φ̇_P]`, in frame 0.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

use super::inertia::BodyInertia;
use crate::math::{euler_xyz_dot_matrix, euler_xyz_matrix, rot_xyz, skew};

/// Generalized platform force `τ_plf = [F; TᵀM]` (N; N·m per rad) for the platform pose
/// vector `x_P = [r_0_P; φ_P]`, `ẋ_P`, `ẍ_P` (m, rad; Euler rates) under gravity `g_0`
/// (base frame, m/s², docs/model.md §3.3):
/// `F = m(a − g_0) + ω̇ × h + ω × (ω × h)`, `M = I_O ω̇ + ω × (I_O ω) + h × (a − g_0)`, with
/// `h = R(m r_S)`, `I_O = R I_P Rᵀ` about P, `ω = Tφ̇`, `ω̇ = Tφ̈ + Ṫφ̇`, `a = r̈_0_P`.
pub fn platform_inverse_dynamics(
    body: &BodyInertia,
    x: &[f64; 6],
    xd: &[f64; 6],
    xdd: &[f64; 6],
    gravity: &Vector3<f64>,
) -> Vector6<f64> {
    let phi = Vector3::new(x[3], x[4], x[5]);
    let r = rot_xyz(&phi);
    let t = euler_xyz_matrix(&phi);
    let phid = Vector3::new(xd[3], xd[4], xd[5]);
    let phidd = Vector3::new(xdd[3], xdd[4], xdd[5]);
    let w = t * phid;
    let wd = t * phidd + euler_xyz_dot_matrix(&phi, &phid) * phid;
    let a = Vector3::new(xdd[0], xdd[1], xdd[2]) - gravity;
    let h = r * body.h;
    let io = r * body.i_o * r.transpose();
    let f = a * body.mass + wd.cross(&h) + w.cross(&w.cross(&h));
    let m = t.transpose() * (io * wd + w.cross(&(io * w)) + h.cross(&a));
    Vector6::new(f[0], f[1], f[2], m[0], m[1], m[2])
}

/// Platform mass matrix in Euler coordinates at the pose vector `x_P` (docs/model.md §3.3),
/// `M_plf = [[mI₃, −[h]×T], [Tᵀ[h]×, TᵀI_O T]]`, so `τ_plf(ẍ) − τ_plf(0) = M_plf ẍ`.
pub fn platform_mass_matrix(body: &BodyInertia, x: &[f64; 6]) -> Matrix6<f64> {
    let phi = Vector3::new(x[3], x[4], x[5]);
    let r = rot_xyz(&phi);
    let t = euler_xyz_matrix(&phi);
    let hx = skew(&(r * body.h));
    let io = r * body.i_o * r.transpose();
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(Matrix3::identity() * body.mass));
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-hx * t));
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(&(t.transpose() * hx));
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&(t.transpose() * io * t));
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::SplitMix64;

    fn test_body() -> BodyInertia {
        let i_c = Matrix3::new(0.02, 0.003, -0.001, 0.003, 0.025, 0.002, -0.001, 0.002, 0.03);
        BodyInertia::from_central(3.2, &Vector3::new(0.01, -0.02, 0.08), &i_c)
    }

    /// Smooth path `x(t) = x0 + A sin(ωt + φ)` and its derivatives.
    struct Path {
        x0: [f64; 6],
        amp: [f64; 6],
        om: [f64; 6],
        ph: [f64; 6],
    }

    impl Path {
        fn at(&self, t: f64) -> ([f64; 6], [f64; 6], [f64; 6]) {
            let arg = |j: usize| self.om[j] * t + self.ph[j];
            (
                std::array::from_fn(|j| self.x0[j] + self.amp[j] * arg(j).sin()),
                std::array::from_fn(|j| self.amp[j] * self.om[j] * arg(j).cos()),
                std::array::from_fn(|j| -self.amp[j] * self.om[j] * self.om[j] * arg(j).sin()),
            )
        }
    }

    /// Kinetic plus potential energy from the CoM velocity and the central inertia.
    fn energy(body: &BodyInertia, x: &[f64; 6], xd: &[f64; 6], g: &Vector3<f64>) -> f64 {
        let (x, xd) = (Vector6::from(*x), Vector6::from(*xd));
        let phi = x.fixed_rows::<3>(3).into_owned();
        let r = rot_xyz(&phi);
        let w = euler_xyz_matrix(&phi) * xd.fixed_rows::<3>(3);
        let rs = r * body.com().unwrap();
        let vc = xd.fixed_rows::<3>(0) + w.cross(&rs);
        let ic = r * body.central_inertia().unwrap() * r.transpose();
        let c = x.fixed_rows::<3>(0) + rs;
        0.5 * body.mass * vc.norm_squared() + 0.5 * w.dot(&(ic * w)) - body.mass * g.dot(&c)
    }

    #[test]
    fn power_balance_along_euler_path() {
        let body = test_body();
        let g = Vector3::new(0.5, -0.3, -9.81);
        let mut rng = SplitMix64::new(3);
        let path = Path {
            x0: std::array::from_fn(|_| rng.uniform(-0.5, 0.5)),
            amp: std::array::from_fn(|_| rng.uniform(0.1, 0.6)),
            om: std::array::from_fn(|_| rng.uniform(0.5, 3.0)),
            ph: std::array::from_fn(|_| rng.uniform(0.0, 6.0)),
        };
        let h = 1e-5;
        for step in 0..8 {
            let t = 0.41 * step as f64;
            let (x, xd, xdd) = path.at(t);
            let tau = platform_inverse_dynamics(&body, &x, &xd, &xdd, &g);
            let xd = Vector6::from(xd);
            let power = tau.dot(&xd);
            let scale = tau.component_mul(&xd).abs().sum();
            let ((xp, xdp, _), (xm, xdm, _)) = (path.at(t + h), path.at(t - h));
            let de = (energy(&body, &xp, &xdp, &g) - energy(&body, &xm, &xdm, &g)) / (2.0 * h);
            assert!((power - de).abs() <= 1e-5 * scale, "t={t}: {power} vs {de}");
        }
    }

    #[test]
    fn mass_matrix_is_acceleration_part() {
        let body = test_body();
        let g = Vector3::new(0.0, 0.0, -9.81);
        let x = [0.1, 0.2, 0.4, 0.4, -0.7, 1.3];
        let xd = [0.1, -0.05, 0.2, 0.3, -0.2, 0.1];
        let xdd = [1.0, 0.5, -2.0, 2.0, 1.0, -1.5];
        let full = platform_inverse_dynamics(&body, &x, &xd, &xdd, &g);
        let bias = platform_inverse_dynamics(&body, &x, &xd, &[0.0; 6], &g);
        let m = platform_mass_matrix(&body, &x);
        assert!((full - bias - m * Vector6::from(xdd)).norm() < 1e-13 * full.norm());
        assert!((m - m.transpose()).norm() < 1e-14, "M_plf symmetric");
    }
}
