//! Projection of the open-leg and platform subsystems onto the platform coordinates
//! (docs/model.md §3.1).
//!
//! Inputs per leg i are the platform Jacobian block `J_P,i` (6×6, `q̇_i = J_P,i ẋ_P`), the
//! free-leg joint torques `τ_leg,i` and mass matrix `M_leg,i`; the platform contributes
//! `τ_plf` and `M_plf` (§3.3). `R1 = [J_P; I₆]` is never formed.

use nalgebra::{Matrix3, Matrix6, SymmetricEigen, Vector3, Vector6};

use super::{DynamicsError, Factored6};
use crate::math::euler_xyz_matrix;

/// Smallest admissible `|cos φ2|` of an Euler-angle pose (docs/model.md §1.1).
const MIN_COS_PHI2: f64 = 1e-3;

/// `T(φ)⁻ᵀ` of the pose vector `x = [r; φ]`, the lower block of `H(φ)⁻ᵀ = blkdiag(I₃, T⁻ᵀ)`
/// (docs/model.md §1.1).
fn euler_rate_map_inv_t(x: &[f64; 6]) -> Result<Matrix3<f64>, DynamicsError> {
    let phi = Vector3::new(x[3], x[4], x[5]);
    let c2 = phi[1].cos();
    if c2.is_nan() || c2.abs() < MIN_COS_PHI2 {
        return Err(DynamicsError::EulerSingularity);
    }
    euler_xyz_matrix(&phi).transpose().try_inverse().ok_or(DynamicsError::EulerSingularity)
}

/// `H(φ)⁻ᵀ v` for a 6-vector dual to `ẋ = [v; φ̇]`.
fn apply_h_inv_t(x: &[f64; 6], v: &Vector6<f64>) -> Result<Vector6<f64>, DynamicsError> {
    let t_inv_t = euler_rate_map_inv_t(x)?;
    let m = t_inv_t * v.fixed_rows::<3>(3);
    Ok(Vector6::new(v[0], v[1], v[2], m[0], m[1], m[2]))
}

/// `J_qa_x,P` (6×6): row i is the joint-1 row of `J_P,i`, mapping `ẋ_P` to `q̇_a` (docs/model.md §2.5).
pub fn actuation_jacobian(j_p: &[Matrix6<f64>; 6]) -> Matrix6<f64> {
    Matrix6::from_fn(|i, c| j_p[i][(0, c)])
}

/// Generalized force in platform coordinates `τ_x = Σ_i J_P,iᵀ τ_leg,i + τ_plf`
/// (= `R1ᵀ τ_sub`; N and N·m per rad, dual to `ẋ_P`, docs/model.md §3.1).
pub fn generalized_platform_force(
    j_p: &[Matrix6<f64>; 6],
    tau_leg: &[Vector6<f64>; 6],
    tau_plf: &Vector6<f64>,
) -> Vector6<f64> {
    j_p.iter().zip(tau_leg).fold(*tau_plf, |acc, (j, t)| acc + j.tr_mul(t))
}

/// Platform wrench `F_x = H(φ_P)⁻ᵀ τ_x` (force N; moment about P, N·m; frame 0, docs/model.md §3.1)
/// at the platform pose vector `x_P = [r_0_P; φ_P]`.
pub fn platform_wrench(tau_x: &Vector6<f64>, x_p: &[f64; 6]) -> Result<Vector6<f64>, DynamicsError> {
    apply_h_inv_t(x_p, tau_x)
}

/// Actuator torques `τ_a = J_qa_x,P⁻ᵀ τ_x` (N·m, docs/model.md §3.1), by a partial-pivot LU solve
/// of `J_qa_x,Pᵀ τ_a = τ_x`; singular or non-finite input is an error.
pub fn actuator_torques(
    j_p: &[Matrix6<f64>; 6],
    tau_x: &Vector6<f64>,
) -> Result<Vector6<f64>, DynamicsError> {
    actuation_factor(j_p).solve(tau_x)
}

/// `J_qa_x,Pᵀ` ([`actuation_jacobian`]) factored once per sample: its
/// [`Factored6::solve`] of `τ_x` is [`actuator_torques`] for any inertial parameters.
pub fn actuation_factor(j_p: &[Matrix6<f64>; 6]) -> Factored6 {
    Factored6::new(&actuation_jacobian(j_p).transpose(), DynamicsError::SingularActuation)
}

