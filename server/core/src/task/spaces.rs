//! Task spaces (docs/model.md §4.2): shapes, the installation space with body permissions, the
//! interaction space and obstacles, with allocation-free point and body queries.
//!
//! Every shape has an exact signed distance `sd(p)` (m; < 0 inside): cuboid and cylinder as
//! 3-D/2-D boxes in their local coordinates, capsule and sphere through their core segment or
//! point. From it follow
//!
//! * inside tests (with [`INSIDE_TOLERANCE`]) and outside distances `max(sd, 0)`;
//! * penetration depths of collision bodies (§6.1) into obstacles: a sphere body
//!   `max(0, r − sd(c))` (exact for every shape), a capsule body vs a sphere or capsule
//!   obstacle `max(0, r₁ + r₂ − dist(cores))` (exact), a capsule body vs a cuboid or cylinder
//!   obstacle the deepest of its axis points sampled every ≤ [`OBSTACLE_SAMPLE_SPACING`].
//!
//! Shapes are given in the world; [`Shape::to_base`] and [`Spaces::to_base_into`] move them
//! into the base frame once per particle (`r_0 = R_W_0ᵀ(r_W − r_W_0)`), so per-sample
//! queries work on base-frame points directly.

use crate::collision::{distance_point_segment, distance_segment_segment};
use crate::memory::bytes_of;
use nalgebra::{Matrix3, Vector3};

use crate::kinematics::WorldToBase;

/// Boundary tolerance of inside tests and installation-space distances (m): points within
/// it of a face count as inside, which absorbs the rounding of points placed exactly on a
/// face (e.g. a base at the limit of its box).
pub const INSIDE_TOLERANCE: f64 = 1e-9;

/// Largest spacing of the axis samples of a capsule body tested against a cuboid or
/// cylinder obstacle (m, docs/model.md §4.2).
pub const OBSTACLE_SAMPLE_SPACING: f64 = 0.01;

/// Upper bound on the axis samples of one capsule body (guards against absurd lengths; the
/// spacing exceeds [`OBSTACLE_SAMPLE_SPACING`] only for bodies longer than 100 m).
pub const MAX_AXIS_SAMPLES: usize = 10_000;

/// Number of bodies with installation-space permissions: 0 = base, 1..6 = leg bodies.
pub const NUM_BODIES: usize = 7;

/// Why a shape is malformed.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum ShapeError {
    /// A coordinate or length is NaN or infinite.
    #[error("`{key}` must be finite")]
    NonFinite {
        /// The offending key (`min`, `corner`, `radius`, ...).
        key: &'static str,
    },
    /// A cuboid with `min[k] ≥ max[k]`.
    #[error("`min` must be smaller than `max` in every coordinate (coordinate {axis} is not)")]
    EmptyBox {
        /// 0 = x, 1 = y, 2 = z.
        axis: usize,
    },
    /// A zero edge vector or height, or a non-positive radius.
    #[error("`{key}` must be positive (non-zero), got {value}")]
    NotPositive {
        /// The offending key (`u1`, `u2`, `height`, `radius`).
        key: &'static str,
        /// Its value (length for vectors).
        value: f64,
    },
    /// The edge vectors of a cuboid are not orthogonal.
    #[error("`u1` and `u2` must be orthogonal (cos of their angle = {cos:.3e})")]
    NotOrthogonal {
        /// `u1·u2/(‖u1‖‖u2‖)`.
        cos: f64,
    },
    /// A cylinder with coincident end points.
    #[error("`p1` and `p2` of a cylinder must differ")]
    DegenerateAxis,
}

impl ShapeError {
    /// The shape key the error refers to.
    pub fn key(&self) -> &'static str {
        match self {
            Self::NonFinite { key } | Self::NotPositive { key, .. } => key,
            Self::EmptyBox { .. } => "min",
            Self::NotOrthogonal { .. } => "u2",
            Self::DegenerateAxis => "p2",
        }
    }
}

fn finite(key: &'static str, v: &Vector3<f64>) -> Result<(), ShapeError> {
    if v.iter().all(|x| x.is_finite()) { Ok(()) } else { Err(ShapeError::NonFinite { key }) }
}

fn positive(key: &'static str, value: f64) -> Result<f64, ShapeError> {
    if !value.is_finite() {
        Err(ShapeError::NonFinite { key })
    } else if value > 0.0 {
        Ok(value)
    } else {
        Err(ShapeError::NotPositive { key, value })
    }
}

/// An oriented box: centre, orthonormal edge directions and half extents (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cuboid {
    center: Vector3<f64>,
    /// Columns: unit edge directions `e1`, `e2`, `e3 = e1 × e2`.
    axes: Matrix3<f64>,
    half: Vector3<f64>,
}

impl Cuboid {
    /// Axis-aligned box `[min, max]` (m); `min < max` in every coordinate.
    pub fn from_min_max(min: Vector3<f64>, max: Vector3<f64>) -> Result<Self, ShapeError> {
        finite("min", &min)?;
        finite("max", &max)?;
        if let Some(axis) = (0..3).find(|&k| min[k] >= max[k]) {
            return Err(ShapeError::EmptyBox { axis });
        }
        Ok(Self { center: (min + max) / 2.0, axes: Matrix3::identity(), half: (max - min) / 2.0 })
    }

