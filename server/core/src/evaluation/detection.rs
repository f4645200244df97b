//! Detection torque f1 (docs/model.md §5.3, paper Alg. 1): the smallest largest actuator torque a contact
//! force of magnitude `|f|` can cause, over force directions, contact points and samples.
//!
//! Per contact point the kinetostatic map is a 6×3 matrix `B` (`τ = B f`, `τ` the six actuator
//! torques in Nm, `f` the contact force in N, world frame); its rows `b_j` are 3-vectors. The
//! kernels here give `min_u max_j |τ_j|` for one point:
//!
//! * leg segment points: force directions in the plane normal to the segment,
//! * the platform point E: directions on the upper hemisphere,
//!
//! either sampled (paper: 15° steps, 200 hemisphere points) or exactly (polytope vertex
//! enumeration, `f1_mode = "exact"`). The minimum over points and samples and the interaction-space
//! filter belong to the caller. Everything is fixed-size and allocation-free.

use std::f64::consts::PI;

use nalgebra::{Matrix3, Matrix3x6, Matrix6, Matrix6x2, Matrix6x3, Vector2, Vector3};

use crate::kinematics::LegFrames;
use crate::task::F1Mode;

/// Angular step of the radial force directions of a segment point (rad, 15°).
pub const RADIAL_STEP: f64 = PI / 12.0;

/// Radial directions of a segment point, m = 0..23 (docs/model.md §5.3).
pub const N_RADIAL_DIRECTIONS: usize = 24;

/// Radial directions actually evaluated: m = 12..23 are the negatives of m = 0..11 and `|τ|` is
/// sign-invariant.
pub const N_RADIAL_EVALUATED: usize = N_RADIAL_DIRECTIONS / 2;

/// Force directions on the upper hemisphere for the platform point (docs/model.md §5.3).
pub const N_HEMISPHERE_DIRECTIONS: usize = 200;

/// Contact points of a segment as fractions of its length from the proximal end (docs/model.md §5.3).
pub const SEGMENT_CONTACT_FRACTIONS: [f64; 3] = [1.0 / 6.0, 0.5, 5.0 / 6.0];

/// A row subset spans a vertex of the exact polytope only if `|det| > 1e-12·Π‖b‖` (docs/model.md §5.3).
pub const VERTEX_DET_TOLERANCE: f64 = 1e-12;

/// A vertex candidate `u` is feasible if `max_j |b_j·u| ≤ 1 + 1e-12` (docs/model.md §5.3).
pub const VERTEX_FEASIBILITY_TOLERANCE: f64 = 1e-12;

/// Force directions and evaluation mode of f1, built once per model and shared read-only.
#[derive(Clone, Debug)]
pub struct DetectionKernel {
    force: f64,
    mode: F1Mode,
    /// `(cos 15°m, sin 15°m)`, m = 0..11.
    radial: [[f64; 2]; N_RADIAL_EVALUATED],
    /// `u_m = (ρ_m cos θ_m, ρ_m sin θ_m, z_m)`, m = 0..199.
    hemisphere: [Vector3<f64>; N_HEMISPHERE_DIRECTIONS],
}

impl DetectionKernel {
    /// A kernel for contact forces of magnitude `force` (N; HRC 140 N) in `mode`.
    pub fn new(force: f64, mode: F1Mode) -> Self {
        let radial = std::array::from_fn(|m| {
            let (s, c) = (m as f64 * RADIAL_STEP).sin_cos();
            [c, s]
        });
        Self { force, mode, radial, hemisphere: std::array::from_fn(hemisphere_direction) }
    }

    /// The contact force magnitude `|f|` (N).
    pub fn force(&self) -> f64 {
        self.force
    }

    /// The evaluation mode.
    pub fn mode(&self) -> F1Mode {
        self.mode
    }

