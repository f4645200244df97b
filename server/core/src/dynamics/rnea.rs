//! Fixed-base recursive Newton–Euler inverse dynamics of one leg (docs/model.md §3.2).
//!
//! The recursion runs in the MDH body frames: velocities, accelerations and the
//! body wrenches of body k are expressed in frame k, so each joint torque is the
//! z component of the cut moment, `τ_k = n_k·e_z`. Gravity enters as the base
//! acceleration `−g_i`. No allocation: all intermediate values live on the stack.

use std::ops::{Add, Mul, Neg, Sub};

use nalgebra::{Matrix3, Vector3, Vector6};

use super::inertia::BodyInertia;
use crate::robot::LegDh;

/// A wrench: force (N) and moment (N·m) about a point stated by its user.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Wrench {
    /// Force (N).
    pub force: Vector3<f64>,
    /// Moment about the reference point (N·m).
    pub moment: Vector3<f64>,
}

impl Wrench {
    /// The zero wrench.
    pub const ZERO: Wrench =
        Wrench { force: Vector3::new(0.0, 0.0, 0.0), moment: Vector3::new(0.0, 0.0, 0.0) };

    /// From force and moment.
    #[inline]
    pub const fn new(force: Vector3<f64>, moment: Vector3<f64>) -> Self {
        Wrench { force, moment }
    }

    /// From the stacked vector `[f; n]`.
    #[inline]
    pub fn from_vector(w: &Vector6<f64>) -> Self {
        Wrench { force: w.fixed_rows::<3>(0).into_owned(), moment: w.fixed_rows::<3>(3).into_owned() }
    }

    /// The stacked vector `[f; n]`.
    #[inline]
    pub fn to_vector(&self) -> Vector6<f64> {
        let (f, n) = (&self.force, &self.moment);
        Vector6::new(f[0], f[1], f[2], n[0], n[1], n[2])
    }

    /// The same wrench with force and moment expressed through the rotation `rot`
    /// (`rot·f`, `rot·n`; the reference point is unchanged).
    #[inline]
    pub fn rotated(&self, rot: &Matrix3<f64>) -> Self {
        Wrench { force: rot * self.force, moment: rot * self.moment }
    }
}

impl Add for Wrench {
    type Output = Wrench;

    fn add(self, o: Wrench) -> Wrench {
        Wrench { force: self.force + o.force, moment: self.moment + o.moment }
    }
}

impl Sub for Wrench {
    type Output = Wrench;

    fn sub(self, o: Wrench) -> Wrench {
        Wrench { force: self.force - o.force, moment: self.moment - o.moment }
    }
}

impl Neg for Wrench {
    type Output = Wrench;

    fn neg(self) -> Wrench {
        Wrench { force: -self.force, moment: -self.moment }
    }
}

impl Mul<f64> for Wrench {
    type Output = Wrench;

    fn mul(self, s: f64) -> Wrench {
        Wrench { force: self.force * s, moment: self.moment * s }
    }
}

/// Joint positions, velocities and accelerations of one leg (rad, rad/s, rad/s²), joints 1..6
/// (e.g. `q_i` from the IK and `q̇_i = J_P,i ẋ_P`, `q̈_i = J_P,i ẍ_P + J̇_P,i ẋ_P`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LegState {
    /// `q` (rad).
    pub q: [f64; 6],
    /// `q̇` (rad/s).
    pub qd: [f64; 6],
    /// `q̈` (rad/s²).
    pub qdd: [f64; 6],
}

impl LegState {
    /// The leg at rest at `q` (`q̇ = q̈ = 0`, static values).
    pub fn at_rest(q: &[f64; 6]) -> Self {
        LegState { q: *q, qd: [0.0; 6], qdd: [0.0; 6] }
    }
}

/// MDH step of joint j = 1..6 (index `j − 1`): `R_{j−1,j} = Rx(α_j)Rz(q_j)` and the origin
/// `O_j` in frame j − 1, `[a_j, −d_j sin α_j, d_j cos α_j]` (m, docs/model.md §1.2).
#[inline]
pub(crate) fn mdh_step(dh: &LegDh, index: usize, q: f64) -> (Matrix3<f64>, Vector3<f64>) {
    let (sa, ca) = dh.alpha[index].sin_cos();
    let (sq, cq) = q.sin_cos();
    let rot = Matrix3::new(cq, -sq, 0.0, ca * sq, ca * cq, -sa, sa * sq, sa * cq, ca);
    let d = dh.d[index];
    (rot, Vector3::new(dh.a[index], -d * sa, d * ca))
}

