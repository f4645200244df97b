//! Exact f64 closest points between segments and between a point and a segment
//! (docs/model.md §6.3, §6.4). This is the per-pair hot path: no allocation, no panics, no NaN for
//! finite input.
//!
//! A segment is `X(s) = p + s·(q − p)`, `s ∈ [0, 1]`; a zero-length segment is a point.
//!
//! Segment–segment minimizes the convex quadratic `|r + s·d1 − t·d2|²` (`r = p1 − p2`) over the
//! unit square: `s` is the minimizer on the infinite lines, clamped to `[0, 1]`; `t` is optimal
//! for that `s`; if `t` had to be clamped, `s` is re-optimized for the clamped `t`. By convexity
//! this pair is a global minimizer over the square for every geometry, including parallel lines
//! (where any `s` is a line minimizer). The line parameter uses the cross-product form
//! `s = ((d2 × r)·n)/|n|²`, `n = d1 × d2` (Lagrange's identity turns the textbook
//! `(b f − c e)/(a e − b²)` into it): its relative error grows like `ε/sin θ` instead of `ε/sin²θ`
//! for nearly parallel segments, so the distance stays accurate to a few ulps of the geometry.
//! Divisions only happen by strictly positive values.

use nalgebra::Vector3;

/// Closest points of two segments `p1 → q1` and `p2 → q2` (docs/model.md §6.4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentClosest {
    /// Parameter of the closest point on segment 1, `c1 = p1 + s·(q1 − p1)`, `s ∈ [0, 1]`.
    pub s: f64,
    /// Parameter of the closest point on segment 2, `c2 = p2 + t·(q2 − p2)`, `t ∈ [0, 1]`.
    pub t: f64,
    /// Closest point on segment 1 (m).
    pub c1: Vector3<f64>,
    /// Closest point on segment 2 (m).
    pub c2: Vector3<f64>,
    /// Distance `|c1 − c2|` (m).
    pub distance: f64,
}

/// Clamps to `[0, 1]`; NaN maps to 0 (reachable only through overflow or non-finite input), which
/// `f64::clamp` would propagate.
#[inline(always)]
#[allow(clippy::manual_clamp)]
fn clamp01(x: f64) -> f64 {
    x.max(0.0).min(1.0)
}

/// Parameters `(s, t)` of the closest points of the segments `p1 + s·d1` and `p2 + t·d2`.
#[inline]
fn closest_parameters(d1: &Vector3<f64>, d2: &Vector3<f64>, r: &Vector3<f64>) -> (f64, f64) {
    let a = d1.dot(d1);
    let e = d2.dot(d2);
    let b = d1.dot(d2);
    let c = d1.dot(r);
    let f = d2.dot(r);
    // Minimizer on the infinite lines (0 if parallel or degenerate: any s is then optimal).
    let n = d1.cross(d2);
    let nn = n.dot(&n);
    let s_line = if nn > 0.0 { clamp01(d2.cross(r).dot(&n) / nn) } else { 0.0 };
    if e > 0.0 {
        let t_raw = (b * s_line + f) / e;
        let t = clamp01(t_raw);
        // If t left [0, 1], the optimum lies on the clamped edge: re-optimize s there.
        let s = if t != t_raw && a > 0.0 { clamp01((b * t - c) / a) } else { s_line };
        (s, t)
    } else {
        // Segment 2 is a point: project it onto segment 1.
        let s = if a > 0.0 { clamp01(-c / a) } else { 0.0 };
        (s, 0.0)
    }
}

/// Closest points of segments `p1 → q1` and `p2 → q2` with their parameters (docs/model.md §6.4).
/// Handles parallel, collinear, crossing and zero-length segments exactly; for parallel
/// overlapping segments (non-unique closest points) one valid pair is returned.
#[inline]
pub fn closest_points_segment_segment(
    p1: &Vector3<f64>,
    q1: &Vector3<f64>,
    p2: &Vector3<f64>,
    q2: &Vector3<f64>,
) -> SegmentClosest {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let (s, t) = closest_parameters(&d1, &d2, &r);
    let c1 = p1 + d1 * s;
    let c2 = p2 + d2 * t;
    SegmentClosest { s, t, c1, c2, distance: (c1 - c2).norm() }
}