    /// `min_u max_j |τ_j|` (Nm) at a leg segment point: `b` = `B_C` in the world frame, `segment` =
    /// segment vector `O_{k+1} − O_k` in the world frame (any nonzero length). NaN if an input is
    /// not finite.
    pub fn segment(&self, b: &Matrix6x3<f64>, segment: &Vector3<f64>) -> f64 {
        if !all_finite(b.as_slice()) || !all_finite(segment.as_slice()) {
            return f64::NAN;
        }
        let (e1, e2) = segment_basis(segment);
        match self.mode {
            F1Mode::Sampled => self.sampled_segment(b, &e1, &e2),
            F1Mode::Exact => {
                let mut m = Matrix6x2::zeros();
                m.set_column(0, &(b * e1));
                m.set_column(1, &(b * e2));
                exact_min_2d(&m, self.force)
            }
        }
    }

    /// `min_u max_j |τ_j|` (Nm) at the platform point E: `b` = `B_E` in the world frame. NaN if
    /// `b` is not finite.
    pub fn platform(&self, b: &Matrix6x3<f64>) -> f64 {
        if !all_finite(b.as_slice()) {
            return f64::NAN;
        }
        match self.mode {
            F1Mode::Sampled => self
                .hemisphere
                .iter()
                .map(|u| max_abs_torque(b, &(u * self.force)))
                .fold(f64::INFINITY, f64::min),
            F1Mode::Exact => exact_min_3d(b, self.force),
        }
    }

    /// Sampled segment value: `u_m = cos(15°m)e1 + sin(15°m)e2`, m = 0..11.
    fn sampled_segment(&self, b: &Matrix6x3<f64>, e1: &Vector3<f64>, e2: &Vector3<f64>) -> f64 {
        self.radial
            .iter()
            .map(|&[c, s]| {
                let u = e1 * c + e2 * s;
                max_abs_torque(b, &(u * self.force))
            })
            .fold(f64::INFINITY, f64::min)
    }
}

/// Hemisphere direction m = 0..199: `z_m = (m + ½)/200`, `ρ_m = √(1 − z_m²)`, `θ_m = m·π(3 − √5)`,
/// `u_m = (ρ_m cos θ_m, ρ_m sin θ_m, z_m)` (docs/model.md §5.3).
pub fn hemisphere_direction(m: usize) -> Vector3<f64> {
    let z = (m as f64 + 0.5) / N_HEMISPHERE_DIRECTIONS as f64;
    let rho = (1.0 - z * z).sqrt();
    let theta = m as f64 * (PI * (3.0 - 5f64.sqrt()));
    let (s, c) = theta.sin_cos();
    Vector3::new(rho * c, rho * s, z)
}

/// The radial basis `(e1, e2)` of a segment (docs/model.md §5.3): `s` = unit segment direction, `e_ref`
/// = world axis with the smallest `|s·e|` (ties: lowest index), `e1 = normalize(s × e_ref)`,
/// `e2 = s × e1`.
pub fn segment_basis(segment: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let s = segment.normalize();
    let mut k = 0;
    for i in 1..3 {
        if s[i].abs() < s[k].abs() {
            k = i;
        }
    }
    let e1 = s.cross(&Vector3::ith(k, 1.0)).normalize();
    let e2 = s.cross(&e1);
    (e1, e2)
}

/// `max_j |(B f)_j|`.
#[inline]
fn max_abs_torque(b: &Matrix6x3<f64>, f: &Vector3<f64>) -> f64 {
    (b * f).iter().fold(0.0, |m, t| m.max(t.abs()))
}

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Largest `‖u‖` over the vertices of the polytope `{u : |b_j·u| ≤ 1 ∀j}` found among the
/// candidates, or `None` if no row subset is regular (rank-deficient: the polytope is unbounded).
///
/// Candidates enter with `g = max_j |b_j·u| ≥ 1` (their own rows are active). Feasible ones
/// (`g ≤ 1 + 1e-12`) compete by `‖u‖`; should rounding reject all of them, the boundary points
/// `u/g` serve instead (never larger than the true maximum).
#[derive(Default)]
struct VertexSearch {
    regular: bool,
    best_sq: Option<f64>,
    fallback: f64,
}

impl VertexSearch {
    fn offer(&mut self, norm_sq: f64, g: f64) {
        if g <= 1.0 + VERTEX_FEASIBILITY_TOLERANCE {
            self.best_sq = Some(self.best_sq.map_or(norm_sq, |b| b.max(norm_sq)));
        } else {
            self.fallback = self.fallback.max(norm_sq.sqrt() / g);
        }
    }

