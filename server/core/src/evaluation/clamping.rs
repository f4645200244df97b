//! Clamping angle f2 (docs/model.md §5.3): the smallest angle at a passive joint point between the two
//! link segments meeting there (π = straight, 0 = folded), over legs and samples.
//!
//! The clamping distance f3 is a collision-module measure; its normalization is
//! [`super::objectives::normalize`].

use std::f64::consts::PI;

use nalgebra::Vector3;

use crate::robot::LegDh;

/// f2 when no eligible joint point lies in the interaction space (rad, docs/model.md §5.3).
pub const F2_NO_POINT: f64 = PI;

/// Joint angle `θ = acos(clamp(−l1·l2/(‖l1‖‖l2‖), −1, 1))` (rad) at `point` with `l1 = point − prev`,
/// `l2 = next − point`: π for a straight chain, 0 for a fully folded one. NaN for coincident points.
#[inline]
pub fn clamping_angle(prev: &Vector3<f64>, point: &Vector3<f64>, next: &Vector3<f64>) -> f64 {
    let l1 = point - prev;
    let l2 = next - point;
    (-l1.dot(&l2) / (l1.norm() * l2.norm())).clamp(-1.0, 1.0).acos()
}

/// The f2 joint points of one leg: every distinct joint point except `A_i` (actuated joint) and
/// `B_i` (platform coupling), as frame indices `[previous, point, next]` of consecutive distinct
/// points (docs/model.md §1.2, §5.3). Generic legs: RUS O2; RRRS O2, O3; RURU, RUUR O2, O4; RRUU O2, O3.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ClampingJoints {
    triples: [[usize; 3]; 5],
    len: usize,
}

impl ClampingJoints {
    /// The eligible points of a leg with MDH table `dh` (from [`LegDh::distinct_points`], so merged
    /// points of zero-length segments count once).
    pub fn new(dh: &LegDh) -> Self {
        let (idx, n) = dh.distinct_points();
        let mut triples = [[0; 3]; 5];
        let len = n.saturating_sub(2);
        for (t, w) in triples.iter_mut().zip(idx[..n].windows(3)) {
            *t = [w[0], w[1], w[2]];
        }
        Self { triples, len }
    }

    /// `[previous, point, next]` frame indices, in chain order.
    pub fn triples(&self) -> &[[usize; 3]] {
        &self.triples[..self.len]
    }

    /// Number of eligible points.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the leg has no eligible point.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Smallest [`clamping_angle`] (rad) over the eligible points for which `inside(point)` holds
    /// (interaction-space test), `None` if there is none. `points` = frame origins `O_0..O_6` of the
    /// leg in the frame `inside` expects (angles are frame-invariant). A NaN angle is returned as NaN.
    pub fn min_angle(
        &self,
        points: &[Vector3<f64>; 7],
        mut inside: impl FnMut(&Vector3<f64>) -> bool,
    ) -> Option<f64> {
        let mut min: Option<f64> = None;
        for &[a, b, c] in self.triples() {
            if !inside(&points[b]) {
                continue;
            }
            let theta = clamping_angle(&points[a], &points[b], &points[c]);
            min = Some(match min {
                Some(m) if m.is_nan() || m <= theta => m,
                _ => theta,
            });
        }
        min
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{LegFrames, leg_fk};
    use crate::robot::{DhKind, LegChain};

    fn generic(chain: LegChain) -> LegDh {
        let pkin: Vec<f64> = chain
            .pkin()
            .iter()
            .enumerate()
            .map(|(i, q)| if q.kind == DhKind::D && q.joint == 1 { 0.0 } else { 0.2 + 0.03 * i as f64 })
            .collect();
        chain.mdh(&pkin)
    }

    #[test]
    fn eligible_points_per_chain() {
        let expect: [&[usize]; 5] = [&[2], &[2, 3], &[2, 4], &[2, 4], &[2, 3]];
        for (chain, want) in LegChain::ALL.into_iter().zip(expect) {
            let j = ClampingJoints::new(&generic(chain));
            let points: Vec<usize> = j.triples().iter().map(|t| t[1]).collect();
            assert_eq!(points, want, "{chain}");
            assert_eq!(j.len(), want.len());
            // Neighbours are the adjacent distinct points: A = O_0 first, B last.
            assert_eq!(j.triples()[0][0], 0);
            let (idx, n) = generic(chain).distinct_points();
            assert_eq!(j.triples()[j.len() - 1][2], idx[n - 1]);
        }
        // 6-RRRS with a zero-length middle segment: O3 merges into O2, only O2 is left.
        let mut dh = generic(LegChain::Rrrs);
        dh.a[2] = 0.0;
        dh.d[2] = 0.0;
        let j = ClampingJoints::new(&dh);
        assert_eq!(j.triples(), [[0, 2, 4]]);
        assert!(!j.is_empty());
    }

    #[test]
    fn straight_right_and_folded() {
        let (a, b) = (Vector3::new(0.1, -0.2, 0.0), Vector3::new(0.1, -0.2, 0.3));
        assert_eq!(clamping_angle(&a, &b, &Vector3::new(0.1, -0.2, 0.7)), PI, "straight = 180° exactly");
        assert_eq!(clamping_angle(&a, &b, &Vector3::new(0.1, -0.2, 0.1)), 0.0, "folded = 0°");
        let right = clamping_angle(&a, &b, &Vector3::new(0.6, -0.2, 0.3));
        assert!((right - PI / 2.0).abs() < 1e-15);
        let obtuse = clamping_angle(&Vector3::zeros(), &Vector3::x(), &Vector3::new(2.0, 1.0, 0.0));
        assert!((obtuse - 0.75 * PI).abs() < 1e-15);
        assert!(clamping_angle(&a, &a, &b).is_nan());
    }

    #[test]
    fn minimum_over_points_inside() {
        let dh = generic(LegChain::Rrrs);
        let mut f = LegFrames::default();
        leg_fk(&dh, &[0.3, -1.0, 1.4, 0.2, 0.5, -0.3], &mut f);
        let j = ClampingJoints::new(&dh);
        let t2 = clamping_angle(&f.pos[0], &f.pos[2], &f.pos[3]);
        let t3 = clamping_angle(&f.pos[2], &f.pos[3], &f.pos[4]);
        assert_eq!(j.min_angle(&f.pos, |_| true), Some(t2.min(t3)));
        let o3 = f.pos[3];
        assert_eq!(j.min_angle(&f.pos, |p| *p == o3), Some(t3));
        assert_eq!(j.min_angle(&f.pos, |_| false), None);
        let mut bad = f.pos;
        bad[3] = bad[2];
        assert!(j.min_angle(&bad, |_| true).unwrap().is_nan());
    }
}