    /// Box spanned by the orthogonal edge vectors `u1`, `u2` from `corner` and extruded by
    /// `height` along `u1 × u2` (m, docs/model.md §4.2).
    pub fn from_corner(
        corner: Vector3<f64>,
        u1: Vector3<f64>,
        u2: Vector3<f64>,
        height: f64,
    ) -> Result<Self, ShapeError> {
        finite("corner", &corner)?;
        finite("u1", &u1)?;
        finite("u2", &u2)?;
        let (l1, l2) = (positive("u1", u1.norm())?, positive("u2", u2.norm())?);
        let height = positive("height", height)?;
        let e1 = u1 / l1;
        let cos = e1.dot(&u2) / l2;
        if cos.abs() > 1e-9 {
            return Err(ShapeError::NotOrthogonal { cos });
        }
        let e2 = (u2 / l2 - e1 * cos).normalize();
        let e3 = e1.cross(&e2);
        Ok(Self {
            center: corner + (u1 + u2 + e3 * height) / 2.0,
            axes: Matrix3::from_columns(&[e1, e2, e3]),
            half: Vector3::new(l1, l2, height) / 2.0,
        })
    }

    /// Centre (m).
    pub fn center(&self) -> &Vector3<f64> {
        &self.center
    }

    /// Unit edge directions as columns.
    pub fn axes(&self) -> &Matrix3<f64> {
        &self.axes
    }

    /// Half extents along the edge directions (m).
    pub fn half_extents(&self) -> &Vector3<f64> {
        &self.half
    }

    /// Exact signed distance (m).
    #[inline]
    pub fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        let q = self.axes.tr_mul(&(p - self.center));
        let d = q.abs() - self.half;
        d.sup(&Vector3::zeros()).norm() + d.max().min(0.0)
    }
}

/// A finite solid cylinder between the centres `p1`, `p2` of its end discs (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cylinder {
    p1: Vector3<f64>,
    p2: Vector3<f64>,
    radius: f64,
    center: Vector3<f64>,
    axis: Vector3<f64>,
    half_length: f64,
}

impl Cylinder {
    /// Cylinder of `radius` > 0 around the segment `p1 → p2` (`p1 ≠ p2`).
    pub fn new(p1: Vector3<f64>, p2: Vector3<f64>, radius: f64) -> Result<Self, ShapeError> {
        finite("p1", &p1)?;
        finite("p2", &p2)?;
        let radius = positive("radius", radius)?;
        let length = (p2 - p1).norm();
        if length == 0.0 {
            return Err(ShapeError::DegenerateAxis);
        }
        Ok(Self {
            p1,
            p2,
            radius,
            center: (p1 + p2) / 2.0,
            axis: (p2 - p1) / length,
            half_length: length / 2.0,
        })
    }

    /// Centre of the first end disc (m).
    pub fn p1(&self) -> &Vector3<f64> {
        &self.p1
    }

    /// Centre of the second end disc (m).
    pub fn p2(&self) -> &Vector3<f64> {
        &self.p2
    }

    /// Radius (m).
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Exact signed distance (m).
    #[inline]
    pub fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        let rel = p - self.center;
        let t = rel.dot(&self.axis);
        let rho = (rel - self.axis * t).norm();
        let (dr, dz) = (rho - self.radius, t.abs() - self.half_length);
        dr.max(0.0).hypot(dz.max(0.0)) + dr.max(dz).min(0.0)
    }
}

/// A capsule: all points within `radius` of the segment `p1 → p2` (m); `p1 = p2` is a sphere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Capsule {
    p1: Vector3<f64>,
    p2: Vector3<f64>,
    radius: f64,
}

impl Capsule {
    /// Capsule of `radius` > 0 around `p1 → p2`.
    pub fn new(p1: Vector3<f64>, p2: Vector3<f64>, radius: f64) -> Result<Self, ShapeError> {
        finite("p1", &p1)?;
        finite("p2", &p2)?;
        Ok(Self { p1, p2, radius: positive("radius", radius)? })
    }

    /// First end of the core segment (m).
    pub fn p1(&self) -> &Vector3<f64> {
        &self.p1
    }

    /// Second end of the core segment (m).
    pub fn p2(&self) -> &Vector3<f64> {
        &self.p2
    }

    /// Radius (m).
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Exact signed distance (m).
    #[inline]
    pub fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        distance_point_segment(p, &self.p1, &self.p2) - self.radius
    }
}

/// A ball (obstacles only, docs/model.md §4.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    center: Vector3<f64>,
    radius: f64,
}

impl Sphere {
    /// Sphere of `radius` > 0 around `center` (m).
    pub fn new(center: Vector3<f64>, radius: f64) -> Result<Self, ShapeError> {
        finite("center", &center)?;
        Ok(Self { center, radius: positive("radius", radius)? })
    }

    /// Centre (m).
    pub fn center(&self) -> &Vector3<f64> {
        &self.center
    }

    /// Radius (m).
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Exact signed distance (m).
    #[inline]
    pub fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        (p - self.center).norm() - self.radius
    }
}

/// One task shape (docs/model.md §4.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// Oriented box.
    Cuboid(Cuboid),
    /// Finite cylinder.
    Cylinder(Cylinder),
    /// Capsule.
    Capsule(Capsule),
    /// Ball (obstacles only).
    Sphere(Sphere),
}

