//! Reach certificates of one leg (docs/model.md §2.2): necessary conditions that every pose of frame
//! 6 satisfies, from the MDH table alone. A target that violates one by more than
//! [`LegReach::margin`] cannot be met within the IK tolerances from any start, so every leg IK
//! attempt on it fails.
//!
//! Three sets carry the conditions, all in the leg base frame:
//! * the **crank circle** of `O_2`: joint 1 turns `O_2 = O_1 + R_x(α_1)R_z(q_1)·r_1` about `z_1`;
//! * the **end circle** of `O_5`: `O_5 = O_6 − d_6 z_6 − a_6 x_5` with `x_5 ⟂ z_6`, so for a
//!   target `(R, B)` it lies on the circle of radius `|a_6|` about `B − d_6 z_6` in the plane
//!   `⟂ z_6 = R e_z`;
//! * the **middle interval** `[ℓ_min, ℓ_max] ∋ |O_5 − O_2|` of bodies 2..4: one segment gives its
//!   length, two consecutive segments joined by one revolute joint the exact range
//!   `|R_x(−α)r_k + R_z(q)r_{k+1}|`, otherwise the triangle inequality.
//!
//! The distance condition asks the two circles for a pair of points in the middle interval; the
//! projection condition bounds `(B − O_2)·z_6` with the structurally parallel and perpendicular
//! axes of joints 3..6 (`α = 0` keeps the relation to `z_6`, `α = π/2` turns parallel into
//! perpendicular), against the projection of the crank circle. A sweep over the crank angle
//! `q_1` then asks both for the same `q_1`, together with the axial component `(B − O_2)·z_2`
//! that joint 2 cannot change, with rigorous Lipschitz bounds per cell.

use std::f64::consts::FRAC_PI_2;

use nalgebra::Vector3;

use crate::math::Pose;
use crate::robot::LegDh;

/// Margin factor: a condition proves unreachability only when violated by more than
/// `REACH_MARGIN·(1 + lever)` (m), far above the convergence tolerances (1e-9 m, 1e-9 rad times
/// the lever arm) and the rounding of the forward kinematics.
const REACH_MARGIN: f64 = 1e-8;

/// A circle: centre (m), unit normal, radius (m).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Circle {
    centre: Vector3<f64>,
    normal: Vector3<f64>,
    radius: f64,
}

impl Circle {
    /// Smallest and largest distance (m) from `p` to the points of the circle.
    fn distance_range(&self, p: &Vector3<f64>) -> (f64, f64) {
        let w = p - self.centre;
        let axial = w.dot(&self.normal);
        let radial = (w - self.normal * axial).norm();
        ((radial - self.radius).hypot(axial), (radial + self.radius).hypot(axial))
    }
}

/// Relation of a joint axis `z_j` to `z_6` that holds for every `q`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum AxisRelation {
    /// `z_j = z_6`.
    Parallel,
    /// `z_j ⟂ z_6`.
    Perpendicular,
    /// No structural relation.
    Free,
}

/// Cells of the crank-angle sweep of [`LegReach::excludes`].
const SWEEP_CELLS: usize = 96;

/// The reach data of one leg ([`LegReach::new`]); [`LegReach::excludes`] tests a target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegReach {
    /// Crank circle of `O_2`.
    crank: Circle,
    /// `O_1` (m).
    o1: Vector3<f64>,
    /// `R_x(α_1)`.
    rot1: nalgebra::Matrix3<f64>,
    /// `r_1` (m): `O_2 = O_1 + R_x(α_1)R_z(q_1)·r_1`.
    r1: Vector3<f64>,
    /// `R_x(α_2)·e_z`: `z_2 = R_x(α_1)R_z(q_1)·R_x(α_2)e_z`.
    z2_local: Vector3<f64>,
    /// `|sin α_2| = |dz_2/dq_1|`.
    z2_rate: f64,
    /// Range of the axial component `(B − O_2)·z_2` over joints 3..6 (m).
    axial: (f64, f64),
    /// `d_6` (m): the end circle is centred at `B − d_6 z_6`.
    end_offset: f64,
    /// `|a_6|` (m): radius of the end circle.
    end_radius: f64,
    /// `ℓ_min` (m).
    middle_min: f64,
    /// `ℓ_max` (m).
    middle_max: f64,
    /// The structural part of `(B − O_2)·z_6` (m).
    projection_centre: f64,
    /// Bound on the rest of `(B − O_2)·z_6` (m).
    projection_slack: f64,
    /// Violation (m) needed for a proof.
    margin: f64,
}