    /// `|f| / max‖u‖`, 0 if rank-deficient.
    fn tau_min(&self, force: f64) -> f64 {
        if !self.regular {
            return 0.0;
        }
        force / self.best_sq.map_or(self.fallback, f64::sqrt)
    }
}

/// Exact minimum over the unit circle of `|f|·max_j |m_j·u|`, `m_j` = rows of `m` (6×2): vertex
/// enumeration over the 15 row pairs × 2 sign patterns (docs/model.md §5.3); 0 if rank-deficient, NaN if
/// `m` is not finite.
pub fn exact_min_2d(m: &Matrix6x2<f64>, force: f64) -> f64 {
    if !all_finite(m.as_slice()) {
        return f64::NAN;
    }
    let rows: [Vector2<f64>; 6] = std::array::from_fn(|j| Vector2::new(m[(j, 0)], m[(j, 1)]));
    let norms = rows.map(|r| r.norm());
    let g = |u: &Vector2<f64>| rows.iter().fold(0.0, |a: f64, r| a.max(r.dot(u).abs()));
    let mut search = VertexSearch::default();
    for i in 0..6 {
        for j in i + 1..6 {
            let (a, b) = (rows[i], rows[j]);
            let det = a.x * b.y - a.y * b.x;
            if det.abs() <= VERTEX_DET_TOLERANCE * norms[i] * norms[j] {
                continue;
            }
            search.regular = true;
            for sigma in [1.0, -1.0] {
                // [a; b]·u = (1, σ) by Cramer's rule.
                let u = Vector2::new(b.y - a.y * sigma, a.x * sigma - b.x) / det;
                search.offer(u.norm_squared(), g(&u));
            }
        }
    }
    search.tau_min(force)
}

/// Exact minimum over the unit sphere of `|f|·max_j |b_j·u|`, `b_j` = rows of `b` (6×3): vertex
/// enumeration over the 20 row triples × 4 sign patterns (docs/model.md §5.3); 0 if rank-deficient, NaN
/// if `b` is not finite.
pub fn exact_min_3d(b: &Matrix6x3<f64>, force: f64) -> f64 {
    if !all_finite(b.as_slice()) {
        return f64::NAN;
    }
    let rows: [Vector3<f64>; 6] = std::array::from_fn(|j| b.row(j).transpose());
    let norms = rows.map(|r| r.norm());
    let g = |u: &Vector3<f64>| rows.iter().fold(0.0, |a: f64, r| a.max(r.dot(u).abs()));
    let mut search = VertexSearch::default();
    for i in 0..6 {
        for j in i + 1..6 {
            for l in j + 1..6 {
                let (bi, bj, bl) = (rows[i], rows[j], rows[l]);
                // Inverse of the matrix with rows b_i, b_j, b_l: columns (b_j×b_l, b_l×b_i, b_i×b_j)/det.
                let (c0, c1, c2) = (bj.cross(&bl), bl.cross(&bi), bi.cross(&bj));
                let det = bi.dot(&c0);
                if det.abs() <= VERTEX_DET_TOLERANCE * norms[i] * norms[j] * norms[l] {
                    continue;
                }
                search.regular = true;
                for (s1, s2) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                    let u = (c0 + c1 * s1 + c2 * s2) / det;
                    search.offer(u.norm_squared(), g(&u));
                }
            }
        }
    }
    search.tau_min(force)
}

/// The three contact points of the segment of body `body` (`O_k → O_{k+1}`) at
/// [`SEGMENT_CONTACT_FRACTIONS`] of its length, in the frame of `frames` (m).
pub fn segment_contact_points(frames: &LegFrames, body: usize) -> [Vector3<f64>; 3] {
    debug_assert!((1..=5).contains(&body));
    let (o, d) = (frames.pos[body], frames.pos[body + 1] - frames.pos[body]);
    SEGMENT_CONTACT_FRACTIONS.map(|t| o + d * t)
}