impl Shape {
    /// The task-file name: `cuboid`, `cylinder`, `capsule`, `sphere`.
    pub fn kind_name(&self) -> &'static str {
        match self {
            Shape::Cuboid(_) => "cuboid",
            Shape::Cylinder(_) => "cylinder",
            Shape::Capsule(_) => "capsule",
            Shape::Sphere(_) => "sphere",
        }
    }

    /// Exact signed distance of a point (m): negative inside, 0 on the surface.
    #[inline]
    pub fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        match self {
            Shape::Cuboid(s) => s.signed_distance(p),
            Shape::Cylinder(s) => s.signed_distance(p),
            Shape::Capsule(s) => s.signed_distance(p),
            Shape::Sphere(s) => s.signed_distance(p),
        }
    }

    /// Whether the point lies inside or within [`INSIDE_TOLERANCE`] of the shape.
    #[inline]
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        self.signed_distance(p) <= INSIDE_TOLERANCE
    }

    /// Distance of a point outside the shape (m); 0 inside (and NaN for a NaN point).
    #[inline]
    pub fn outside_distance(&self, p: &Vector3<f64>) -> f64 {
        let d = self.signed_distance(p);
        if d > 0.0 { d } else { d * 0.0 }
    }

    /// Penetration depth of a sphere body (centre `c`, radius `r`, m) into the shape:
    /// `max(0, r − sd(c))`, exact.
    #[inline]
    pub fn sphere_penetration(&self, c: &Vector3<f64>, r: f64) -> f64 {
        (r - self.signed_distance(c)).max(0.0)
    }

    /// Penetration depth of a capsule body (core `a → b`, radius `r`, m) into the shape:
    /// exact for sphere and capsule shapes (`r₁ + r₂ − dist(cores)`); for cuboids and
    /// cylinders the deepest of the axis points sampled every ≤ [`OBSTACLE_SAMPLE_SPACING`]
    /// (ends included), after a bounding-sphere pre-test (docs/model.md §4.2).
    pub fn capsule_penetration(&self, a: &Vector3<f64>, b: &Vector3<f64>, r: f64) -> f64 {
        let depth = match self {
            Shape::Sphere(s) => s.radius + r - distance_point_segment(&s.center, a, b),
            Shape::Capsule(s) => s.radius + r - distance_segment_segment(&s.p1, &s.p2, a, b),
            Shape::Cuboid(_) | Shape::Cylinder(_) => {
                let (center, bound) = self.bounding_sphere();
                if distance_point_segment(&center, a, b) >= bound + r {
                    return 0.0;
                }
                let d = b - a;
                let n = (d.norm() / OBSTACLE_SAMPLE_SPACING).ceil();
                let n = if n >= 1.0 { (n as usize).min(MAX_AXIS_SAMPLES) } else { 1 };
                let mut depth = f64::NEG_INFINITY;
                for i in 0..=n {
                    let p = a + d * (i as f64 / n as f64);
                    depth = depth.max(r - self.signed_distance(&p));
                }
                depth
            }
        };
        depth.max(0.0)
    }

    /// A sphere enclosing the shape: `(centre, radius)` (m).
    pub fn bounding_sphere(&self) -> (Vector3<f64>, f64) {
        match self {
            Shape::Cuboid(s) => (s.center, s.half.norm()),
            Shape::Cylinder(s) => (s.center, s.half_length.hypot(s.radius)),
            Shape::Capsule(s) => ((s.p1 + s.p2) / 2.0, (s.p2 - s.p1).norm() / 2.0 + s.radius),
            Shape::Sphere(s) => (s.center, s.radius),
        }
    }

    /// The shape in the base frame (once per particle).
    pub fn to_base(&self, f: &WorldToBase) -> Shape {
        match self {
            Shape::Cuboid(s) => Shape::Cuboid(Cuboid {
                center: f.point(&s.center),
                axes: f.rotation_transpose() * s.axes,
                half: s.half,
            }),
            Shape::Cylinder(s) => Shape::Cylinder(Cylinder {
                p1: f.point(&s.p1),
                p2: f.point(&s.p2),
                radius: s.radius,
                center: f.point(&s.center),
                axis: f.vector(&s.axis),
                half_length: s.half_length,
            }),
            Shape::Capsule(s) => {
                Shape::Capsule(Capsule { p1: f.point(&s.p1), p2: f.point(&s.p2), radius: s.radius })
            }
            Shape::Sphere(s) => Shape::Sphere(Sphere { center: f.point(&s.center), radius: s.radius }),
        }
    }
}

/// The `n` interior points of the segment `a → b` at `i/(n + 1)`, i = 1..n, used for the
/// installation-space test of a leg body (`installspace_segment_points`, docs/model.md §4.2).
pub fn segment_interior_points(
    a: Vector3<f64>,
    b: Vector3<f64>,
    n: usize,
) -> impl Iterator<Item = Vector3<f64>> {
    let d = b - a;
    (1..=n).map(move |i| a + d * (i as f64 / (n + 1) as f64))
}

/// Set of body numbers 0..6 (0 = base, k = leg body k) permitted in an installation shape.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct BodyMask(u8);

impl BodyMask {
    /// All bodies 0..6.
    pub const ALL: BodyMask = BodyMask(0x7f);

