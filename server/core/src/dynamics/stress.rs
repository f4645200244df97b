//! Internal forces of a leg in the closed robot and the material stress of its link
//! tubes (docs/model.md §3.5).
//!
//! Per leg and sample: the coupling wrench of the platform on the leg end follows from
//! the free-leg torques and the actuator torque, a Newton–Euler pass with that load
//! gives the cut wrenches at every joint, and each segment is rated at both ends by
//! `σ = ‖f‖/A + ‖n‖/W`.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

use super::inertia::{BodyInertia, TubeSection};
use super::rnea::{LegKinematics, LegState, Wrench, leg_kinematics, leg_rnea_with};
use super::{DynamicsError, Factored6};
use crate::robot::LegDh;

/// Relative tolerance of the cut-wrench consistency test (docs/model.md §3.5).
pub const CUT_CONSISTENCY_TOL: f64 = 1e-9;

/// Coupling wrench of the platform on the leg end, `w_i = Φ_q,i⁻ᵀ(τ_leg,i − e₁ τ_a,i)`
/// (force N; moment about `O_6`, N·m; frame 0, docs/model.md §3.5). `phi_q` is the leg's 6×6
/// `Φ_q,i` in frame 0 (§2.1), `tau_leg` its free-leg torques, `tau_a` its actuator torque.
pub fn coupling_wrench(
    phi_q: &Matrix6<f64>,
    tau_leg: &Vector6<f64>,
    tau_a: f64,
) -> Result<Wrench, DynamicsError> {
    coupling_wrench_factored(&coupling_factor(phi_q), tau_leg, tau_a)
}

/// `Φ_q,iᵀ` factored for [`coupling_wrench_factored`], once per leg and sample for any inertial
/// parameters.
pub fn coupling_factor(phi_q: &Matrix6<f64>) -> Factored6 {
    Factored6::new(&phi_q.transpose(), DynamicsError::SingularLeg)
}

/// [`coupling_wrench`] with `Φ_q,iᵀ` factored ([`coupling_factor`]).
pub fn coupling_wrench_factored(
    phi_q_t: &Factored6,
    tau_leg: &Vector6<f64>,
    tau_a: f64,
) -> Result<Wrench, DynamicsError> {
    let mut rhs = *tau_leg;
    rhs[0] -= tau_a;
    phi_q_t.solve(&rhs).map(|w| Wrench::from_vector(&w))
}

/// Cut wrenches of a leg loaded by the coupling wrench `w` (frame 0, from [`coupling_wrench`]):
/// a Newton–Euler pass with child wrench `−w` on body 6, rotated into the leg base frame by
/// `rot_0_a = R_0_Ai` (docs/model.md §3.5). `cuts[k − 1] = (f_k, n_k)` of body k − 1 on body k at
/// `O_k` in frame k. Returns the joint torques, `≈ [τ_a, 0, …, 0]` for consistent inputs.
pub fn leg_cut_wrenches(
    dh: &LegDh,
    bodies: &[BodyInertia; 6],
    state: &LegState,
    gravity: &Vector3<f64>,
    rot_0_a: &Matrix3<f64>,
    w: &Wrench,
    cuts: &mut [Wrench; 6],
) -> Vector6<f64> {
    leg_cut_wrenches_with(&leg_kinematics(dh, state, gravity), bodies, rot_0_a, w, cuts)
}

/// [`leg_cut_wrenches`] over the leg's outward Newton–Euler pass `kin` (shared with the free-leg
/// torques and the mass matrix).
pub fn leg_cut_wrenches_with(
    kin: &LegKinematics,
    bodies: &[BodyInertia; 6],
    rot_0_a: &Matrix3<f64>,
    w: &Wrench,
    cuts: &mut [Wrench; 6],
) -> Vector6<f64> {
    let tip = -w.rotated(&rot_0_a.transpose());
    leg_rnea_with(kin, bodies, &tip, cuts)
}

/// Relative residual of the cut-wrench consistency test (docs/model.md §3.5):
/// `max(|n_1·z_1 − τ_a|, max_{j≥2} |n_j·z_j|) / max(|τ_a|, max_k ‖n_k‖)`; 0 for an unloaded leg,
/// NaN propagates.
pub fn cut_consistency_residual(cuts: &[Wrench; 6], tau_a: f64) -> f64 {
    let scale = cuts.iter().map(|c| c.moment.norm()).fold(tau_a.abs(), f64::max);
    let err = cuts[1..].iter().map(|c| c.moment[2].abs()).fold((cuts[0].moment[2] - tau_a).abs(), f64::max);
    if err == 0.0 { 0.0 } else { err / scale }
}

/// Whether the cut wrenches match the actuation: `n_j·z_j = 0` (j ≥ 2) and `n_1·z_1 = τ_a`
/// within [`CUT_CONSISTENCY_TOL`] (docs/model.md §3.5). False for NaN.
pub fn cuts_consistent(cuts: &[Wrench; 6], tau_a: f64) -> bool {
    cut_consistency_residual(cuts, tau_a) <= CUT_CONSISTENCY_TOL
}

