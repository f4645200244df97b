//! Per-configuration evaluation of a [`CollisionModel`] (docs/model.md §6.3, §5.3 f3) and the
//! accumulators used over samples. Nothing here allocates: scratch is on the stack (≤ 2 KiB) or
//! in caller buffers.

use nalgebra::Vector3;

use super::bodies::{CollisionPoints, F3_PLATFORM_CLEARANCE};
use super::pairs::{CollisionModel, MAX_BODIES, MAX_LEG_LINKS, Pair};
use super::segment::{SegmentClosest, closest_points_segment_segment, distance_segment_segment};

/// Pairs with a distance range below this over a trajectory are "constant" and dropped from the
/// distance objectives (m, docs/model.md §5.3, §6.2).
pub const CONSTANT_PAIR_TOLERANCE: f64 = 1e-10;

/// Safety margin of the bounding-sphere pre-test (m): it only skips pairs that provably neither
/// collide nor lower the minimum distance, with room for rounding.
const PRETEST_MARGIN: f64 = 1e-9;

/// Self-collision result of one configuration (docs/model.md §6.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollisionSample {
    /// `Σ d/(−(r₁ + r₂))` over the colliding pairs (`d < 0`), dimensionless.
    pub penetration: f64,
    /// Number of colliding pairs.
    pub colliding: usize,
    /// Smallest `d` over all pairs (m); `+∞` without pairs.
    pub min_distance: f64,
    /// Index (into [`CollisionModel::pairs`]) of the first pair attaining `min_distance`.
    pub min_pair: Option<usize>,
    /// False if some pair distance was NaN (non-finite configuration).
    pub finite: bool,
}

impl CollisionSample {
    /// The sample before any pair: nothing colliding, `min_distance = +∞`, finite.
    pub const EMPTY: Self =
        Self { penetration: 0.0, colliding: 0, min_distance: f64::INFINITY, min_pair: None, finite: true };

    /// Adds pair `k` (index into [`CollisionModel::pairs`], pairs added in ascending order) with
    /// distance `d` (m) and radius sum `radius_sum` (m).
    #[inline]
    pub fn add_pair(&mut self, k: usize, d: f64, radius_sum: f64) {
        if d < 0.0 {
            self.penetration += d / -radius_sum;
            self.colliding += 1;
        }
        if d < self.min_distance {
            self.min_distance = d;
            self.min_pair = Some(k);
        }
        self.finite &= !d.is_nan();
    }

    /// Whether some pair collides.
    #[inline]
    pub fn collides(&self) -> bool {
        self.colliding > 0
    }
}

/// Bounding sphere of a body axis `p → q` for the pair pre-test of
/// [`CollisionModel::self_collision`]: a pair's `d ≥ |c₁ − c₂| − h₁ − h₂ − (r₁ + r₂)`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AxisSphere {
    /// Midpoint of the axis (m, frame 0).
    pub centre: Vector3<f64>,
    /// Half the axis length (m).
    pub half: f64,
}

impl AxisSphere {
    /// The sphere of the axis `p → q`.
    #[inline]
    pub fn of(p: &Vector3<f64>, q: &Vector3<f64>) -> Self {
        Self { centre: (p + q) * 0.5, half: 0.5 * (q - p).norm() }
    }

    /// Whether a pair of this body and `other` with radius sum `radius_sum` (m) certainly has a
    /// distance `d > max(bound, 0)` (m): it then neither collides nor lowers a minimum `bound`.
    #[inline]
    pub fn pair_beyond(&self, other: &Self, radius_sum: f64, bound: f64) -> bool {
        let reach = self.half + other.half + radius_sum + bound.max(0.0) + PRETEST_MARGIN;
        (self.centre - other.centre).norm_squared() > reach * reach
    }
}