impl LegReach {
    /// The reach data of the leg with MDH table `dh` (docs/model.md §1.2).
    pub fn new(dh: &LegDh) -> Self {
        let (s1, c1) = dh.alpha[0].sin_cos();
        let z1 = Vector3::new(0.0, -s1, c1);
        let o1 = Vector3::new(dh.a[0], 0.0, 0.0) + z1 * dh.d[0];
        let r1 = dh.segment_vector(1);
        let crank = Circle { centre: o1 + z1 * r1.z, normal: z1, radius: r1.x.hypot(r1.y) };
        let (middle_min, middle_max) = middle_interval(dh);
        let (projection_centre, projection_slack) = projection_bounds(dh);
        let lever = dh.a[0].abs() + dh.d[0].abs() + dh.reach();
        let (s2, c2) = dh.alpha[1].sin_cos();
        Self {
            crank,
            o1,
            rot1: nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, c1, -s1, 0.0, s1, c1),
            r1,
            z2_local: Vector3::new(0.0, -s2, c2),
            z2_rate: s2.abs(),
            axial: axial_range(dh),
            end_offset: dh.d[5],
            end_radius: dh.a[5].abs(),
            middle_min,
            middle_max,
            projection_centre,
            projection_slack,
            margin: REACH_MARGIN * (1.0 + lever),
        }
    }

    /// Violation (m) a condition needs for [`LegReach::excludes`].
    #[inline]
    pub fn margin(&self) -> f64 {
        self.margin
    }

    /// Whether no joint angles put frame 6 within the IK tolerances (docs/model.md §2.2) of
    /// `target` (leg base frame): then every leg IK attempt on `target` fails. `false` for
    /// non-finite targets.
    pub fn excludes(&self, target: &Pose) -> bool {
        let b = target.pos;
        let z6 = target.rot.column(2).into_owned();
        // Distance: |O_5 − O_2| for O_2 on the crank circle and O_5 on the end circle.
        let end = Circle { centre: b - z6 * self.end_offset, normal: z6, radius: self.end_radius };
        let (end_min, end_max) = self.crank.distance_range(&end.centre);
        let (crank_min, crank_max) = end.distance_range(&self.crank.centre);
        let lower = (end_min - end.radius).max(crank_min - self.crank.radius);
        let upper = (end_max + end.radius).min(crank_max + self.crank.radius);
        if lower > self.middle_max + self.margin || upper < self.middle_min - self.margin {
            return true;
        }
        // Projection on z_6: (B − O_2)·z_6 against the crank circle's extent along z_6.
        let spread = self.crank.radius * z6.cross(&self.crank.normal).norm();
        let offset = (b - self.crank.centre).dot(&z6) - self.projection_centre;
        if offset.abs() > spread + self.projection_slack + self.margin {
            return true;
        }
        self.sweep_excludes(&b, &z6, &end.centre)
    }

    /// The three conditions together for each crank angle: `q_1` in [`SWEEP_CELLS`] cells, each
    /// tested at its centre with the values' Lipschitz bounds over the cell (`|dO_2/dq_1| = ρ_1`,
    /// `|dz_2/dq_1| = |sin α_2|`); also the axial component `(B − O_2)·z_2`, which joint 2 does
    /// not change. Excluded when no cell can hold a solution.
    fn sweep_excludes(&self, b: &Vector3<f64>, z6: &Vector3<f64>, end_centre: &Vector3<f64>) -> bool {
        let half = std::f64::consts::PI / SWEEP_CELLS as f64;
        let rho = self.crank.radius;
        let chord = rho * half + self.margin;
        let (step_s, step_c) = (2.0 * half).sin_cos();
        // Cell centres −π + half, −π + 3·half, … by rotation (rounding ≪ the margin).
        let (mut sn, mut cn) = (half - std::f64::consts::PI).sin_cos();
        for _ in 0..SWEEP_CELLS {
            let (sq, cq) = (sn, cn);
            (sn, cn) = (sq * step_c + cq * step_s, cq * step_c - sq * step_s);
            let r1 = &self.r1;
            let o2 = self.o1 + self.rot1 * Vector3::new(r1.x * cq - r1.y * sq, r1.x * sq + r1.y * cq, r1.z);
            let distance = (end_centre - o2).norm();
            if distance + chord < self.middle_min - self.end_radius
                || distance - chord > self.middle_max + self.end_radius
            {
                continue;
            }
            let w = b - o2;
            if (w.dot(z6) - self.projection_centre).abs() > self.projection_slack + chord {
                continue;
            }
            let zl = &self.z2_local;
            let z2 = self.rot1 * Vector3::new(-zl.y * sq, zl.y * cq, zl.z);
            let slack = chord + (w.norm() + rho * half) * self.z2_rate * half;
            let h = w.dot(&z2);
            if h + slack < self.axial.0 || h - slack > self.axial.1 {
                continue;
            }
            // A feasible cell (also every NaN case: no comparison above holds).
            return false;
        }
        true
    }
}