    /// From body numbers; `None` if a number exceeds 6.
    pub fn from_bodies(bodies: &[usize]) -> Option<Self> {
        bodies.iter().try_fold(BodyMask(0), |m, &b| (b < NUM_BODIES).then(|| BodyMask(m.0 | 1 << b)))
    }

    /// Whether `body` (0..6) is permitted.
    #[inline]
    pub fn contains(self, body: usize) -> bool {
        body < NUM_BODIES && (self.0 >> body) & 1 == 1
    }

    /// Whether no body is permitted.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The permitted body numbers in ascending order.
    pub fn bodies(self) -> impl Iterator<Item = usize> {
        (0..NUM_BODIES).filter(move |&b| self.contains(b))
    }
}

/// One shape of the installation space with the bodies allowed in it (docs/model.md §4.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InstallationShape {
    /// The shape (cuboid, cylinder or capsule).
    pub shape: Shape,
    /// Permitted bodies.
    pub bodies: BodyMask,
}

/// Why the spaces of a task are inconsistent.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SpaceError {
    /// A sphere outside the obstacle list.
    #[error("shape `sphere` is allowed for obstacles only")]
    SphereNotAllowed {
        /// Index of the installation shape, `None` for the interaction space.
        installation_index: Option<usize>,
    },
    /// An installation shape permits no body.
    #[error("installation shape {index} permits no body")]
    NoBodies {
        /// 0-based index of the shape.
        index: usize,
    },
    /// A body that no installation shape permits: every robot would violate the space.
    #[error("body {body} is permitted in no installation shape, so every robot would violate the space")]
    BodyNotCovered {
        /// Body number 0..6.
        body: usize,
    },
}

/// Installation space, interaction space and obstacles of a task, in the world or (after
/// [`Spaces::to_base_into`]) in the base frame of one particle (docs/model.md §4.2).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Spaces {
    installation: Vec<InstallationShape>,
    interaction: Option<Shape>,
    obstacles: Vec<Shape>,
}

impl Spaces {
    /// Checks and stores the spaces: no spheres outside the obstacles; an installation space,
    /// if any, permits every body 0..6 in some shape.
    pub fn new(
        installation: Vec<InstallationShape>,
        interaction: Option<Shape>,
        obstacles: Vec<Shape>,
    ) -> Result<Self, SpaceError> {
        let is_sphere = |s: &Shape| matches!(s, Shape::Sphere(_));
        if let Some(i) = installation.iter().position(|s| is_sphere(&s.shape)) {
            return Err(SpaceError::SphereNotAllowed { installation_index: Some(i) });
        }
        if interaction.as_ref().is_some_and(is_sphere) {
            return Err(SpaceError::SphereNotAllowed { installation_index: None });
        }
        if let Some(index) = installation.iter().position(|s| s.bodies.is_empty()) {
            return Err(SpaceError::NoBodies { index });
        }
        if !installation.is_empty()
            && let Some(body) = (0..NUM_BODIES).find(|&b| !installation.iter().any(|s| s.bodies.contains(b)))
        {
            return Err(SpaceError::BodyNotCovered { body });
        }
        Ok(Self { installation, interaction, obstacles })
    }

    /// Heap bytes of the shape lists.
    pub fn heap_bytes(&self) -> u64 {
        bytes_of::<InstallationShape>(self.installation.capacity())
            + bytes_of::<Shape>(self.obstacles.capacity())
    }

    /// The installation shapes (empty = no installation space).
    pub fn installation(&self) -> &[InstallationShape] {
        &self.installation
    }

    /// Whether an installation space is defined.
    pub fn has_installation_space(&self) -> bool {
        !self.installation.is_empty()
    }

    /// The interaction space.
    pub fn interaction(&self) -> Option<&Shape> {
        self.interaction.as_ref()
    }

    /// The obstacles.
    pub fn obstacles(&self) -> &[Shape] {
        &self.obstacles
    }

    /// Outside distance of a point of body `body` (0..6) from the installation space (m):
    /// the minimum over the shapes permitting the body, 0 within [`INSIDE_TOLERANCE`] and
    /// without an installation space; `∞` for a body number no shape permits.
    #[inline]
    pub fn installation_outside_distance(&self, p: &Vector3<f64>, body: usize) -> f64 {
        if self.installation.is_empty() {
            return 0.0;
        }
        let mut d = f64::INFINITY;
        for s in self.installation.iter().filter(|s| s.bodies.contains(body)) {
            d = d.min(s.shape.outside_distance(p));
        }
        if d <= INSIDE_TOLERANCE { 0.0 } else { d }
    }

    /// Whether a point of body `body` lies in a shape permitting it (always without an
    /// installation space).
    #[inline]
    pub fn in_installation_space(&self, p: &Vector3<f64>, body: usize) -> bool {
        self.installation_outside_distance(p, body) == 0.0
    }

    /// Whether a point lies in the interaction space (`false` without one).
    #[inline]
    pub fn in_interaction_space(&self, p: &Vector3<f64>) -> bool {
        self.interaction.as_ref().is_some_and(|s| s.contains(p))
    }

    /// Largest penetration depth of a sphere body into any obstacle (m; 0 = free).
    #[inline]
    pub fn obstacle_sphere_penetration(&self, c: &Vector3<f64>, r: f64) -> f64 {
        self.obstacles.iter().fold(0.0, |m, s| m.max(s.sphere_penetration(c, r)))
    }