/// Translational contact Jacobian `J_C,t` (3×6) of a point `c` on body `body` = k = 1..6: column j =
/// `z_j × (c − O_j)` for the joints j ≤ k upstream of the body, else 0 (docs/model.md §5.3). `c` and the
/// result are in the frame of `frames` (leg base frame `A_i` for [`crate::kinematics::leg_fk()`]).
pub fn contact_jacobian(frames: &LegFrames, body: usize, c: &Vector3<f64>) -> Matrix3x6<f64> {
    debug_assert!((1..=6).contains(&body));
    let mut jac = Matrix3x6::zeros();
    for j in 1..=body.min(6) {
        jac.set_column(j - 1, &frames.axis(j).cross(&(c - frames.pos[j])));
    }
    jac
}

/// `B_C = J_qi_qaᵀ J_C,tᵀ` (6×3) of a leg contact: actuator torques from a contact force, in the
/// frame of `j_ct` (docs/model.md §5.3). `j_qi_qa` = actuator rates → joint rates of the leg
/// ([`crate::kinematics::PkmJacobians::j_qi_qa`]).
pub fn leg_contact_matrix(j_qi_qa: &Matrix6<f64>, j_ct: &Matrix3x6<f64>) -> Matrix6x3<f64> {
    (j_ct * j_qi_qa).transpose()
}

/// `B_E = J_x_qa[1:3, :]ᵀ` (6×3) of the platform point E (`τ = J_qa_x⁻ᵀ[f; 0]`), force in frame 0
/// (docs/model.md §5.3).
pub fn platform_contact_matrix(j_x_qa: &Matrix6<f64>) -> Matrix6x3<f64> {
    j_x_qa.fixed_view::<3, 6>(0, 0).transpose()
}