/// f3 data of one inter-leg pair in one configuration (docs/model.md §5.3): closest axis points of the
/// two link capsules (each leg's last segment shortened at the platform end) and
/// `d = ‖c1 − c2‖ − 2r_c`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct F3Distance {
    /// Closest point on the axis of the pair's first capsule (m, frame 0).
    pub c1: Vector3<f64>,
    /// Closest point on the axis of the pair's second capsule (m, frame 0).
    pub c2: Vector3<f64>,
    /// `‖c1 − c2‖ − 2r_c` (m).
    pub distance: f64,
}

impl CollisionModel {
    /// Closest axis points of pair `pair` in configuration `points` (docs/model.md §6.3).
    #[inline]
    pub fn pair_closest(&self, pair: &Pair, points: &CollisionPoints) -> SegmentClosest {
        let (p1, q1) = self.bodies[pair.first as usize].axis(points);
        let (p2, q2) = self.bodies[pair.second as usize].axis(points);
        closest_points_segment_segment(p1, q1, p2, q2)
    }

    /// Distance `d = dist(axis₁, axis₂) − (r₁ + r₂)` of pair `pair` (m, docs/model.md §6.3); spheres
    /// are zero-length axes, so capsule–sphere is point–segment and sphere–sphere centre–centre.
    #[inline]
    pub fn pair_distance(&self, pair: &Pair, points: &CollisionPoints) -> f64 {
        let (p1, q1) = self.bodies[pair.first as usize].axis(points);
        let (p2, q2) = self.bodies[pair.second as usize].axis(points);
        distance_segment_segment(p1, q1, p2, q2) - pair.radius_sum
    }

    /// (a) Self-collision of one configuration (docs/model.md §6.3): penetration sum for the measure,
    /// colliding count and minimum distance over all pairs. A bounding-sphere pre-test skips
    /// pairs that can neither collide nor lower the minimum; the result is identical to
    /// evaluating every pair in order.
    pub fn self_collision(&self, points: &CollisionPoints) -> CollisionSample {
        let mut spheres = [AxisSphere::default(); MAX_BODIES];
        self.axis_spheres(points, &mut spheres);
        let mut out = CollisionSample::EMPTY;
        for (k, pair) in self.pairs.iter().enumerate() {
            let (i, j) = (pair.first as usize, pair.second as usize);
            if spheres[i].pair_beyond(&spheres[j], pair.radius_sum, out.min_distance) {
                continue;
            }
            out.add_pair(k, self.pair_distance(pair, points), pair.radius_sum);
        }
        out
    }

    /// The [`AxisSphere`] of every body in configuration `points` into `out[..bodies().len()]`.
    #[inline]
    pub fn axis_spheres(&self, points: &CollisionPoints, out: &mut [AxisSphere; MAX_BODIES]) {
        for (sphere, body) in out.iter_mut().zip(&self.bodies) {
            let (p, q) = body.axis(points);
            *sphere = AxisSphere::of(p, q);
        }
    }

    /// (b) Distance `d` of every pair into `out[k]` (pair order of [`Self::pairs`], m), e.g. to
    /// track distance ranges with [`DistanceRange`]. `out` should hold [`Self::n_pairs`] values;
    /// returns the number written (`min(out.len(), n_pairs)`).
    pub fn pair_distances(&self, points: &CollisionPoints, out: &mut [f64]) -> usize {
        debug_assert!(out.len() >= self.pairs.len());
        let mut n = 0;
        for (pair, d) in self.pairs.iter().zip(out.iter_mut()) {
            *d = self.pair_distance(pair, points);
            n += 1;
        }
        n
    }