    /// Largest penetration depth of a capsule body into any obstacle (m; 0 = free).
    #[inline]
    pub fn obstacle_capsule_penetration(&self, a: &Vector3<f64>, b: &Vector3<f64>, r: f64) -> f64 {
        self.obstacles.iter().fold(0.0, |m, s| m.max(s.capsule_penetration(a, b, r)))
    }

    /// Writes these spaces, moved into the base frame, into `out`, reusing its buffers (no
    /// allocation once `out` has held spaces of this size).
    pub fn to_base_into(&self, f: &WorldToBase, out: &mut Spaces) {
        out.installation.clear();
        out.installation.extend(
            self.installation
                .iter()
                .map(|s| InstallationShape { shape: s.shape.to_base(f), bodies: s.bodies }),
        );
        out.interaction = self.interaction.map(|s| s.to_base(f));
        out.obstacles.clear();
        out.obstacles.extend(self.obstacles.iter().map(|s| s.to_base(f)));
    }

    /// These spaces in the base frame (allocating convenience of [`Spaces::to_base_into`]).
    pub fn to_base(&self, f: &WorldToBase) -> Spaces {
        let mut out = Spaces::default();
        self.to_base_into(f, &mut out);
        out
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::*;
    use crate::math::{Pose, rot_x, rot_xyz, rot_z};

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    /// Deterministic pseudo-random points in a box around the origin.
    fn points(n: usize, half: f64) -> Vec<Vector3<f64>> {
        let mut rng = crate::math::SplitMix64::new(7);
        (0..n).map(|_| Vector3::from_fn(|_, _| (2.0 * rng.next_f64() - 1.0) * half)).collect()
    }

    fn tilted_cuboid() -> Cuboid {
        let r = rot_xyz(&v(0.3, -0.5, 0.9));
        let u1 = r * v(0.8, 0.0, 0.0);
        let u2 = r * v(0.0, 0.5, 0.0);
        Cuboid::from_corner(v(-0.3, 0.1, 0.2), u1, u2, 0.6).unwrap()
    }

    /// Surface samples with spacing ≤ `h` and an independent inside test for each test shape.
    fn surface_samples(shape: &Shape, h: f64) -> Vec<Vector3<f64>> {
        let mut out = Vec::new();
        let steps = |len: f64| ((len / h).ceil() as usize).max(1);
        match shape {
            Shape::Cuboid(c) => {
                for k in 0..3 {
                    let (i, j) = ((k + 1) % 3, (k + 2) % 3);
                    let (ni, nj) = (steps(2.0 * c.half[i]), steps(2.0 * c.half[j]));
                    for sign in [-1.0, 1.0] {
                        for a in 0..=ni {
                            for b in 0..=nj {
                                let mut q = Vector3::zeros();
                                q[k] = sign * c.half[k];
                                q[i] = -c.half[i] + 2.0 * c.half[i] * a as f64 / ni as f64;
                                q[j] = -c.half[j] + 2.0 * c.half[j] * b as f64 / nj as f64;
                                out.push(c.center + c.axes * q);
                            }
                        }
                    }
                }
            }
            Shape::Cylinder(c) => {
                let e1 = c.axis.cross(&v(0.3, 0.5, 0.7)).normalize();
                let e2 = c.axis.cross(&e1);
                let (nz, nr, na) = (steps(2.0 * c.half_length), steps(c.radius), steps(2.0 * PI * c.radius));
                for ia in 0..na {
                    let th = 2.0 * PI * ia as f64 / na as f64;
                    let radial = e1 * th.cos() + e2 * th.sin();
                    for iz in 0..=nz {
                        let z = -c.half_length + 2.0 * c.half_length * iz as f64 / nz as f64;
                        out.push(c.center + c.axis * z + radial * c.radius);
                    }
                    for ir in 0..=nr {
                        for z in [-c.half_length, c.half_length] {
                            out.push(c.center + c.axis * z + radial * (c.radius * ir as f64 / nr as f64));
                        }
                    }
                }
            }
            Shape::Capsule(_) | Shape::Sphere(_) => unreachable!("exact by construction"),
        }
        out
    }

    fn inside_independent(shape: &Shape, p: &Vector3<f64>) -> bool {
        match shape {
            Shape::Cuboid(c) => (0..3).all(|k| (c.axes.column(k).dot(&(p - c.center))).abs() <= c.half[k]),
            Shape::Cylinder(c) => {
                let t = (p - c.p1).dot(&(c.p2 - c.p1)) / (c.p2 - c.p1).norm_squared();
                let foot = c.p1 + (c.p2 - c.p1) * t;
                (0.0..=1.0).contains(&t) && (p - foot).norm() <= c.radius
            }
            _ => unreachable!(),
        }
    }

    #[test]
    fn signed_distance_matches_surface_sampling() {
        let h = 0.004;
        let shapes = [
            Shape::Cuboid(Cuboid::from_min_max(v(-0.5, -0.2, 0.8), v(0.5, 0.3, 1.1)).unwrap()),
            Shape::Cuboid(tilted_cuboid()),
            Shape::Cylinder(Cylinder::new(v(0.1, -0.2, 0.3), v(-0.3, 0.4, 0.9), 0.25).unwrap()),
        ];
        for shape in &shapes {
            let surf = surface_samples(shape, h);
            for p in points(300, 1.5).into_iter().map(|p| p + v(0.0, 0.0, 0.5)) {
                let sd = shape.signed_distance(&p);
                let near = surf.iter().map(|s| (s - p).norm()).fold(f64::INFINITY, f64::min);
                // |sd| is the distance to the surface: never above a sample's distance and at
                // most half a grid diagonal below the nearest sample.
                assert!(sd.abs() <= near + 1e-12, "{}: {sd} vs {near}", shape.kind_name());
                assert!(near - sd.abs() <= h, "{}: {sd} vs {near}", shape.kind_name());
                assert_eq!(sd <= 0.0, inside_independent(shape, &p), "{} at {p:?}", shape.kind_name());
                assert_eq!(shape.outside_distance(&p), sd.max(0.0));
            }
        }
    }

    #[test]
    fn known_values() {
        let b = Shape::Cuboid(Cuboid::from_min_max(v(0.0, 0.0, 0.0), v(1.0, 2.0, 3.0)).unwrap());
        assert_eq!(b.signed_distance(&v(0.5, 1.0, 1.5)), -0.5);
        assert!((b.signed_distance(&v(0.9, 1.0, 1.5)) + 0.1).abs() < 1e-15);
        assert!((b.signed_distance(&v(2.0, 3.0, 1.0)) - 2f64.sqrt()).abs() < 1e-15);
        assert!(b.contains(&v(1.0 + 0.5e-9, 1.0, 1.0)) && !b.contains(&v(1.0 + 2e-9, 1.0, 1.0)));
        let c = Shape::Cylinder(Cylinder::new(v(0.0, 0.0, 0.0), v(0.0, 0.0, 2.0), 0.5).unwrap());
        assert_eq!(c.signed_distance(&v(0.0, 0.0, 1.0)), -0.5);
        assert!((c.signed_distance(&v(0.0, 0.0, 0.1)) + 0.1).abs() < 1e-15);
        assert!((c.signed_distance(&v(1.5, 0.0, 3.0)) - 2f64.sqrt()).abs() < 1e-15);
        assert_eq!(c.signed_distance(&v(0.0, 0.2, -0.25)), 0.25);
        let k = Shape::Capsule(Capsule::new(v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), 0.1).unwrap());
        assert!((k.signed_distance(&v(0.5, 0.3, 0.0)) - 0.2).abs() < 1e-15);
        assert!((k.signed_distance(&v(-0.3, 0.0, 0.4)) - 0.4).abs() < 1e-15);
        assert_eq!(k.signed_distance(&v(0.5, 0.0, 0.0)), -0.1);
        let s = Shape::Sphere(Sphere::new(v(1.0, 1.0, 1.0), 0.5).unwrap());
        assert_eq!(s.signed_distance(&v(1.0, 1.0, 3.0)), 1.5);
        assert_eq!(s.outside_distance(&v(1.0, 1.2, 1.0)), 0.0);
        assert!(s.outside_distance(&v(f64::NAN, 0.0, 0.0)).is_nan());
    }