/// Distance between segments `p1 → q1` and `p2 → q2` (m, docs/model.md §6.3); bitwise equal to
/// [`closest_points_segment_segment`]`.distance`.
#[inline]
pub fn distance_segment_segment(
    p1: &Vector3<f64>,
    q1: &Vector3<f64>,
    p2: &Vector3<f64>,
    q2: &Vector3<f64>,
) -> f64 {
    closest_points_segment_segment(p1, q1, p2, q2).distance
}

/// Parameter `t ∈ [0, 1]` and point `p + t·(q − p)` of segment `p → q` closest to `x`
/// (docs/model.md §6.3, capsule–sphere).
#[inline]
pub fn closest_point_on_segment(x: &Vector3<f64>, p: &Vector3<f64>, q: &Vector3<f64>) -> (f64, Vector3<f64>) {
    let d = q - p;
    let dd = d.dot(&d);
    let t = if dd > 0.0 { clamp01((x - p).dot(&d) / dd) } else { 0.0 };
    (t, p + d * t)
}

/// Distance from point `x` to segment `p → q` (m, docs/model.md §6.3).
#[inline]
pub fn distance_point_segment(x: &Vector3<f64>, p: &Vector3<f64>, q: &Vector3<f64>) -> f64 {
    (x - closest_point_on_segment(x, p, q).1).norm()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::SplitMix64;
    use parry3d_f64::na;
    use parry3d_f64::query::PointQuery;
    use parry3d_f64::query::details::closest_points_segment_segment_with_locations_nD;
    use parry3d_f64::shape::Segment;

    fn pt(v: &Vector3<f64>) -> na::Point3<f64> {
        na::Point3::new(v.x, v.y, v.z)
    }

    fn from_pt(p: &na::Point3<f64>) -> Vector3<f64> {
        Vector3::new(p.x, p.y, p.z)
    }

    /// Distance and closest points of the parry3d-f64 segment routine (test oracle).
    fn parry_distance(p1: &Vector3<f64>, q1: &Vector3<f64>, p2: &Vector3<f64>, q2: &Vector3<f64>) -> f64 {
        let (a1, b1, a2, b2) = (pt(p1), pt(q1), pt(p2), pt(q2));
        let (l1, l2) = closest_points_segment_segment_with_locations_nD((&a1, &b1), (&a2, &b2));
        let c1 = Segment::new(a1, b1).point_at(&l1);
        let c2 = Segment::new(a2, b2).point_at(&l2);
        (from_pt(&c1) - from_pt(&c2)).norm()
    }

    fn uniform_vec(rng: &mut SplitMix64, lo: f64, hi: f64) -> Vector3<f64> {
        Vector3::new(rng.uniform(lo, hi), rng.uniform(lo, hi), rng.uniform(lo, hi))
    }

    /// Checks the invariants of a result: parameters in range, points on their segments at the
    /// reported distance, and no point pair on a fine grid closer than the result.
    fn check_consistent(
        p1: &Vector3<f64>,
        q1: &Vector3<f64>,
        p2: &Vector3<f64>,
        q2: &Vector3<f64>,
        r: &SegmentClosest,
    ) {
        assert!((0.0..=1.0).contains(&r.s) && (0.0..=1.0).contains(&r.t), "{r:?}");
        assert!((r.c1 - (p1 + (q1 - p1) * r.s)).norm() < 1e-15);
        assert!((r.c2 - (p2 + (q2 - p2) * r.t)).norm() < 1e-15);
        assert!(((r.c1 - r.c2).norm() - r.distance).abs() < 1e-15);
        assert_eq!(r.distance, distance_segment_segment(p1, q1, p2, q2));
        // c2 is the closest point of segment 2 to c1 and vice versa (first-order optimality).
        assert!(distance_point_segment(&r.c1, p2, q2) >= r.distance - 1e-13);
        assert!(distance_point_segment(&r.c2, p1, q1) >= r.distance - 1e-13);
        for i in 0..=8 {
            for j in 0..=8 {
                let x = p1 + (q1 - p1) * (i as f64 / 8.0);
                let y = p2 + (q2 - p2) * (j as f64 / 8.0);
                assert!((x - y).norm() >= r.distance - 1e-13);
            }
        }
    }

    fn check_against_parry(p1: &Vector3<f64>, q1: &Vector3<f64>, p2: &Vector3<f64>, q2: &Vector3<f64>) {
        let r = closest_points_segment_segment(p1, q1, p2, q2);
        let oracle = parry_distance(p1, q1, p2, q2);
        assert!((r.distance - oracle).abs() < 1e-12, "{p1} {q1} {p2} {q2}: {} vs {oracle}", r.distance);
        check_consistent(p1, q1, p2, q2, &r);
        // Symmetric in the segment order and in the direction of each segment.
        let swapped = closest_points_segment_segment(p2, q2, p1, q1);
        assert!((swapped.distance - r.distance).abs() < 1e-14);
        let reversed = closest_points_segment_segment(q1, p1, q2, p2);
        assert!((reversed.distance - r.distance).abs() < 1e-14);
    }

    #[test]
    fn random_pairs_match_parry() {
        let mut rng = SplitMix64::new(11);
        for _ in 0..3000 {
            let (p1, q1) = (uniform_vec(&mut rng, -1.0, 1.0), uniform_vec(&mut rng, -1.0, 1.0));
            let (p2, q2) = (uniform_vec(&mut rng, -1.0, 1.0), uniform_vec(&mut rng, -1.0, 1.0));
            check_against_parry(&p1, &q1, &p2, &q2);
        }
    }

    #[test]
    fn parallel_collinear_and_degenerate_pairs_match_parry() {
        let mut rng = SplitMix64::new(12);
        // Exactly representable direction ratios keep the segments parallel up to rounding.
        let ratios = [1.0, -1.0, 0.5, -2.0, 0.25];
        for k in 0..2000 {
            let p1 = uniform_vec(&mut rng, -1.0, 1.0);
            let d = uniform_vec(&mut rng, -1.0, 1.0);
            let q1 = p1 + d;
            let ratio = ratios[k % ratios.len()];
            let (p2, q2) = match k % 5 {
                // Parallel with a random offset (overlapping or not).
                0 => {
                    let p2 = uniform_vec(&mut rng, -1.0, 1.0);
                    (p2, p2 + d * ratio)
                }
                // Collinear: on the same line, shifted along it.
                1 => {
                    let p2 = p1 + d * rng.uniform(-1.5, 1.5);
                    (p2, p2 + d * ratio)
                }
                // Segment 2 is a point.
                2 => {
                    let p2 = uniform_vec(&mut rng, -1.0, 1.0);
                    (p2, p2)
                }
                // Crossing: both pass through a common point.
                3 => {
                    let x = p1 + d * rng.uniform(0.0, 1.0);
                    let e = uniform_vec(&mut rng, -1.0, 1.0);
                    let u = rng.uniform(0.0, 1.0);
                    (x - e * u, x + e * (1.0 - u))
                }
                // Shared endpoint.
                _ => (q1, uniform_vec(&mut rng, -1.0, 1.0)),
            };
            check_against_parry(&p1, &q1, &p2, &q2);
            // Segment 1 a point as well.
            check_against_parry(&p1, &p1, &p2, &q2);
        }
        // Both points, and identical segments.
        let (a, b) = (Vector3::new(0.1, 0.2, 0.3), Vector3::new(-0.4, 0.5, 0.9));
        check_against_parry(&a, &a, &b, &b);
        check_against_parry(&a, &b, &a, &b);
        check_against_parry(&a, &a, &a, &a);
    }

    #[test]
    fn crossing_segments_have_zero_distance() {
        let mut rng = SplitMix64::new(13);
        for _ in 0..500 {
            let x = uniform_vec(&mut rng, -1.0, 1.0);
            let (d1, d2) = (uniform_vec(&mut rng, -1.0, 1.0), uniform_vec(&mut rng, -1.0, 1.0));
            let (u, v) = (rng.uniform(0.05, 0.95), rng.uniform(0.05, 0.95));
            let r = closest_points_segment_segment(
                &(x - d1 * u),
                &(x + d1 * (1.0 - u)),
                &(x - d2 * v),
                &(x + d2 * (1.0 - v)),
            );
            assert!(r.distance < 1e-14, "{}", r.distance);
            assert!((r.c1 - x).norm() < 1e-9 && (r.s - u).abs() < 1e-8, "{r:?}");
        }
    }

    #[test]
    fn nearly_parallel_crossing_segments_stay_accurate() {
        // Lines crossing at the origin under angles down to 1e-9 rad: the cross-product form of the
        // line parameter keeps the distance at rounding level (the textbook form loses ~ε/θ).
        for k in 1..=9 {
            let theta = 10f64.powi(-k);
            let (st, ct) = theta.sin_cos();
            let d2 = Vector3::new(ct, st, 0.0);
            let r = closest_points_segment_segment(
                &Vector3::new(-0.3, 0.0, 0.0),
                &Vector3::new(0.7, 0.0, 0.0),
                &(d2 * -0.6),
                &(d2 * 0.4),
            );
            assert!(r.distance < 1e-15, "theta {theta}: {}", r.distance);
        }
        // The same under a generic rotation (endpoints rounded off the common plane by ~1e-16).
        let rot = crate::math::rot_xyz(&Vector3::new(0.3, -0.7, 1.1));
        for k in 1..=9 {
            let theta = 10f64.powi(-k);
            let (st, ct) = theta.sin_cos();
            let d2 = Vector3::new(ct, st, 0.0);
            let r = closest_points_segment_segment(
                &(rot * Vector3::new(-0.3, 0.0, 0.0)),
                &(rot * Vector3::new(0.7, 0.0, 0.0)),
                &(rot * (d2 * -0.6)),
                &(rot * (d2 * 0.4)),
            );
            assert!(r.distance < 1e-15, "rotated, theta {theta}: {}", r.distance);
        }
        // Parallel at offset h with overlap: distance h, both points inside the overlap.
        let h = 1e-3;
        let r = closest_points_segment_segment(
            &Vector3::zeros(),
            &Vector3::new(1.0, 0.0, 0.0),
            &Vector3::new(0.5, h, 0.0),
            &Vector3::new(2.0, h, 0.0),
        );
        assert!((r.distance - h).abs() < 1e-16);
        assert!(r.c1.x >= 0.5 - 1e-15 && r.c1.x <= 1.0 && (r.c1.x - r.c2.x).abs() < 1e-15);
        // Parallel without overlap: the facing end points.
        let r = closest_points_segment_segment(
            &Vector3::zeros(),
            &Vector3::new(1.0, 0.0, 0.0),
            &Vector3::new(3.0, h, 0.0),
            &Vector3::new(2.0, h, 0.0),
        );
        assert_eq!((r.s, r.t), (1.0, 1.0));
        assert!((r.distance - (1.0 + h * h).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn tiny_and_huge_scales_do_not_produce_nan() {
        let z = Vector3::zeros();
        let tiny = Vector3::new(1e-300, 0.0, 0.0);
        let sub = Vector3::new(5e-324, 5e-324, 0.0);
        let far = Vector3::new(1e150, -1e150, 1e150);
        let one = Vector3::new(1.0, 0.0, 0.0);
        for (p1, q1, p2, q2) in
            [(&z, &tiny, &z, &sub), (&z, &sub, &one, &far), (&z, &one, &z, &sub), (&far, &one, &z, &tiny)]
        {
            let r = closest_points_segment_segment(p1, q1, p2, q2);
            assert!(r.s.is_finite() && r.t.is_finite() && r.distance.is_finite(), "{r:?}");
            assert!(distance_point_segment(p1, p2, q2).is_finite());
        }
        // NaN input propagates into the distance without panicking.
        let nan = Vector3::new(f64::NAN, 0.0, 0.0);
        assert!(distance_segment_segment(&nan, &one, &z, &one).is_nan());
    }

    #[test]
    fn point_segment_matches_parry() {
        let mut rng = SplitMix64::new(14);
        for k in 0..2000 {
            let p = uniform_vec(&mut rng, -1.0, 1.0);
            let q = if k % 10 == 0 { p } else { uniform_vec(&mut rng, -1.0, 1.0) };
            let x = uniform_vec(&mut rng, -1.5, 1.5);
            let (t, c) = closest_point_on_segment(&x, &p, &q);
            assert!((0.0..=1.0).contains(&t) && (c - (p + (q - p) * t)).norm() < 1e-15);
            let d = distance_point_segment(&x, &p, &q);
            assert!(((x - c).norm() - d).abs() < 1e-15);
            let oracle = Segment::new(pt(&p), pt(&q)).distance_to_local_point(&pt(&x), true);
            assert!((d - oracle).abs() < 1e-12, "{d} vs {oracle}");
            // Equals the segment–segment routine with a zero-length second segment.
            assert!((distance_segment_segment(&p, &q, &x, &x) - d).abs() < 1e-15);
        }
    }
}