/// Reduced mass matrix `R1ᵀ M_full R1 = Σ_i J_P,iᵀ M_leg,i J_P,i + M_plf` (symmetric, docs/model.md §3.1).
pub fn reduced_mass_matrix(
    j_p: &[Matrix6<f64>; 6],
    m_leg: &[Matrix6<f64>; 6],
    m_plf: &Matrix6<f64>,
) -> Matrix6<f64> {
    j_p.iter().zip(m_leg).fold(*m_plf, |acc, (j, m)| acc + j.tr_mul(&(m * j)))
}

/// Cartesian mass matrix `M_x = H(φ_P)⁻ᵀ R1ᵀ M_full R1` at the platform pose vector `x_P`
/// (docs/model.md §3.1). It maps `[a_P; φ̈_P]` to Cartesian wrench components and is not symmetric.
pub fn cartesian_mass_matrix(
    j_p: &[Matrix6<f64>; 6],
    m_leg: &[Matrix6<f64>; 6],
    m_plf: &Matrix6<f64>,
    x_p: &[f64; 6],
) -> Result<Matrix6<f64>, DynamicsError> {
    let t_inv_t = euler_rate_map_inv_t(x_p)?;
    let mut m = reduced_mass_matrix(j_p, m_leg, m_plf);
    let lower = t_inv_t * m.fixed_view::<3, 6>(3, 0);
    m.fixed_view_mut::<3, 6>(3, 0).copy_from(&lower);
    Ok(m)
}