/// Range (m) of the axial component `(O_6 − O_2)·z_2` over joints 3..6: `O_6 − O_2` in frame 2 is
/// `r_2 + R_23(r_3 + R_34(r_4 + R_45·r_5))` with `R_{j−1,j} = R_x(α_j)R_z(q_j)`; a rotation maps
/// a set with z-range `[z⁻, z⁺]` and horizontal extent `ρ` to `cos α·[z⁻, z⁺] ± |sin α|·ρ`
/// (exact for one point), a translation adds the vector.
fn axial_range(dh: &LegDh) -> (f64, f64) {
    let r5 = dh.segment_vector(5);
    let (mut lo, mut hi, mut rho, mut norm) = (r5.z, r5.z, r5.x.hypot(r5.y), r5.norm());
    for j in (2..=4).rev() {
        // Rotation R_{j,j+1} by α_{j+1}, then the segment r_j.
        let (sa, ca) = dh.alpha[j].sin_cos();
        let (a, b) = (ca * lo, ca * hi);
        (lo, hi) = (a.min(b) - sa.abs() * rho, a.max(b) + sa.abs() * rho);
        rho = norm;
        let r = dh.segment_vector(j);
        lo += r.z;
        hi += r.z;
        rho += r.x.hypot(r.y);
        norm += r.norm();
    }
    (lo, hi)
}

/// `[ℓ_min, ℓ_max]` of `|O_5 − O_2|` over all `q` (bodies 2..4, m).
fn middle_interval(dh: &LegDh) -> (f64, f64) {
    let bodies: [usize; 3] = [2, 3, 4];
    let exists = |k: usize| dh.a[k] != 0.0 || dh.d[k] != 0.0;
    let mut present = [0usize; 3];
    let mut n = 0;
    for k in bodies.into_iter().filter(|&k| exists(k)) {
        present[n] = k;
        n += 1;
    }
    match n {
        0 => (0.0, 0.0),
        1 => {
            let l = dh.segment_length(present[0]);
            (l, l)
        }
        2 if present[1] == present[0] + 1 => {
            // |R_x(−α_{k+1})·r_k + R_z(q_{k+1})·r_{k+1}| with R_x(−α_{k+1})·r_k = [a_{k+1}, 0, d_{k+1}].
            let k = present[0];
            let r = dh.segment_vector(k + 1);
            let (rho_c, rho_w) = (dh.a[k].abs(), r.x.hypot(r.y));
            let axial = dh.d[k] + r.z;
            ((rho_c - rho_w).hypot(axial), (rho_c + rho_w).hypot(axial))
        }
        _ => {
            let lengths = present[..n].iter().map(|&k| dh.segment_length(k));
            let (sum, max) = lengths.fold((0.0, 0.0_f64), |(s, m), l| (s + l, m.max(l)));
            ((2.0 * max - sum).max(0.0), sum)
        }
    }
}