    /// (c) f3 kernel of one configuration (docs/model.md §5.3): for every inter-leg pair (order of
    /// [`Self::inter_leg_pairs`]) the closest axis points and `d = ‖c1 − c2‖ − 2r_c`, each leg's
    /// last segment shortened by `min(75 mm, L)` at the platform end. The caller applies the
    /// interaction-space filter to `c1`, `c2`. Returns the number written
    /// (`min(out.len(), inter-leg pairs)`).
    pub fn f3_distances(&self, points: &CollisionPoints, out: &mut [F3Distance]) -> usize {
        debug_assert!(out.len() >= self.inter_leg.len());
        let mut axes = [(Vector3::zeros(), Vector3::zeros()); MAX_LEG_LINKS];
        for (k, body) in self.bodies[..self.n_leg_links].iter().enumerate() {
            let (p, q) = body.axis(points);
            let length = (q - p).norm();
            axes[k] = if self.last_link[k] && length > 0.0 {
                // B_i moved min(75 mm, L) toward the previous joint point.
                (*p, q + (p - q) * (F3_PLATFORM_CLEARANCE.min(length) / length))
            } else {
                (*p, *q)
            };
        }
        let mut n = 0;
        for (pair, slot) in self.pairs[self.inter_leg.clone()].iter().zip(out.iter_mut()) {
            let (p1, q1) = &axes[pair.first as usize];
            let (p2, q2) = &axes[pair.second as usize];
            let r = closest_points_segment_segment(p1, q1, p2, q2);
            *slot = F3Distance { c1: r.c1, c2: r.c2, distance: r.distance - pair.radius_sum };
            n += 1;
        }
        n
    }
}

/// `c = Σ penetration / (N_samples · N_pairs)` (docs/model.md §6.3); 0 without samples or pairs.
#[inline]
pub fn collision_measure(penetration_sum: f64, n_samples: usize, n_pairs: usize) -> f64 {
    if n_samples == 0 || n_pairs == 0 { 0.0 } else { penetration_sum / (n_samples as f64 * n_pairs as f64) }
}

/// Accumulates [`CollisionSample`]s over the checked samples (IK points or trajectory samples,
/// docs/model.md §6.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollisionMeasure {
    /// Sum of the samples' penetration sums.
    pub penetration_sum: f64,
    /// Number of samples added.
    pub samples: usize,
    /// Number of samples with at least one colliding pair.
    pub colliding_samples: usize,
    /// First added sample that collides (0-based).
    pub first_colliding_sample: Option<usize>,
    /// Smallest pair distance over all samples (m); `+∞` if none.
    pub min_distance: f64,
    /// False once a sample was non-finite.
    pub finite: bool,
}

impl Default for CollisionMeasure {
    fn default() -> Self {
        Self::new()
    }
}

impl CollisionMeasure {
    /// No samples yet.
    pub const fn new() -> Self {
        Self {
            penetration_sum: 0.0,
            samples: 0,
            colliding_samples: 0,
            first_colliding_sample: None,
            min_distance: f64::INFINITY,
            finite: true,
        }
    }

    /// Adds one configuration.
    #[inline]
    pub fn add(&mut self, sample: &CollisionSample) {
        self.add_parts(sample.penetration, sample.collides(), sample.min_distance, sample.finite);
    }

    /// Adds one configuration from the parts of its [`CollisionSample`]: penetration sum,
    /// whether some pair collides, smallest pair distance (m) and finiteness.
    #[inline]
    pub fn add_parts(&mut self, penetration: f64, collides: bool, min_distance: f64, finite: bool) {
        if collides {
            self.colliding_samples += 1;
            self.first_colliding_sample.get_or_insert(self.samples);
        }
        self.samples += 1;
        self.penetration_sum += penetration;
        self.min_distance = self.min_distance.min(min_distance);
        self.finite &= finite;
    }

    /// The measure `c` for a model with `n_pairs` pairs (docs/model.md §6.3).
    #[inline]
    pub fn value(&self, n_pairs: usize) -> f64 {
        collision_measure(self.penetration_sum, self.samples, n_pairs)
    }

    /// Whether any sample collided.
    #[inline]
    pub fn collides(&self) -> bool {
        self.colliding_samples > 0
    }
}

/// Range of one pair's distance over a trajectory (m), for dropping constant pairs
/// (docs/model.md §5.3, §6.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DistanceRange {
    /// Smallest distance seen (`+∞` if none).
    pub min: f64,
    /// Largest distance seen (`−∞` if none).
    pub max: f64,
}

impl Default for DistanceRange {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl DistanceRange {
    /// No distance seen yet.
    pub const EMPTY: Self = Self { min: f64::INFINITY, max: f64::NEG_INFINITY };