/// `B` for forces given in the world frame: `B·R_W_Fᵀ`, where `b` takes forces in frame F and
/// `rot_w_f = R_W_F` (e.g. `R_W_0` for [`platform_contact_matrix`], `R_W_0 R_0_Ai` for a leg
/// contact in leg-base coordinates).
pub fn contact_matrix_in_world(b: &Matrix6x3<f64>, rot_w_f: &Matrix3<f64>) -> Matrix6x3<f64> {
    b * rot_w_f.transpose()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::leg_fk;
    use crate::math::rot_xyz;
    use crate::robot::LegChain;
    use proptest::prelude::*;

    const F: f64 = 140.0;

    fn sampled() -> DetectionKernel {
        DetectionKernel::new(F, F1Mode::Sampled)
    }

    fn exact() -> DetectionKernel {
        DetectionKernel::new(F, F1Mode::Exact)
    }

    /// `min_u |f|·max_j |b_j·u|` over `n` equally spaced directions of the circle `(e1, e2)`.
    fn dense_2d(b: &Matrix6x3<f64>, e1: &Vector3<f64>, e2: &Vector3<f64>, n: usize) -> f64 {
        (0..n)
            .map(|m| {
                let (s, c) = (m as f64 * 2.0 * PI / n as f64).sin_cos();
                max_abs_torque(b, &((e1 * c + e2 * s) * F))
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Same over a Fibonacci sphere of `n` points.
    fn dense_3d(b: &Matrix6x3<f64>, n: usize) -> f64 {
        (0..n)
            .map(|m| {
                let z = 1.0 - (2.0 * m as f64 + 1.0) / n as f64;
                let rho = (1.0 - z * z).sqrt();
                let (s, c) = (m as f64 * PI * (3.0 - 5f64.sqrt())).sin_cos();
                max_abs_torque(b, &(Vector3::new(rho * c, rho * s, z) * F))
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Tight bound of sampled/exact for directions at most `delta` from every direction: the
    /// polytope contains the disc of radius `r = 1/max‖b_j‖` and its farthest vertex at `R`, hence
    /// the cone of both, whose radius at `δ` from the vertex is `R sin ψ / sin(δ + ψ)`, `sin ψ = r/R`.
    fn ratio_bound(delta: f64, kappa: f64) -> f64 {
        let (s, c) = delta.sin_cos();
        (c + s * (kappa * kappa - 1.0).max(0.0).sqrt()).min(kappa.max(1.0))
    }

    #[test]
    fn directions_follow_the_spec() {
        let k = sampled();
        assert_eq!(k.radial[0], [1.0, 0.0]);
        assert!((k.radial[3][0] - 0.5f64.sqrt()).abs() < 1e-15);
        for (m, u) in k.hemisphere.iter().enumerate() {
            assert!((u.norm() - 1.0).abs() < 1e-15 && u.z > 0.0, "{m}");
        }
        assert_eq!(k.hemisphere[0].z, 0.0025);
        assert_eq!(k.hemisphere[199].z, 0.9975);
        assert_eq!((k.force(), k.mode()), (F, F1Mode::Sampled));
        // Tie of |s_x| = |s_y| = 0: e_ref = x, e1 = z × x = y, e2 = z × y = −x.
        let (e1, e2) = segment_basis(&Vector3::new(0.0, 0.0, 2.0));
        assert_eq!((e1, e2), (Vector3::y(), -Vector3::x()));
        let s = Vector3::new(0.3, -0.7, 0.2);
        let (e1, e2) = segment_basis(&s);
        assert!(e1.dot(&s).abs() < 1e-15 && e2.dot(&s).abs() < 1e-15 && e1.dot(&e2).abs() < 1e-15);
        assert!((e1.norm() - 1.0).abs() < 1e-15 && (e2.norm() - 1.0).abs() < 1e-15);
        // e_ref = z (smallest |s_z|): e1 ⊥ z.
        assert_eq!(e1.z, 0.0);
    }

    #[test]
    fn twelve_radial_directions_equal_twenty_four() {
        let b = Matrix6x3::from_fn(|r, c| ((r * 3 + c) as f64 * 0.77).sin());
        let s = Vector3::new(0.2, 0.5, -0.9);
        let (e1, e2) = segment_basis(&s);
        let all24 = (0..N_RADIAL_DIRECTIONS)
            .map(|m| {
                let (sn, cs) = (m as f64 * RADIAL_STEP).sin_cos();
                max_abs_torque(&b, &((e1 * cs + e2 * sn) * F))
            })
            .fold(f64::INFINITY, f64::min);
        let v = sampled().segment(&b, &s);
        assert!((v - all24).abs() <= 1e-13 * all24, "{v} vs {all24}");
    }

    #[test]
    fn orthogonal_rows_known_minimum() {
        // Platform: rows a·x, b·y, c·z → box polytope, farthest vertex (1/a, 1/b, 1/c).
        let (a, b, c): (f64, f64, f64) = (2.0, 0.5, 1.25);
        let mut m = Matrix6x3::zeros();
        m[(0, 0)] = a;
        m[(2, 1)] = b;
        m[(5, 2)] = c;
        let want = F / (1.0 / (a * a) + 1.0 / (b * b) + 1.0 / (c * c)).sqrt();
        let got = exact().platform(&m);
        assert!((got - want).abs() <= 1e-14 * want, "{got} vs {want}");
        // Rotating the force frame leaves the exact value unchanged.
        let r = rot_xyz(&Vector3::new(0.3, -1.1, 2.0));
        let rotated = exact().platform(&contact_matrix_in_world(&m, &r));
        assert!((rotated - want).abs() <= 1e-13 * want);
        assert!(sampled().platform(&m) >= got);

        // Segment along z: e1 = y, e2 = −x, u(φ) = cos φ·y − sin φ·x. Rows (1, 0, 0) and
        // (0, tan 52.5°, 0): g(φ) = max(|sin φ|, tan 52.5°·|cos φ|), minimum sin 52.5° at φ = 52.5°,
        // between the samples 45° and 60°; the best sample is 60° with g = sin 60°.
        let phi = 52.5f64.to_radians();
        let mut m = Matrix6x3::zeros();
        m[(1, 0)] = 1.0;
        m[(4, 1)] = phi.tan();
        let s = Vector3::z();
        let ex = exact().segment(&m, &s);
        let sa = sampled().segment(&m, &s);
        assert!((ex - F * phi.sin()).abs() <= 1e-13 * F, "{ex}");
        assert!((sa - F * 60f64.to_radians().sin()).abs() <= 1e-13 * F, "{sa}");
        // The sampled value is 9.2 % above the exact one: "within 1 %" does not hold in general.
        assert!(sa / ex > 1.09);
        assert!(sa / ex <= ratio_bound(RADIAL_STEP / 2.0, F * m.row(4).norm() / ex) + 1e-12);
    }

    #[test]
    fn rank_deficient_contacts_give_zero_in_exact_mode() {
        // Actuated crank (body 1) of a generic 6-RUS leg: J_C,t has only column 1, B_C rank 1.
        let dh = LegChain::Rus.mdh(&[0.25, 0.6, 0.4, 0.9, 0.0, 0.05, -0.1]);
        let mut frames = LegFrames::default();
        leg_fk(&dh, &[0.4, -0.7, 1.3, 0.2, -0.5, 0.9], &mut frames);
        let j_qi_qa = Matrix6::from_fn(|r, c| if r == c { 1.0 } else { 0.1 * ((r + 2 * c) as f64).cos() });
        let seg = frames.pos[2] - frames.pos[1];
        let r_w_a = rot_xyz(&Vector3::new(0.2, 0.1, -0.4));
        for c in segment_contact_points(&frames, 1) {
            let b = contact_matrix_in_world(
                &leg_contact_matrix(&j_qi_qa, &contact_jacobian(&frames, 1, &c)),
                &r_w_a,
            );
            assert_eq!(exact().segment(&b, &(r_w_a * seg)), 0.0);
            assert!(sampled().segment(&b, &(r_w_a * seg)) > 0.0);
        }
        // The rod (body 3) is detectable.
        for c in segment_contact_points(&frames, 3) {
            let b = leg_contact_matrix(&j_qi_qa, &contact_jacobian(&frames, 3, &c));
            assert!(exact().segment(&b, &(frames.pos[4] - frames.pos[3])) > 0.0);
        }
        // Platform rows in one plane: forces along its normal are undetectable.
        let planar = Matrix6x3::from_fn(|r, c| if c == 2 { 0.0 } else { (r as f64 + 1.3 * c as f64).sin() });
        assert_eq!(exact().platform(&planar), 0.0);
        assert_eq!(exact().platform(&Matrix6x3::zeros()), 0.0);
        assert_eq!(exact().segment(&Matrix6x3::zeros(), &Vector3::x()), 0.0);
    }

    #[test]
    fn vertex_search_falls_back_to_boundary_points() {
        let mut v = VertexSearch::default();
        assert_eq!(v.tau_min(F), 0.0, "no regular subset: unbounded polytope");
        v.regular = true;
        v.offer(4.0, 1.0 + 1e-9); // ‖u‖ = 2 rejected by rounding, boundary point u/g
        assert!((v.tau_min(F) - F * (1.0 + 1e-9) / 2.0).abs() < 1e-12);
        v.offer(1.0, 1.0); // feasible vertices take precedence
        assert_eq!(v.tau_min(F), F);
    }

    #[test]
    fn non_finite_input_gives_nan() {
        let mut b = Matrix6x3::repeat(0.5);
        b[(3, 1)] = f64::NAN;
        for k in [sampled(), exact()] {
            assert!(k.platform(&b).is_nan());
            assert!(k.segment(&b, &Vector3::x()).is_nan());
            assert!(k.segment(&Matrix6x3::repeat(0.5), &Vector3::new(f64::INFINITY, 0.0, 0.0)).is_nan());
        }
    }

    #[test]
    fn contact_jacobian_matches_finite_differences() {
        let dh = LegChain::Rrrs.mdh(&[0.2, 0.3, 0.25, 0.7, 1.1, 0.4, 0.05, 0.03, -0.04, 0.1]);
        let q = [0.3, -0.4, 1.2, 0.5, -0.9, 0.2];
        let mut f0 = LegFrames::default();
        leg_fk(&dh, &q, &mut f0);
        for body in 1..=3 {
            let c = segment_contact_points(&f0, body)[1];
            // The point is fixed in body `body`.
            let local = f0.rot[body].transpose() * (c - f0.pos[body]);
            let jac = contact_jacobian(&f0, body, &c);
            let h = 1e-6;
            for j in 0..6 {
                let (mut qp, mut qm) = (q, q);
                qp[j] += h;
                qm[j] -= h;
                let (mut fp, mut fm) = (LegFrames::default(), LegFrames::default());
                leg_fk(&dh, &qp, &mut fp);
                leg_fk(&dh, &qm, &mut fm);
                let cp = fp.pos[body] + fp.rot[body] * local;
                let cm = fm.pos[body] + fm.rot[body] * local;
                let fd = (cp - cm) / (2.0 * h);
                assert!((fd - jac.column(j)).norm() < 1e-8, "body {body} joint {}", j + 1);
            }
        }
        // Virtual work: τ·q̇_a = f·v_C with v_C = J_C,t J_qi_qa q̇_a; platform: τ = J_x_qaᵀ[f; 0].
        let j_qi_qa = Matrix6::from_fn(|r, c| ((r * 6 + c) as f64 * 0.37).cos());
        let jac = contact_jacobian(&f0, 2, &segment_contact_points(&f0, 2)[0]);
        let b = leg_contact_matrix(&j_qi_qa, &jac);
        let (f, qd) = (Vector3::new(3.0, -1.0, 2.0), nalgebra::Vector6::new(0.1, -0.2, 0.3, 0.5, -0.4, 0.2));
        assert!(((b * f).dot(&qd) - f.dot(&(jac * j_qi_qa * qd))).abs() < 1e-12);
        let b_e = platform_contact_matrix(&j_qi_qa);
        let wrench = nalgebra::Vector6::new(f.x, f.y, f.z, 0.0, 0.0, 0.0);
        assert!((b_e * f - j_qi_qa.transpose() * wrench).norm() < 1e-14);
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
        #[test]
        fn exact_is_the_minimum_and_below_sampled(
            entries in prop::collection::vec(-1.0f64..1.0, 18),
            dir in prop::array::uniform3(-1.0f64..1.0),
        ) {
            let b = Matrix6x3::from_row_slice(&entries);
            let s = Vector3::from(dir);
            prop_assume!(s.norm() > 1e-3);

            // Segment (2-D): exact ≤ dense ≤ sampled, and sampled/exact within the 7.5° bound.
            let (e1, e2) = segment_basis(&s);
            let ex = exact().segment(&b, &s);
            let sa = sampled().segment(&b, &s);
            let dense = dense_2d(&b, &e1, &e2, 7200);
            prop_assert!(ex > 0.0 && ex <= dense * (1.0 + 1e-12) && ex <= sa * (1.0 + 1e-12));
            let kappa = |ex: f64, rows_max: f64| F * rows_max / ex;
            let rows_max = (0..6).map(|j| Vector2::new(b.row(j).dot(&e1.transpose()), b.row(j).dot(&e2.transpose())).norm()).fold(0.0, f64::max);
            let k2 = kappa(ex, rows_max);
            prop_assert!(dense <= ex * ratio_bound(PI / 7200.0, k2) * (1.0 + 1e-12), "exact misses the minimum");
            prop_assert!(sa <= ex * ratio_bound(RADIAL_STEP / 2.0, k2) * (1.0 + 1e-12));

            // Platform (3-D): exact ≤ dense sphere ≤ …, exact ≤ sampled hemisphere.
            let ex3 = exact().platform(&b);
            let sa3 = sampled().platform(&b);
            let dense3 = dense_3d(&b, 20000);
            prop_assert!(ex3 > 0.0 && ex3 <= dense3 * (1.0 + 1e-12) && ex3 <= sa3 * (1.0 + 1e-12));
            // Fibonacci sphere of 20000 points: every direction within 1.5° of a point.
            let k3 = F * (0..6).map(|j| b.row(j).norm()).fold(0.0, f64::max) / ex3;
            prop_assert!(dense3 <= ex3 * ratio_bound(1.5f64.to_radians(), k3) * (1.0 + 1e-12), "exact misses the minimum");
            // The 200 hemisphere directions and their negatives cover the sphere within ≈ 8.0°.
            prop_assert!(sa3 <= ex3 * ratio_bound(8.2f64.to_radians(), k3) * (1.0 + 1e-12));
        }
    }
}