/// Joint torques of one free leg (docs/model.md §3.2): no load at the leg end.
///
/// `bodies[k − 1]` is body k in frame k; `gravity` is `g_i` in the leg base frame (m/s²).
#[inline]
pub fn leg_inverse_dynamics(
    dh: &LegDh,
    bodies: &[BodyInertia; 6],
    state: &LegState,
    gravity: &Vector3<f64>,
) -> Vector6<f64> {
    let mut cuts = [Wrench::ZERO; 6];
    leg_rnea(dh, bodies, state, gravity, &Wrench::ZERO, &mut cuts)
}

/// Recursive Newton–Euler of one leg with a load at its end (docs/model.md §3.2, §3.5):
/// [`leg_kinematics`] then [`leg_rnea_with`].
///
/// * `tip`: the child wrench of body 6 — the wrench the leg end exerts on what it carries
///   (force; moment about `O_6`; leg base frame). An external wrench `w` acting on body 6
///   is `tip = −w`.
/// * `cuts[k − 1]` receives the cut wrench `(f_k, n_k)` that body k − 1 exerts on body k, at
///   `O_k`, in frame k, so `τ_k = n_k·e_z`.
///
/// Returns `τ` (N·m).
pub fn leg_rnea(
    dh: &LegDh,
    bodies: &[BodyInertia; 6],
    state: &LegState,
    gravity: &Vector3<f64>,
    tip: &Wrench,
    cuts: &mut [Wrench; 6],
) -> Vector6<f64> {
    leg_rnea_with(&leg_kinematics(dh, state, gravity), bodies, tip, cuts)
}

/// The outward pass of the Newton–Euler recursion of one leg (docs/model.md §3.2): the MDH
/// steps and the velocity state of every body, which do not depend on the inertial parameters
/// or the load, so one pass serves the free-leg torques, the cut wrenches (§3.5) and the mass
/// matrix of any inertial parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegKinematics {
    /// `R_{k−1,k}` of body k at `[k − 1]` ([`mdh_step`]).
    pub rot: [Matrix3<f64>; 6],
    /// `O_k` in frame k − 1 (m) at `[k − 1]`.
    pub pos: [Vector3<f64>; 6],
    /// `ω_k` (rad/s, frame k).
    pub w: [Vector3<f64>; 6],
    /// `ω̇_k` (rad/s², frame k).
    pub wd: [Vector3<f64>; 6],
    /// Acceleration of `O_k` including the base acceleration `−g` (m/s², frame k).
    pub acc: [Vector3<f64>; 6],
    /// `R_0_6 = R_01 ⋯ R_56` (leg base frame to frame 6).
    pub rot_0_6: Matrix3<f64>,
}

/// [`LegKinematics`] of a leg with MDH table `dh` in the joint state `state`, gravity `g_i` in the
/// leg base frame (m/s²) entering as the base acceleration `−g_i`.
#[inline]
pub fn leg_kinematics(dh: &LegDh, state: &LegState, gravity: &Vector3<f64>) -> LegKinematics {
    let mut k = LegKinematics {
        rot: [Matrix3::identity(); 6],
        pos: [Vector3::zeros(); 6],
        w: [Vector3::zeros(); 6],
        wd: [Vector3::zeros(); 6],
        acc: [Vector3::zeros(); 6],
        rot_0_6: Matrix3::identity(),
    };
    let (mut w_prev, mut wd_prev, mut a_prev) = (Vector3::zeros(), Vector3::zeros(), -gravity);
    for j in 0..6 {
        let (r, p) = mdh_step(dh, j, state.q[j]);
        let rt = r.transpose();
        let a = rt * (a_prev + wd_prev.cross(&p) + w_prev.cross(&w_prev.cross(&p)));
        let wr = rt * w_prev;
        let (qd, qdd) = (state.qd[j], state.qdd[j]);
        let wj = wr + Vector3::new(0.0, 0.0, qd);
        let wdj = rt * wd_prev + Vector3::new(wr[1] * qd, -wr[0] * qd, qdd);
        k.rot[j] = r;
        k.pos[j] = p;
        k.w[j] = wj;
        k.wd[j] = wdj;
        k.acc[j] = a;
        k.rot_0_6 *= r;
        (w_prev, wd_prev, a_prev) = (wj, wdj, a);
    }
    k
}