    #[test]
    fn corner_form_equals_min_max_form() {
        let a = Cuboid::from_min_max(v(-1.0, -0.5, 0.8), v(1.0, 0.5, 2.1)).unwrap();
        let b = Cuboid::from_corner(v(-1.0, -0.5, 0.8), v(2.0, 0.0, 0.0), v(0.0, 1.0, 0.0), 1.3).unwrap();
        // u1 × u2 = −z: the same box extruded downwards from the top corner.
        let c = Cuboid::from_corner(v(-1.0, 0.5, 2.1), v(2.0, 0.0, 0.0), v(0.0, -1.0, 0.0), 1.3).unwrap();
        for p in points(200, 2.5) {
            let sa = a.signed_distance(&p);
            assert!((sa - b.signed_distance(&p)).abs() < 1e-14);
            assert!((sa - c.signed_distance(&p)).abs() < 1e-14);
        }
        assert!((b.center - a.center).norm() < 1e-15 && (b.half - a.half).norm() < 1e-15);
    }

    #[test]
    fn malformed_shapes_are_rejected() {
        let o = Vector3::zeros();
        let x = v(1.0, 0.0, 0.0);
        assert_eq!(Cuboid::from_min_max(o, v(1.0, 0.0, 1.0)), Err(ShapeError::EmptyBox { axis: 1 }));
        assert_eq!(Cuboid::from_min_max(v(f64::NAN, 0.0, 0.0), x).unwrap_err().key(), "min");
        let e = Cuboid::from_corner(o, x, v(0.1, 1.0, 0.0), 1.0).unwrap_err();
        assert!(matches!(e, ShapeError::NotOrthogonal { .. }) && e.key() == "u2");
        assert_eq!(Cuboid::from_corner(o, x, v(0.0, 1.0, 0.0), 0.0).unwrap_err().key(), "height");
        assert_eq!(Cuboid::from_corner(o, o, v(0.0, 1.0, 0.0), 1.0).unwrap_err().key(), "u1");
        assert_eq!(Cylinder::new(x, x, 1.0), Err(ShapeError::DegenerateAxis));
        assert_eq!(Cylinder::new(o, x, -1.0).unwrap_err().key(), "radius");
        assert_eq!(Capsule::new(o, x, f64::INFINITY).unwrap_err(), ShapeError::NonFinite { key: "radius" });
        assert!(Capsule::new(x, x, 0.1).is_ok(), "a zero-length capsule is a sphere");
        assert_eq!(Sphere::new(o, 0.0).unwrap_err().key(), "radius");
    }