/// Effective mass `λ_max(sym(M_x[1:3, 1:3]))` (kg, f4 of docs/model.md §5.3): the largest eigenvalue
/// of the symmetrized translational block. NaN if the block is not finite.
pub fn effective_mass(m_x: &Matrix6<f64>) -> f64 {
    let a = m_x.fixed_view::<3, 3>(0, 0);
    let sym: Matrix3<f64> = (a + a.transpose()) * 0.5;
    if !sym.iter().all(|v| v.is_finite()) {
        return f64::NAN;
    }
    SymmetricEigen::try_new(sym, f64::EPSILON, 200)
        .map_or(f64::NAN, |e| e.eigenvalues.iter().copied().fold(f64::NEG_INFINITY, f64::max))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::BodyInertia;
    use crate::dynamics::platform::platform_mass_matrix;
    use crate::math::SplitMix64;

    struct Synthetic {
        j_p: [Matrix6<f64>; 6],
        tau_leg: [Vector6<f64>; 6],
        m_leg: [Matrix6<f64>; 6],
        tau_plf: Vector6<f64>,
        m_plf: Matrix6<f64>,
        x_p: [f64; 6],
    }

    fn synthetic(seed: u64) -> Synthetic {
        let mut rng = SplitMix64::new(seed);
        let mut mat = || Matrix6::from_fn(|_, _| rng.uniform(-1.0, 1.0));
        let j_p = std::array::from_fn(|_| mat());
        let m_leg = std::array::from_fn(|_| {
            let a = mat();
            a.tr_mul(&a) * 0.05 + Matrix6::identity() * 0.01
        });
        let mut rng = SplitMix64::new(seed ^ 0xABCD);
        let tau_leg = std::array::from_fn(|_| Vector6::from_fn(|_, _| rng.uniform(-5.0, 5.0)));
        let tau_plf = Vector6::from_fn(|_, _| rng.uniform(-30.0, 30.0));
        let x_p = [0.1, 0.05, 0.45, 0.17, -0.17, 0.09];
        let body = BodyInertia::from_central(
            3.2,
            &Vector3::new(0.01, -0.02, 0.08),
            &Matrix3::from_diagonal(&Vector3::new(0.004, 0.005, 0.006)),
        );
        Synthetic { j_p, tau_leg, m_leg, tau_plf, m_plf: platform_mass_matrix(&body, &x_p), x_p }
    }

    /// Largest eigenvalue of a symmetric 3×3 matrix from its characteristic polynomial.
    fn lambda_max_closed_form(a: &Matrix3<f64>) -> f64 {
        let p1 = a[(0, 1)].powi(2) + a[(0, 2)].powi(2) + a[(1, 2)].powi(2);
        let q = a.trace() / 3.0;
        let p2 = (0..3).map(|i| (a[(i, i)] - q).powi(2)).sum::<f64>() + 2.0 * p1;
        let p = (p2 / 6.0).sqrt();
        let b = (a - Matrix3::identity() * q) / p;
        let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
        q + 2.0 * p * (r.acos() / 3.0).cos()
    }

    #[test]
    fn effective_mass_is_largest_eigenvalue() {
        for seed in 0..5 {
            let s = synthetic(seed);
            let m_x = cartesian_mass_matrix(&s.j_p, &s.m_leg, &s.m_plf, &s.x_p).unwrap();
            let a = m_x.fixed_view::<3, 3>(0, 0);
            let sym: Matrix3<f64> = (a + a.transpose()) * 0.5;
            let expected = lambda_max_closed_form(&sym);
            let m_eff = effective_mass(&m_x);
            assert!((m_eff - expected).abs() < 1e-12 * expected, "{m_eff} vs {expected}");
            // The translational block is not changed by H⁻ᵀ; the rotational rows are.
            let reduced = reduced_mass_matrix(&s.j_p, &s.m_leg, &s.m_plf);
            assert_eq!(reduced.fixed_view::<3, 6>(0, 0), m_x.fixed_view::<3, 6>(0, 0));
            let t_t = euler_xyz_matrix(&Vector3::new(s.x_p[3], s.x_p[4], s.x_p[5])).transpose();
            assert!((t_t * m_x.fixed_view::<3, 6>(3, 0) - reduced.fixed_view::<3, 6>(3, 0)).norm() < 1e-12);
        }
        let mut bad = Matrix6::identity();
        bad[(1, 1)] = f64::NAN;
        assert!(effective_mass(&bad).is_nan());
    }

    #[test]
    fn wrench_and_actuator_torques_agree() {
        let s = synthetic(42);
        let tau_x = generalized_platform_force(&s.j_p, &s.tau_leg, &s.tau_plf);
        let manual = s.j_p.iter().zip(&s.tau_leg).map(|(j, t)| j.transpose() * t).sum::<Vector6<f64>>();
        assert!((tau_x - manual - s.tau_plf).norm() < 1e-12);
        let f_x = platform_wrench(&tau_x, &s.x_p).unwrap();
        let tau_a = actuator_torques(&s.j_p, &tau_x).unwrap();
        // τ_a = (J_qa_x,P H⁻¹)⁻ᵀ F_x, with H = blkdiag(I, T).
        let mut h = Matrix6::identity();
        h.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&euler_xyz_matrix(&Vector3::new(s.x_p[3], s.x_p[4], s.x_p[5])));
        let j = actuation_jacobian(&s.j_p) * h.try_inverse().unwrap();
        let via_wrench = j.transpose().try_inverse().unwrap() * f_x;
        assert!((tau_a - via_wrench).norm() < 1e-9 * tau_a.norm());
        // Virtual power: τ_aᵀ q̇_a = τ_xᵀ ẋ for q̇_a = J_qa_x,P ẋ.
        let xd = Vector6::new(0.1, -0.05, 0.2, 0.3, -0.2, 0.1);
        let qd_a = actuation_jacobian(&s.j_p) * xd;
        assert!((tau_a.dot(&qd_a) - tau_x.dot(&xd)).abs() < 1e-9 * tau_x.norm());
    }

    #[test]
    fn singular_inputs_are_errors() {
        let s = synthetic(1);
        let tau_x = Vector6::repeat(1.0);
        let gimbal = [0.0, 0.0, 0.3, 0.2, std::f64::consts::FRAC_PI_2, 0.1];
        assert_eq!(platform_wrench(&tau_x, &gimbal), Err(DynamicsError::EulerSingularity));
        assert_eq!(
            cartesian_mass_matrix(&s.j_p, &s.m_leg, &s.m_plf, &gimbal),
            Err(DynamicsError::EulerSingularity)
        );
        assert!(platform_wrench(&tau_x, &[0.0, 0.0, 0.0, 0.0, f64::NAN, 0.0]).is_err());
        let mut j_p = s.j_p;
        j_p[3] = j_p[2];
        assert_eq!(actuator_torques(&j_p, &tau_x), Err(DynamicsError::SingularActuation));
        let mut j_p = s.j_p;
        j_p[0][(0, 0)] = f64::NAN;
        assert_eq!(actuator_torques(&j_p, &tau_x), Err(DynamicsError::NonFinite));
    }
}