    /// Includes distance `d` (NaN is ignored).
    #[inline]
    pub fn update(&mut self, d: f64) {
        self.min = self.min.min(d);
        self.max = self.max.max(d);
    }

    /// Updates `ranges[k]` with `distances[k]` for every pair (e.g. from
    /// [`CollisionModel::pair_distances`]).
    #[inline]
    pub fn update_all(ranges: &mut [DistanceRange], distances: &[f64]) {
        for (r, &d) in ranges.iter_mut().zip(distances) {
            r.update(d);
        }
    }

    /// `max − min` (m); `−∞` if empty.
    #[inline]
    pub fn span(&self) -> f64 {
        self.max - self.min
    }

    /// Whether the pair is constant: range below [`CONSTANT_PAIR_TOLERANCE`] (or empty).
    #[inline]
    pub fn is_constant(&self) -> bool {
        let span = self.span();
        span < CONSTANT_PAIR_TOLERANCE || span.is_nan()
    }
}

/// Minimum over pairs with constant pairs dropped (docs/model.md §5.3): `items` yields per pair its
/// distance range and the value to minimize (e.g. `range.min` for `colldist`, or the minimum over
/// interaction-space samples for f3, `+∞` if never counted). Returns the smallest finite value of
/// a varying pair; if there is none, the smallest finite value of a constant pair; `None` if no
/// value is finite.
pub fn min_dropping_constant(items: impl IntoIterator<Item = (DistanceRange, f64)>) -> Option<f64> {
    let (mut varying, mut constant) = (f64::INFINITY, f64::INFINITY);
    for (range, value) in items {
        if range.is_constant() {
            constant = constant.min(value);
        } else {
            varying = varying.min(value);
        }
    }
    [varying, constant].into_iter().find(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collision::Body;
    use crate::collision::{BodyKind, CollisionConfig, PairKind};
    use crate::fixtures::case_a::case_a;
    use crate::fixtures::robots::{assemble, chain_robot, frames_of};
    use crate::math::{Pose, SplitMix64};
    use parry3d_f64::na;
    use parry3d_f64::query;
    use parry3d_f64::shape::{Ball, Capsule, Segment, Shape};

    /// Case A bodies on straight posts: A_i on a 10 m hexagon at z = 0, knee O2 = O3 at z = 5,
    /// leg end O4..O6 at z = 10, B_i above A_i, P at (0, 0, 10). No pair is closer than 2 m.
    fn posts() -> CollisionPoints {
        let mut pts = CollisionPoints::default();
        for i in 0..6 {
            let beta = std::f64::consts::TAU * i as f64 / 6.0;
            let a = Vector3::new(10.0 * beta.cos(), 10.0 * beta.sin(), 0.0);
            let z = Vector3::z();
            let o = [a, a, a + z * 5.0, a + z * 5.0, a + z * 10.0, a + z * 10.0, a + z * 10.0];
            for (j, p) in o.iter().enumerate() {
                pts.pos[CollisionPoints::leg(i, j)] = *p;
            }
            pts.pos[CollisionPoints::coupling(i)] = a + z * 10.0;
        }
        pts.pos[CollisionPoints::PLATFORM] = Vector3::new(0.0, 0.0, 10.0);
        pts.pos[CollisionPoints::EE] = Vector3::new(0.0, 0.0, 10.0);
        pts
    }

    fn brute_force(m: &CollisionModel, pts: &CollisionPoints) -> CollisionSample {
        let mut d = vec![0.0; m.n_pairs()];
        assert_eq!(m.pair_distances(pts, &mut d), m.n_pairs());
        let mut out = CollisionSample::EMPTY;
        for (k, (&dk, p)) in d.iter().zip(m.pairs()).enumerate() {
            out.add_pair(k, dk, p.radius_sum);
        }
        out
    }

    #[test]
    fn crossing_capsules_give_the_expected_measure() {
        let m = CollisionModel::build(&case_a(), &CollisionConfig::default());
        assert_eq!(m.n_pairs(), 258);
        let mut pts = posts();
        let clear = m.self_collision(&pts);
        assert_eq!((clear.colliding, clear.penetration), (0, 0.0));
        assert!(clear.min_distance > 1.9, "{}", clear.min_distance);
        // Leg 1's upper link becomes horizontal at z = 7.5 and passes leg 2's upper post at 10 mm:
        // d = 0.01 − 2·0.02 = −0.03, contribution 0.03/0.04 = 0.75.
        let a2 = pts.pos[CollisionPoints::leg(1, 0)];
        pts.pos[CollisionPoints::leg(0, 3)] = a2 + Vector3::new(-1.0, 0.01, 7.5);
        pts.pos[CollisionPoints::leg(0, 4)] = a2 + Vector3::new(1.0, 0.01, 7.5);
        let s = m.self_collision(&pts);
        assert_eq!(s.colliding, 1);
        assert!((s.penetration - 0.75).abs() < 1e-12);
        assert!((s.min_distance + 0.03).abs() < 1e-12);
        let pair = m.pairs()[s.min_pair.unwrap()];
        assert_eq!(pair.kind, PairKind::InterLeg);
        let kinds = (m.bodies()[pair.first as usize].kind, m.bodies()[pair.second as usize].kind);
        assert_eq!(kinds, (BodyKind::LegLink { leg: 0, body: 3 }, BodyKind::LegLink { leg: 1, body: 3 }));
        assert_eq!(s, brute_force(&m, &pts));
        // Over 4 samples, two colliding: c = 2·0.75/(4·258).
        let mut acc = CollisionMeasure::new();
        for sample in [clear, s, clear, s] {
            acc.add(&sample);
        }
        assert!((acc.value(m.n_pairs()) - 1.5 / (4.0 * 258.0)).abs() < 1e-15);
        assert_eq!((acc.samples, acc.colliding_samples, acc.first_colliding_sample), (4, 2, Some(1)));
        assert!((acc.min_distance + 0.03).abs() < 1e-12 && acc.finite);
        // Enlarged capsules (D = 60 mm → r = 40 mm): d = 0.01 − 0.08, contribution 0.07/0.08.
        let big = CollisionModel::build(&case_a(), &CollisionConfig::default().enlarged(0.06));
        assert!((big.self_collision(&pts).penetration - 0.875).abs() < 1e-12);
    }

    #[test]
    fn pretest_matches_brute_force_and_parry() {
        let mut rng = SplitMix64::new(21);
        let mut sphere_checked = 0;
        for name in ["6-RUS:G1P1", "6-RRRS:G5P4", "6-RUUR:G6P2:mirror"] {
            let config = CollisionConfig { platform_star: true, ..CollisionConfig::default() };
            let m = CollisionModel::build(&chain_robot(name), &config);
            // Random clouds from dense (many collisions) to sparse (few, near misses).
            for scale in [0.1, 0.3, 1.0, 3.0] {
                for _ in 0..10 {
                    let mut pts = CollisionPoints::default();
                    for p in pts.pos.iter_mut() {
                        *p = Vector3::new(
                            rng.uniform(-1.0, 1.0),
                            rng.uniform(-1.0, 1.0),
                            rng.uniform(-1.0, 1.0),
                        ) * scale;
                    }
                    let s = m.self_collision(&pts);
                    assert_eq!(s, brute_force(&m, &pts), "{name} scale {scale}");
                    assert!(scale > 0.5 || s.colliding > 0);
                    // Pair distances against parry3d-f64.
                    for p in m.pairs() {
                        let d = m.pair_distance(p, &pts);
                        let oracle = parry_pair_distance(&m, p, &pts);
                        assert!((d - oracle).abs() < 1e-12, "{name}: {d} vs {oracle}");
                        let sphere = [p.first, p.second]
                            .iter()
                            .any(|&b| m.bodies()[b as usize].kind == BodyKind::PlatformSphere);
                        sphere_checked += usize::from(sphere && d > 0.0);
                    }
                }
            }
        }
        assert!(sphere_checked > 100, "{sphere_checked}");
    }

    /// Distance of a pair from parry3d-f64: capsule–capsule through its exact segment routine
    /// (its generic GJK capsule query is only accurate to ~1e-9 m), pairs with the sphere through
    /// its ball queries.
    fn parry_pair_distance(m: &CollisionModel, pair: &Pair, pts: &CollisionPoints) -> f64 {
        let point = |v: &Vector3<f64>| na::Point3::new(v.x, v.y, v.z);
        let (b1, b2) = (m.bodies()[pair.first as usize], m.bodies()[pair.second as usize]);
        let ((p1, q1), (p2, q2)) = (b1.axis(pts), b2.axis(pts));
        if b1.start != b1.end && b2.start != b2.end {
            let (a1, e1, a2, e2) = (point(p1), point(q1), point(p2), point(q2));
            let (l1, l2) =
                query::details::closest_points_segment_segment_with_locations_nD((&a1, &e1), (&a2, &e2));
            let c1 = Segment::new(a1, e1).point_at(&l1);
            let c2 = Segment::new(a2, e2).point_at(&l2);
            return na::distance(&c1, &c2) - pair.radius_sum;
        }
        let shape = |b: &Body, p: &Vector3<f64>, q: &Vector3<f64>| -> (na::Isometry3<f64>, Box<dyn Shape>) {
            if b.start == b.end {
                (na::Isometry3::translation(p.x, p.y, p.z), Box::new(Ball::new(b.radius)))
            } else {
                (na::Isometry3::identity(), Box::new(Capsule::new(point(p), point(q), b.radius)))
            }
        };
        let ((i1, s1), (i2, s2)) = (shape(&b1, p1, q1), shape(&b2, p2, q2));
        let d = query::distance(&i1, s1.as_ref(), &i2, s2.as_ref()).unwrap();
        if d > 0.0 {
            d
        } else {
            // Overlap: parry reports 0; compare the depth through the axes instead.
            m.pair_closest(pair, pts).distance - pair.radius_sum
        }
    }

    #[test]
    fn f3_shortens_the_last_segments() {
        let m = CollisionModel::build(&case_a(), &CollisionConfig::default());
        let mut pts = posts();
        // Leg 1's upper link vertical (0,0,0) → (0,0,1); leg 2's horizontal (0.5,0,1) → (0,0,1):
        // they meet at their platform ends, f3 keeps 75 mm off both: c1 = (0,0,0.925),
        // c2 = (0.075,0,1).
        pts.pos[CollisionPoints::leg(0, 3)] = Vector3::zeros();
        pts.pos[CollisionPoints::leg(0, 4)] = Vector3::new(0.0, 0.0, 1.0);
        pts.pos[CollisionPoints::leg(1, 3)] = Vector3::new(0.5, 0.0, 1.0);
        pts.pos[CollisionPoints::leg(1, 4)] = Vector3::new(0.0, 0.0, 1.0);
        let mut out = vec![F3Distance::default(); m.inter_leg_pairs().len()];
        assert_eq!(m.f3_distances(&pts, &mut out), 60);
        let k = m
            .inter_leg_pairs()
            .iter()
            .position(|p| {
                (m.bodies()[p.first as usize].kind, m.bodies()[p.second as usize].kind)
                    == (BodyKind::LegLink { leg: 0, body: 3 }, BodyKind::LegLink { leg: 1, body: 3 })
            })
            .unwrap();
        let c1 = Vector3::new(0.0, 0.0, 0.925);
        let c2 = Vector3::new(0.075, 0.0, 1.0);
        assert!((out[k].c1 - c1).norm() < 1e-15 && (out[k].c2 - c2).norm() < 1e-15, "{:?}", out[k]);
        assert!((out[k].distance - ((c1 - c2).norm() - 0.04)).abs() < 1e-15);
        // The unshortened §6 distance of the same pair: the axes touch.
        let pair = m.inter_leg_pairs()[k];
        assert!((m.pair_distance(&pair, &pts) + 0.04).abs() < 1e-15);
        // A last link shorter than 75 mm shrinks to its start point.
        let x = Vector3::new(0.3, 0.0, 0.5);
        pts.pos[CollisionPoints::leg(2, 3)] = x;
        pts.pos[CollisionPoints::leg(2, 4)] = x + Vector3::new(0.0, 0.0, 0.05);
        m.f3_distances(&pts, &mut out);
        let short = m.inter_leg_pairs().iter().position(|p| p.first == 1 && p.second == 5).unwrap();
        assert!(
            (out[short].c2 - x).norm() < 1e-15
                && (out[short].c1 - Vector3::new(0.0, 0.0, 0.5)).norm() < 1e-15
        );
        assert!((out[short].distance - 0.26).abs() < 1e-15);
        // First capsules are not shortened: leg 1 and 2 lower posts 10 m apart.
        let lower = m.inter_leg_pairs().iter().position(|p| p.first == 0 && p.second == 2).unwrap();
        assert!((out[lower].distance - (10.0 - 0.04)).abs() < 1e-12);
    }

    #[test]
    fn f3_on_an_assembled_robot() {
        // Shortening at the real segment lengths: the shortened end lies min(75 mm, L) from B_i
        // on the last axis.
        let robot = chain_robot("6-RURU:G2P2");
        let (x, q) = assemble(&robot).expect("reachable");
        let mut pts = CollisionPoints::default();
        let t_0_p = robot.platform_pose(&Pose::from_xyz_euler(&x));
        pts.set(&robot, &frames_of(&robot, &q), &t_0_p);
        let m = CollisionModel::build(&robot, &CollisionConfig::default());
        let mut out = vec![F3Distance::default(); m.inter_leg_pairs().len()];
        m.f3_distances(&pts, &mut out);
        let l_last = robot.legs[0].segment_length(4);
        for (p, f) in m.inter_leg_pairs().iter().zip(&out) {
            let (a, b) = (m.bodies()[p.first as usize], m.bodies()[p.second as usize]);
            for (body, c) in [(a, f.c1), (b, f.c2)] {
                let (s, e) = body.axis(&pts);
                let BodyKind::LegLink { body: k, .. } = body.kind else { panic!() };
                // c lies on the axis; on the last link at least 75 mm from its platform end.
                assert!(crate::collision::distance_point_segment(&c, s, e) < 1e-12);
                if k == 4 {
                    assert!((c - e).norm() >= 0.075f64.min(l_last) - 1e-12);
                }
            }
            assert!(f.distance >= m.pair_distance(p, &pts) - 1e-12);
        }
        // A configuration of the real robot: pre-test agrees with brute force.
        assert_eq!(m.self_collision(&pts), brute_force(&m, &pts));
    }

    #[test]
    fn non_finite_points_are_flagged() {
        let m = CollisionModel::build(&case_a(), &CollisionConfig::default());
        let mut pts = posts();
        pts.pos[CollisionPoints::leg(2, 4)].x = f64::NAN;
        let s = m.self_collision(&pts);
        assert!(!s.finite);
        let mut acc = CollisionMeasure::new();
        acc.add(&s);
        assert!(!acc.finite);
    }

    #[test]
    fn ranges_drop_constant_pairs() {
        let mut r = [DistanceRange::EMPTY; 3];
        for t in 0..5 {
            DistanceRange::update_all(&mut r, &[0.2, 0.5 + 0.01 * t as f64, 0.3 + 1e-12 * t as f64]);
        }
        assert!(r[0].is_constant() && !r[1].is_constant() && r[2].is_constant());
        let items = |r: &[DistanceRange]| r.iter().map(|x| (*x, x.min)).collect::<Vec<_>>();
        assert_eq!(min_dropping_constant(items(&r)), Some(0.5));
        // All constant → the smallest constant; nothing finite → None.
        assert_eq!(min_dropping_constant(items(&[r[0], r[2]])), Some(0.2));
        assert_eq!(min_dropping_constant([(r[1], f64::INFINITY)]), None);
        assert!(DistanceRange::EMPTY.is_constant());
        assert_eq!(collision_measure(1.0, 0, 10), 0.0);
    }
}