/// Structural part and bound of the rest of `(B − O_2)·z_6 = Σ_{l=3..6} (a_l x_{l−1} + d_l z_l)·z_6`
/// (m): a term with `z_l = z_6` contributes `d_l` (and `x_{l−1} ⟂ z_l`), one with `z_l ⟂ z_6` at
/// most `|a_l|` (none if `z_{l−1} = z_6`), any other at most `√(a_l² + d_l²)`.
fn projection_bounds(dh: &LegDh) -> (f64, f64) {
    // relation[j] = relation of z_j to z_6, j = 2..6 (1-based joint numbers).
    let mut relation = [AxisRelation::Free; 7];
    relation[6] = AxisRelation::Parallel;
    for j in (2..6).rev() {
        // z_j → z_{j+1} turns by α_{j+1} about x_j.
        let alpha = dh.alpha[j];
        relation[j] = if alpha == 0.0 {
            relation[j + 1]
        } else if alpha == FRAC_PI_2 && relation[j + 1] == AxisRelation::Parallel {
            AxisRelation::Perpendicular
        } else {
            AxisRelation::Free
        };
    }
    let (mut centre, mut slack) = (0.0, 0.0);
    for l in 3..=6 {
        let (a, d) = (dh.a[l - 1], dh.d[l - 1]);
        let previous_parallel = relation[l - 1] == AxisRelation::Parallel;
        match relation[l] {
            AxisRelation::Parallel => centre += d,
            AxisRelation::Perpendicular if !previous_parallel => slack += a.abs(),
            AxisRelation::Perpendicular => {}
            AxisRelation::Free if previous_parallel => slack += d.abs(),
            AxisRelation::Free => slack += a.hypot(d),
        }
    }
    (centre, slack)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::leg_fk::{LegFrames, leg_fk};
    use crate::math::SplitMix64;
    use crate::robot::LegChain;

    /// A random table of `chain`: lengths in `[−1, 1]`·`scale`, free angles in `[0, π/2]`.
    fn random_leg(chain: LegChain, rng: &mut SplitMix64, scale: f64) -> LegDh {
        let pkin: Vec<f64> = chain
            .pkin()
            .iter()
            .map(|p| match p.kind {
                crate::robot::DhKind::Alpha => rng.uniform(0.0, FRAC_PI_2),
                _ if p.joint == 1 => 0.0,
                _ => scale * rng.uniform(-1.0, 1.0),
            })
            .collect();
        chain.mdh(&pkin)
    }

    fn pose_of(dh: &LegDh, q: &[f64; 6]) -> Pose {
        let mut f = LegFrames::default();
        leg_fk(dh, q, &mut f);
        Pose::new(f.rot[6], f.pos[6])
    }

    #[test]
    fn reachable_poses_are_never_excluded() {
        // Soundness: every pose of frame 6, also moved by the IK tolerances, passes all conditions.
        let mut rng = SplitMix64::new(17);
        for chain in LegChain::ALL {
            for n in 0..400 {
                let scale = [0.01, 0.5, 6.0][n % 3];
                let dh = random_leg(chain, &mut rng, scale);
                let reach = LegReach::new(&dh);
                let q: [f64; 6] = std::array::from_fn(|_| rng.uniform(-4.0, 4.0));
                let mut target = pose_of(&dh, &q);
                assert!(!reach.excludes(&target), "{chain} {dh:?} {q:?}");
                target.pos += Vector3::new(1e-9, -1e-9, 1e-9);
                target.rot = crate::math::rot_xyz(&Vector3::new(1e-9, 1e-9, -1e-9)) * target.rot;
                assert!(!reach.excludes(&target), "{chain} {dh:?} {q:?} perturbed");
            }
        }
    }

    #[test]
    fn excluded_targets_defeat_newton_from_every_start() {
        // Random targets near the workspace boundary: whenever a condition fires, the leg IK fails
        // from zeros and from 30 random starts; the conditions fire on a good share of them.
        use crate::kinematics::leg_ik::{LEG_IK_MAX_ITER, leg_ik};
        let mut rng = SplitMix64::new(23);
        for chain in LegChain::ALL {
            let mut excluded = 0;
            for _ in 0..60 {
                let dh = random_leg(chain, &mut rng, 1.0);
                let reach = LegReach::new(&dh);
                let q: [f64; 6] = std::array::from_fn(|_| rng.uniform(-4.0, 4.0));
                let mut target = pose_of(&dh, &q);
                target.pos *= rng.uniform(0.5, 2.0);
                target.rot =
                    crate::math::rot_xyz(&Vector3::new(rng.uniform(-1.0, 1.0), 0.3, 0.0)) * target.rot;
                if !reach.excludes(&target) {
                    continue;
                }
                excluded += 1;
                let mut f = LegFrames::default();
                for s in 0..=30 {
                    let q0 = if s == 0 { [0.0; 6] } else { std::array::from_fn(|_| rng.uniform(-3.2, 3.2)) };
                    assert!(leg_ik(&dh, &target, &q0, LEG_IK_MAX_ITER, &mut f).is_err(), "{chain} {dh:?}");
                }
            }
            assert!(excluded >= 10, "{chain}: {excluded} of 60 excluded");
        }
    }

    #[test]
    fn middle_interval_covers_the_sampled_distances() {
        // The interval contains |O_5 − O_2| of every configuration, and for one segment or a
        // consecutive pair its ends are attained.
        let mut rng = SplitMix64::new(5);
        for chain in LegChain::ALL {
            let dh = random_leg(chain, &mut rng, 1.0);
            let (lo, hi) = middle_interval(&dh);
            let (mut seen_lo, mut seen_hi) = (f64::INFINITY, 0.0_f64);
            for _ in 0..4000 {
                let q: [f64; 6] = std::array::from_fn(|_| rng.uniform(-4.0, 4.0));
                let mut f = LegFrames::default();
                leg_fk(&dh, &q, &mut f);
                let l = (f.pos[5] - f.pos[2]).norm();
                assert!(l >= lo - 1e-12 && l <= hi + 1e-12, "{chain}: {l} outside [{lo}, {hi}]");
                seen_lo = seen_lo.min(l);
                seen_hi = seen_hi.max(l);
            }
            if chain != LegChain::Rruu {
                assert!(seen_lo - lo < 0.02 * hi && hi - seen_hi < 0.02 * hi, "{chain}: tight");
            }
        }
    }

    #[test]
    fn axial_range_covers_the_sampled_values() {
        // (O_6 − O_2)·z_2 of every configuration lies in the range, which is attained for 6-RRRS.
        let mut rng = SplitMix64::new(9);
        for chain in LegChain::ALL {
            let dh = random_leg(chain, &mut rng, 1.0);
            let (lo, hi) = axial_range(&dh);
            let (mut seen_lo, mut seen_hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for _ in 0..4000 {
                let q: [f64; 6] = std::array::from_fn(|_| rng.uniform(-4.0, 4.0));
                let mut f = LegFrames::default();
                leg_fk(&dh, &q, &mut f);
                let h = (f.pos[6] - f.pos[2]).dot(&f.axis(2));
                assert!(h >= lo - 1e-12 && h <= hi + 1e-12, "{chain}: {h} outside [{lo}, {hi}]");
                seen_lo = seen_lo.min(h);
                seen_hi = seen_hi.max(h);
            }
            if chain == LegChain::Rrrs {
                assert!(seen_lo - lo < 0.01 * (hi - lo) && hi - seen_hi < 0.01 * (hi - lo), "tight");
            }
        }
    }

    #[test]
    fn targets_beyond_reach_are_excluded() {
        // RUS: B must lie at the rod length from the crank circle.
        let dh = LegChain::Rus.mdh(&[0.3, 0.8, 0.4, 0.6, 0.0, 0.05, 0.1]);
        let reach = LegReach::new(&dh);
        let rod = dh.segment_length(3);
        let crank = reach.crank;
        // A point straight above the crank circle's rim: its distance to the circle is the height.
        let rim = crank.centre + Vector3::new(crank.radius, 0.0, 0.0);
        let above = Pose::new(nalgebra::Matrix3::identity(), rim + Vector3::new(0.0, 0.0, rod + 1e-6));
        assert!(reach.excludes(&above));
        // Closer than the rod to every crank point: |B − O_2| < L_3 for all q_1.
        let inside = Pose::new(nalgebra::Matrix3::identity(), rim + Vector3::new(0.0, 0.0, 0.5 * rod));
        assert!(reach.excludes(&inside));
        // A pose of the leg itself.
        assert!(!reach.excludes(&pose_of(&dh, &[0.3, -1.2, 0.4, 2.0, 0.7, -0.5])));
        // Farther than the reach in any direction, and non-finite targets.
        let far = Pose::new(nalgebra::Matrix3::identity(), Vector3::new(0.0, 3.0 * dh.reach(), 0.0));
        assert!(reach.excludes(&far));
        let nan = Pose::new(nalgebra::Matrix3::identity(), Vector3::new(f64::NAN, 0.0, 0.0));
        assert!(!reach.excludes(&nan));
    }

    #[test]
    fn projection_bounds_follow_the_axis_structure() {
        // RURU: z_3 = z_4 = z_5 ⟂ z_6, so (B − O_2)·z_6 = a_4 x_3·z_6 + a_5 x_4·z_6.
        let dh = LegChain::Ruru.mdh(&[0.2, 0.3, 0.4, 0.5, 0.0, 0.1, 0.2, 0.3]);
        assert_eq!(projection_bounds(&dh), (0.0, 0.3 + 0.4));
        // RUUR: z_3 = z_4 ⟂ z_5 = z_6: d_6 + a_4 x_3·z_6.
        let dh = LegChain::Ruur.mdh(&[0.2, 0.3, 0.4, 0.5, 0.0, 0.1, 0.2, 0.3]);
        assert_eq!(projection_bounds(&dh), (0.3, 0.3));
        // RUS: nothing structural beyond the rod.
        let dh = LegChain::Rus.mdh(&[0.3, 0.8, 0.4, 0.6, 0.0, 0.05, 0.1]);
        assert_eq!(projection_bounds(&dh), (0.0, dh.segment_length(3)));
    }
}
