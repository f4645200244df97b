//! Joint-space mass matrix of one leg by the composite rigid body algorithm (docs/model.md §3.2).

use nalgebra::{Matrix3, Matrix6, Vector3};

use super::inertia::BodyInertia;
use super::rnea::mdh_step;
use crate::math::Pose;
use crate::robot::LegDh;

/// `M_leg(q)` (6×6, symmetric, kg·m²) of one fixed-base leg, so that the inertial part of
/// the joint torques is `M_leg q̈` (docs/model.md §3.2).
///
/// Composite bodies `k..6` are accumulated in frame k; the wrench needed to accelerate the
/// composite about joint i (`ω̇ = e_z`, `a_O = 0`), `f = e_z × h_c`, `n = I_c e_z`, is carried
/// inward and projected on each joint axis j ≤ i. `bodies[k − 1]` is body k in frame k.
pub fn leg_mass_matrix(dh: &LegDh, bodies: &[BodyInertia; 6], q: &[f64; 6]) -> Matrix6<f64> {
    let mut rot = [Matrix3::identity(); 6];
    let mut pos = [Vector3::zeros(); 6];
    for j in 0..6 {
        (rot[j], pos[j]) = mdh_step(dh, j, q[j]);
    }
    leg_mass_matrix_with(&rot, &pos, bodies)
}

/// [`leg_mass_matrix`] from the MDH steps of the joint angles, `rot[k − 1] = R_{k−1,k}` and
/// `pos[k − 1] = O_k` in frame k − 1 (e.g. of [`super::rnea::LegKinematics`]).
pub fn leg_mass_matrix_with(
    rot: &[Matrix3<f64>; 6],
    pos: &[Vector3<f64>; 6],
    bodies: &[BodyInertia; 6],
) -> Matrix6<f64> {
    let mut composite = *bodies;
    for j in (0..5).rev() {
        let child = composite[j + 1].transformed(&Pose::new(rot[j + 1], pos[j + 1]));
        composite[j] += child;
    }
    let mut m = Matrix6::zeros();
    for i in 0..6 {
        let c = &composite[i];
        let mut f = Vector3::new(-c.h[1], c.h[0], 0.0);
        let mut n = c.i_o.column(2).into_owned();
        m[(i, i)] = n[2];
        for j in (0..i).rev() {
            let fc = rot[j + 1] * f;
            n = rot[j + 1] * n + pos[j + 1].cross(&fc);
            f = fc;
            m[(i, j)] = n[2];
            m[(j, i)] = n[2];
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use nalgebra::{Vector3, Vector6};

    use super::*;
    use crate::dynamics::rnea::tests::{random_bodies, random_motion, test_leg};
    use crate::dynamics::rnea::{LegState, leg_inverse_dynamics};
    use crate::math::SplitMix64;

    #[test]
    fn rnea_acceleration_part_equals_mass_matrix() {
        let dh = test_leg();
        let g = Vector3::new(0.3, 0.2, -9.81);
        for seed in 0..10 {
            let mut rng = SplitMix64::new(100 + seed);
            let bodies = random_bodies(&mut rng);
            let s = random_motion(&mut rng);
            let m = leg_mass_matrix(&dh, &bodies, &s.q);
            let full = leg_inverse_dynamics(&dh, &bodies, &s, &g);
            let bias = leg_inverse_dynamics(&dh, &bodies, &LegState { qdd: [0.0; 6], ..s }, &g);
            let mq = m * Vector6::from(s.qdd);
            assert!((full - bias - mq).norm() <= 1e-10 * mq.norm().max(1.0), "seed {seed}");
            assert!(m.cholesky().is_some(), "M_leg positive definite");
        }
    }
}