/// The inward pass of the Newton–Euler recursion (docs/model.md §3.2, §3.5) over the outward pass
/// `kin`, with the bodies `bodies` (`[k − 1]` = body k in frame k) and the leg-end load `tip` of
/// [`leg_rnea`]; fills `cuts` and returns `τ` (N·m).
///
/// Body wrench about the frame origin: `F_k = m_k a_k + ω̇_k × h_k + ω_k × (ω_k × h_k)`,
/// `N_k = I_O,k ω̇_k + ω_k × (I_O,k ω_k) + h_k × a_k`.
pub fn leg_rnea_with(
    kin: &LegKinematics,
    bodies: &[BodyInertia; 6],
    tip: &Wrench,
    cuts: &mut [Wrench; 6],
) -> Vector6<f64> {
    let rt06 = kin.rot_0_6.transpose();
    let (mut f, mut n) = (rt06 * tip.force, rt06 * tip.moment);
    let mut tau = Vector6::zeros();
    for j in (0..6).rev() {
        if j < 5 {
            // Child wrench from frame j + 1 (at O_{j+1}) to frame j (at O_j).
            let fc = kin.rot[j + 1] * f;
            n = kin.rot[j + 1] * n + kin.pos[j + 1].cross(&fc);
            f = fc;
        }
        let b = &bodies[j];
        let (wj, wdj, a) = (&kin.w[j], &kin.wd[j], &kin.acc[j]);
        let iw = b.i_o * wj;
        f += a * b.mass + wdj.cross(&b.h) + wj.cross(&wj.cross(&b.h));
        n += b.i_o * wdj + wj.cross(&iw) + b.h.cross(a);
        cuts[j] = Wrench::new(f, n);
        tau[j] = n[2];
    }
    tau
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::kinematics::{LegFrames, leg_fk, leg_jacobian};
    use crate::math::{SplitMix64, rot_xyz};
    use crate::robot::LegChain;

    /// A generic leg with an offset `d1` and skewed twists.
    pub(crate) fn test_leg() -> LegDh {
        LegChain::Rrrs.mdh(&[0.2, 0.3, 0.25, 0.7, 1.1, 0.4, 0.05, 0.03, -0.04, 0.1])
    }

    /// Random bodies with general mass, CoM and a physical (triangle-inequality) inertia.
    pub(crate) fn random_bodies(rng: &mut SplitMix64) -> [BodyInertia; 6] {
        std::array::from_fn(|_| {
            let m = rng.uniform(0.1, 2.0);
            let c = Vector3::from_fn(|_, _| rng.uniform(-0.2, 0.2));
            let d = Vector3::from_fn(|_, _| rng.uniform(0.01, 0.05));
            let phi = Vector3::from_fn(|_, _| rng.uniform(-3.0, 3.0));
            let r = rot_xyz(&phi);
            let principal = Matrix3::from_diagonal(&Vector3::new(d[1] + d[2], d[0] + d[2], d[0] + d[1]));
            BodyInertia::from_central(m, &c, &(r * principal * r.transpose() * m))
        })
    }

    pub(crate) fn random_motion(rng: &mut SplitMix64) -> LegState {
        LegState {
            q: std::array::from_fn(|_| rng.uniform(-3.0, 3.0)),
            qd: std::array::from_fn(|_| rng.uniform(-2.0, 2.0)),
            qdd: std::array::from_fn(|_| rng.uniform(-5.0, 5.0)),
        }
    }

    /// Kinetic and potential energy from the CoM velocities of each body (base frame).
    fn energies(dh: &LegDh, bodies: &[BodyInertia; 6], q: &[f64; 6], qd: &[f64; 6], g: &Vector3<f64>) -> f64 {
        let mut fr = LegFrames::default();
        leg_fk(dh, q, &mut fr);
        let mut e = 0.0;
        for k in 1..=6 {
            let b = &bodies[k - 1];
            let c = fr.pos[k] + fr.rot[k] * b.com().unwrap();
            let (mut v, mut om) = (Vector3::zeros(), Vector3::zeros());
            for j in 1..=k {
                let z = fr.axis(j);
                om += z * qd[j - 1];
                v += z.cross(&(c - fr.pos[j])) * qd[j - 1];
            }
            let ic = fr.rot[k] * b.central_inertia().unwrap() * fr.rot[k].transpose();
            e += 0.5 * b.mass * v.norm_squared() + 0.5 * om.dot(&(ic * om)) - b.mass * g.dot(&c);
        }
        e
    }

    #[test]
    fn power_balance_along_smooth_trajectory() {
        let dh = test_leg();
        let mut rng = SplitMix64::new(7);
        let bodies = random_bodies(&mut rng);
        let g = Vector3::new(0.8, -1.5, -9.81);
        let q0: [f64; 6] = std::array::from_fn(|_| rng.uniform(-2.0, 2.0));
        let amp: [f64; 6] = std::array::from_fn(|_| rng.uniform(0.2, 1.0));
        let om: [f64; 6] = std::array::from_fn(|_| rng.uniform(0.5, 3.0));
        let ph: [f64; 6] = std::array::from_fn(|_| rng.uniform(0.0, 6.0));
        let state = |t: f64| LegState {
            q: std::array::from_fn(|j| q0[j] + amp[j] * (om[j] * t + ph[j]).sin()),
            qd: std::array::from_fn(|j| amp[j] * om[j] * (om[j] * t + ph[j]).cos()),
            qdd: std::array::from_fn(|j| -amp[j] * om[j] * om[j] * (om[j] * t + ph[j]).sin()),
        };
        let h = 1e-5;
        for step in 0..8 {
            let t = 0.37 * step as f64;
            let s = state(t);
            let tau = leg_inverse_dynamics(&dh, &bodies, &s, &g);
            let power: f64 = (0..6).map(|j| tau[j] * s.qd[j]).sum();
            let scale: f64 = (0..6).map(|j| (tau[j] * s.qd[j]).abs()).sum();
            let (sp, sm) = (state(t + h), state(t - h));
            let de = (energies(&dh, &bodies, &sp.q, &sp.qd, &g) - energies(&dh, &bodies, &sm.q, &sm.qd, &g))
                / (2.0 * h);
            assert!((power - de).abs() <= 1e-5 * scale, "t={t}: {power} vs {de}");
        }
    }

    #[test]
    fn tip_wrench_maps_through_jacobian_transpose() {
        let dh = test_leg();
        let mut rng = SplitMix64::new(11);
        let bodies = random_bodies(&mut rng);
        let s = random_motion(&mut rng);
        let g = Vector3::new(0.0, 0.0, -9.81);
        let tip = Wrench::new(Vector3::new(3.0, -1.0, 2.5), Vector3::new(-0.4, 0.7, 0.2));
        let mut cuts = [Wrench::ZERO; 6];
        let loaded = leg_rnea(&dh, &bodies, &s, &g, &tip, &mut cuts);
        let free = leg_inverse_dynamics(&dh, &bodies, &s, &g);
        let mut fr = LegFrames::default();
        leg_fk(&dh, &s.q, &mut fr);
        let expected = free + leg_jacobian(&fr).transpose() * tip.to_vector();
        assert!((loaded - expected).norm() < 1e-12 * expected.norm());
        for k in 0..6 {
            assert_eq!(cuts[k].moment[2], loaded[k]);
        }
    }

    /// One outward pass serves the inward passes of different bodies and loads, bit for bit,
    /// and the mass matrix from its MDH steps.
    #[test]
    fn shared_outward_pass_equals_separate_recursions() {
        let dh = test_leg();
        let mut rng = SplitMix64::new(23);
        let g = Vector3::new(0.1, -0.2, -9.81);
        let s = random_motion(&mut rng);
        let kin = leg_kinematics(&dh, &s, &g);
        for _ in 0..3 {
            let bodies = random_bodies(&mut rng);
            let tip = Wrench::new(
                Vector3::from_fn(|_, _| rng.uniform(-5.0, 5.0)),
                Vector3::from_fn(|_, _| rng.uniform(-1.0, 1.0)),
            );
            let (mut a, mut b) = ([Wrench::ZERO; 6], [Wrench::ZERO; 6]);
            let shared = leg_rnea_with(&kin, &bodies, &tip, &mut a);
            assert_eq!(shared, leg_rnea(&dh, &bodies, &s, &g, &tip, &mut b));
            assert_eq!(a, b);
            let m = crate::dynamics::leg_mass_matrix(&dh, &bodies, &s.q);
            assert_eq!(crate::dynamics::leg_mass_matrix_with(&kin.rot, &kin.pos, &bodies), m);
        }
    }

    #[test]
    fn massless_static_leg_transmits_tip_wrench() {
        let dh = test_leg();
        let q = [0.3, -0.4, 1.2, 0.5, -0.9, 0.2];
        let tip = Wrench::new(Vector3::new(3.0, -1.0, 2.5), Vector3::new(-0.4, 0.7, 0.2));
        let mut cuts = [Wrench::ZERO; 6];
        let g = Vector3::new(0.0, 0.0, -9.81);
        leg_rnea(&dh, &[BodyInertia::ZERO; 6], &LegState::at_rest(&q), &g, &tip, &mut cuts);
        let mut fr = LegFrames::default();
        leg_fk(&dh, &q, &mut fr);
        for k in 1..=6 {
            let cut = cuts[k - 1].rotated(&fr.rot[k]);
            let n = tip.moment + (fr.pos[6] - fr.pos[k]).cross(&tip.force);
            assert!((cut.force - tip.force).norm() < 1e-13, "f_{k}");
            assert!((cut.moment - n).norm() < 1e-13, "n_{k}");
        }
    }
}