    #[test]
    fn body_penetrations() {
        let bx = Shape::Cuboid(Cuboid::from_min_max(v(0.0, 0.0, 0.0), v(1.0, 1.0, 1.0)).unwrap());
        let cy = Shape::Cylinder(Cylinder::new(v(0.0, 0.0, 0.0), v(0.0, 0.0, 1.0), 0.5).unwrap());
        let ca = Shape::Capsule(Capsule::new(v(0.0, 0.0, 0.0), v(0.0, 0.0, 1.0), 0.2).unwrap());
        let sp = Shape::Sphere(Sphere::new(v(0.0, 0.0, 2.0), 0.3).unwrap());
        // Sphere bodies: exact, centre outside and inside.
        assert!((bx.sphere_penetration(&v(0.5, 0.5, 1.05), 0.1) - 0.05).abs() < 1e-15);
        assert!((bx.sphere_penetration(&v(0.5, 0.5, 0.9), 0.1) - 0.2).abs() < 1e-15);
        assert_eq!(bx.sphere_penetration(&v(0.5, 0.5, 1.2), 0.1), 0.0);
        assert!((sp.sphere_penetration(&v(0.0, 0.0, 2.5), 0.25) - 0.05).abs() < 1e-15);
        // Capsule bodies: a capsule parallel to the top face, 5 cm deep.
        let (a, b) = (v(0.2, 0.5, 1.05), v(0.8, 0.5, 1.05));
        assert!((bx.capsule_penetration(&a, &b, 0.1) - 0.05).abs() < 1e-15);
        // Tilted: the deepest point is the lower end (a sample).
        let (a, b) = (v(0.5, 0.5, 0.95), v(1.5, 0.5, 1.8));
        assert!((bx.capsule_penetration(&a, &b, 0.1) - 0.15).abs() < 1e-15);
        // Crossing the cylinder side, axis through the centre line: depth r + R at the axis.
        let (a, b) = (v(-1.0, 0.0, 0.5), v(1.0, 0.0, 0.5));
        assert!((cy.capsule_penetration(&a, &b, 0.02) - 0.52).abs() < 1e-15);
        // Capsule and sphere obstacles: exact through the cores.
        let (a, b) = (v(0.35, -1.0, 0.5), v(0.35, 1.0, 0.5));
        assert!((ca.capsule_penetration(&a, &b, 0.2) - 0.05).abs() < 1e-15);
        assert!((sp.capsule_penetration(&v(-1.0, 0.0, 2.4), &v(1.0, 0.0, 2.4), 0.1) - 0.0).abs() < 1e-15);
        assert!((sp.capsule_penetration(&v(-1.0, 0.0, 2.35), &v(1.0, 0.0, 2.35), 0.1) - 0.05).abs() < 1e-15);
        // Far away: the bounding-sphere pre-test answers 0.
        assert_eq!(bx.capsule_penetration(&v(5.0, 5.0, 5.0), &v(6.0, 5.0, 5.0), 0.1), 0.0);
        assert_eq!(cy.capsule_penetration(&v(0.0, 0.6, -0.2), &v(0.0, 0.6, 1.2), 0.05), 0.0);
        // The sampled depth is a lower bound within the sampling error of the exact one.
        for w in points(60, 1.2).chunks(2) {
            let (a, b) = (w[0] + v(0.5, 0.5, 0.5), w[1] + v(0.5, 0.5, 0.5));
            let fine = (0..=4000)
                .map(|i| 0.1 - bx.signed_distance(&(a + (b - a) * (i as f64 / 4000.0))))
                .fold(0.0f64, f64::max);
            let got = bx.capsule_penetration(&a, &b, 0.1);
            assert!(got <= fine + 1e-12 && fine - got <= OBSTACLE_SAMPLE_SPACING / 2.0 + 1e-12);
        }
    }

    #[test]
    fn base_frame_transform_preserves_queries() {
        let base = Pose::new(rot_x(PI) * rot_z(0.4), v(0.1, -0.2, 2.5));
        let f = WorldToBase::new(&base);
        let shapes = [
            Shape::Cuboid(tilted_cuboid()),
            Shape::Cylinder(Cylinder::new(v(0.1, -0.2, 0.3), v(-0.3, 0.4, 0.9), 0.25).unwrap()),
            Shape::Capsule(Capsule::new(v(0.1, -0.2, 0.3), v(-0.3, 0.4, 0.9), 0.25).unwrap()),
            Shape::Sphere(Sphere::new(v(0.1, -0.2, 0.3), 0.4).unwrap()),
        ];
        for s in &shapes {
            let s0 = s.to_base(&f);
            for p in points(100, 1.5) {
                let (a, b) = (p, p + v(0.3, -0.2, 0.4));
                assert!((s.signed_distance(&p) - s0.signed_distance(&f.point(&p))).abs() < 1e-13);
                let d = s.capsule_penetration(&a, &b, 0.05);
                assert!((d - s0.capsule_penetration(&f.point(&a), &f.point(&b), 0.05)).abs() < 1e-13);
            }
        }
    }