/// Largest equivalent stress `σ = ‖f‖/A + ‖n‖/W` (Pa) over the segment bodies k of one leg,
/// each evaluated at both ends `(f_k, n_k)` and `(f_{k+1}, n_{k+1})` (docs/model.md §3.5); 0 if the leg
/// has no segment, NaN propagates.
pub fn leg_max_stress(dh: &LegDh, cuts: &[Wrench; 6], section: &TubeSection) -> f64 {
    let (inv_a, inv_w) = (1.0 / section.area(), 1.0 / section.section_modulus());
    let sigma = |c: &Wrench| c.force.norm() * inv_a + c.moment.norm() * inv_w;
    let mut max = 0.0_f64;
    for k in dh.segment_bodies() {
        let s = sigma(&cuts[k - 1]).max(sigma(&cuts[k]));
        if s.is_nan() {
            return f64::NAN;
        }
        max = max.max(s);
    }
    max
}

/// Material-stress ratio of one leg, `max σ / R_e` (docs/model.md §3.5); `f_ms` is its maximum over
/// legs and samples.
pub fn leg_stress_ratio(dh: &LegDh, cuts: &[Wrench; 6], section: &TubeSection, yield_strength: f64) -> f64 {
    leg_max_stress(dh, cuts, section) / yield_strength
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::inertia::{InertialModel, leg_inertia};
    use crate::dynamics::rnea::tests::{random_bodies, random_motion, test_leg};
    use crate::dynamics::rnea::{leg_inverse_dynamics, leg_rnea};
    use crate::kinematics::{LegFrames, leg_fk, leg_jacobian};
    use crate::math::{SplitMix64, rot_xyz};
    use crate::robot::LegChain;

    /// `Φ_q,i = blkdiag(R_0_Ai, R_0_Ai)·J` (docs/model.md §2.1).
    fn phi_q(dh: &LegDh, q: &[f64; 6], rot_0_a: &Matrix3<f64>) -> Matrix6<f64> {
        let mut fr = LegFrames::default();
        leg_fk(dh, q, &mut fr);
        let mut r = Matrix6::zeros();
        r.fixed_view_mut::<3, 3>(0, 0).copy_from(rot_0_a);
        r.fixed_view_mut::<3, 3>(3, 3).copy_from(rot_0_a);
        r * leg_jacobian(&fr)
    }

    #[test]
    fn closed_leg_cuts_are_consistent() {
        let dh = test_leg();
        for seed in 0..5 {
            let mut rng = SplitMix64::new(200 + seed);
            let bodies = random_bodies(&mut rng);
            let motion = random_motion(&mut rng);
            let rot_0_a = rot_xyz(&Vector3::new(0.3, -1.1, 2.0));
            let gravity = rot_0_a.transpose() * Vector3::new(0.0, 0.0, -9.81);
            let tau_leg = leg_inverse_dynamics(&dh, &bodies, &motion, &gravity);
            let tau_a = rng.uniform(-10.0, 10.0);
            let w = coupling_wrench(&phi_q(&dh, &motion.q, &rot_0_a), &tau_leg, tau_a).unwrap();
            let mut cuts = [Wrench::ZERO; 6];
            let tau = leg_cut_wrenches(&dh, &bodies, &motion, &gravity, &rot_0_a, &w, &mut cuts);
            assert!(cuts_consistent(&cuts, tau_a), "residual {}", cut_consistency_residual(&cuts, tau_a));
            assert!((tau - Vector6::new(tau_a, 0.0, 0.0, 0.0, 0.0, 0.0)).norm() < 1e-9 * tau_leg.norm());
            assert!(!cuts_consistent(&cuts, tau_a + 1e-3 * tau_a.abs().max(1.0)));
        }
        let mut nan = [Wrench::ZERO; 6];
        nan[2].moment[2] = f64::NAN;
        assert!(!cuts_consistent(&nan, 1.0));
        assert!(cuts_consistent(&[Wrench::ZERO; 6], 0.0));
    }

    #[test]
    fn cantilever_crank_stress() {
        // One horizontal segment of length L on a vertical joint-1 axis, at rest under gravity:
        // the base cut carries f = mg and the bending moment mgL/2; the free end carries nothing.
        let len = 0.3;
        let dh = LegChain::Rus.mdh(&[len, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let model = InertialModel::default();
        let bodies = leg_inertia(&dh, &model.tube());
        let g = Vector3::new(0.0, 0.0, -9.81);
        let mut cuts = [Wrench::ZERO; 6];
        let motion = LegState::at_rest(&[0.4, 0.2, -0.3, 0.1, 0.5, -0.2]);
        leg_rnea(&dh, &bodies, &motion, &g, &Wrench::ZERO, &mut cuts);
        let m = bodies[0].mass;
        let s = &model.section;
        let expected = m * 9.81 / s.area() + m * 9.81 * len / 2.0 / s.section_modulus();
        let sigma = leg_max_stress(&dh, &cuts, s);
        assert!((sigma - expected).abs() < 1e-12 * expected, "{sigma} vs {expected}");
        assert!(cuts[1].force.norm() < 1e-15 && cuts[1].moment.norm() < 1e-15);
        let ratio = leg_stress_ratio(&dh, &cuts, s, model.yield_strength);
        assert!((ratio - expected / 300e6).abs() < 1e-12 * ratio);
        assert!(cuts_consistent(&cuts, 0.0));
    }

    #[test]
    fn singular_leg_jacobian_is_an_error() {
        assert_eq!(
            coupling_wrench(&Matrix6::zeros(), &Vector6::repeat(1.0), 0.0),
            Err(DynamicsError::SingularLeg)
        );
    }
}