    fn hrc_like() -> Spaces {
        let lower = Cuboid::from_min_max(v(-0.5, -0.5, 0.8), v(0.5, 0.5, 2.1)).unwrap();
        let upper = Cuboid::from_min_max(v(-1.0, -1.0, 2.1), v(1.0, 1.0, 3.1)).unwrap();
        let inter = Cuboid::from_min_max(v(-0.55, -0.55, 0.8), v(0.55, 0.55, 2.0)).unwrap();
        Spaces::new(
            vec![
                InstallationShape {
                    shape: Shape::Cuboid(lower),
                    bodies: BodyMask::from_bodies(&[1, 2, 3, 4, 5, 6]).unwrap(),
                },
                InstallationShape { shape: Shape::Cuboid(upper), bodies: BodyMask::ALL },
            ],
            Some(Shape::Cuboid(inter)),
            vec![Shape::Sphere(Sphere::new(v(0.0, 0.0, 0.5), 0.2).unwrap())],
        )
        .unwrap()
    }

    #[test]
    fn installation_space_permissions() {
        let s = hrc_like();
        let p = v(0.2, 0.0, 1.5);
        assert_eq!(s.installation_outside_distance(&p, 3), 0.0);
        // The base (body 0) is allowed in the upper cuboid only.
        assert!((s.installation_outside_distance(&p, 0) - 0.6).abs() < 1e-12);
        assert!(!s.in_installation_space(&p, 0) && s.in_installation_space(&p, 6));
        // Outside both: the minimum over the permitting shapes.
        let q = v(0.8, 0.0, 1.9);
        assert!((s.installation_outside_distance(&q, 2) - 0.2).abs() < 1e-12);
        // Rounding on a face counts as inside.
        assert_eq!(s.installation_outside_distance(&v(0.0, 0.0, 2.1 - 1e-15), 0), 0.0);
        assert!(s.in_interaction_space(&v(0.54, 0.0, 1.0)) && !s.in_interaction_space(&v(0.56, 0.0, 1.0)));
        assert!((s.obstacle_sphere_penetration(&v(0.0, 0.0, 0.75), 0.1) - 0.05).abs() < 1e-15);
        assert_eq!(s.obstacle_capsule_penetration(&v(0.0, 0.0, 0.9), &v(0.0, 0.0, 1.9), 0.1), 0.0);

        // Base-frame copy: the same answers for transformed points; buffers are reused.
        let f = WorldToBase::new(&Pose::new(rot_x(PI) * rot_z(0.3), v(0.0, 0.0, 2.6)));
        let mut s0 = Spaces::default();
        s.to_base_into(&f, &mut s0);
        let cap = s0.installation.capacity();
        s.to_base_into(&f, &mut s0);
        assert_eq!(s0.installation.capacity(), cap);
        assert_eq!(s0, s.to_base(&f));
        for body in 0..NUM_BODIES {
            for x in [p, q] {
                let (a, b) = (
                    s.installation_outside_distance(&x, body),
                    s0.installation_outside_distance(&f.point(&x), body),
                );
                assert!((a - b).abs() < 1e-12);
            }
        }
        // Without spaces everything is free.
        let none = Spaces::default();
        assert_eq!(none.installation_outside_distance(&q, 0), 0.0);
        assert!(!none.in_interaction_space(&q) && none.obstacle_sphere_penetration(&q, 1.0) == 0.0);
        // Interior segment points.
        let pts: Vec<_> = segment_interior_points(v(0.0, 0.0, 0.0), v(4.0, 0.0, 0.0), 3).collect();
        assert_eq!(pts, [v(1.0, 0.0, 0.0), v(2.0, 0.0, 0.0), v(3.0, 0.0, 0.0)]);
    }

    #[test]
    fn inconsistent_spaces_are_rejected() {
        let cube = Shape::Cuboid(Cuboid::from_min_max(v(0.0, 0.0, 0.0), v(1.0, 1.0, 1.0)).unwrap());
        let ball = Shape::Sphere(Sphere::new(v(0.0, 0.0, 0.0), 1.0).unwrap());
        let only = |bodies: &[usize]| InstallationShape {
            shape: cube,
            bodies: BodyMask::from_bodies(bodies).unwrap(),
        };
        assert_eq!(
            Spaces::new(vec![InstallationShape { shape: ball, bodies: BodyMask::ALL }], None, vec![]),
            Err(SpaceError::SphereNotAllowed { installation_index: Some(0) })
        );
        assert_eq!(
            Spaces::new(vec![], Some(ball), vec![]),
            Err(SpaceError::SphereNotAllowed { installation_index: None })
        );
        assert_eq!(
            Spaces::new(vec![only(&[0, 1, 2]), only(&[4, 5, 6])], None, vec![]),
            Err(SpaceError::BodyNotCovered { body: 3 })
        );
        assert_eq!(
            Spaces::new(vec![only(&[]), only(&[0, 1, 2, 3, 4, 5, 6])], None, vec![]),
            Err(SpaceError::NoBodies { index: 0 })
        );
        assert!(Spaces::new(vec![], None, vec![ball, cube]).is_ok());
        assert_eq!(BodyMask::from_bodies(&[7]), None);
        assert_eq!(BodyMask::from_bodies(&[6, 0, 2]).unwrap().bodies().collect::<Vec<_>>(), [0, 2, 6]);
        assert!(!BodyMask::ALL.contains(7));
    }
}
