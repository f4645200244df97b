//! Self-collision model (docs/model.md §6) and the clamping-distance kernel of f3 (docs/model.md §5.3).
//!
//! * [`segment`] — exact f64 segment–segment and point–segment closest points (the hot path).
//! * [`bodies`] — body configuration ([`CollisionConfig`]), body descriptions and the fixed-size
//!   per-sample point set [`CollisionPoints`] (frame 0).
//! * [`pairs`] — [`CollisionModel`]: body list and pair list of one robot (rules 1–5 of §6.2),
//!   rebuilt in place per particle without allocation.
//! * [`measure`] — per-configuration evaluation: (a) [`CollisionModel::self_collision`] for the
//!   measure `c`, (b) [`CollisionModel::pair_distances`] for distance ranges, (c)
//!   [`CollisionModel::f3_distances`]; accumulators [`CollisionMeasure`] and [`DistanceRange`].
//!
//! Use per particle: `model.rebuild(&robot, &config)` once; per sample fill
//! [`CollisionPoints::set`] (or [`CollisionPoints::set_leg`] / [`CollisionPoints::set_platform`])
//! and call the evaluation functions; per-sample work never allocates.

pub mod bodies;
pub mod measure;
pub mod pairs;
pub mod segment;

pub use bodies::{
    AUX_CAPSULE_RADIUS, Body, BodyGroup, BodyKind, CollisionConfig, CollisionPoints, DEFAULT_LINK_RADIUS,
    ENLARGED_LINK_COVER, F3_PLATFORM_CLEARANCE, platform_sphere_radius,
};
pub use measure::{
    AxisSphere, CONSTANT_PAIR_TOLERANCE, CollisionMeasure, CollisionSample, DistanceRange, F3Distance,
    collision_measure, min_dropping_constant,
};
pub use pairs::{CollisionModel, MAX_BODIES, MAX_INTER_LEG_PAIRS, MAX_LEG_LINKS, MAX_PAIRS, Pair, PairKind};
pub use segment::{
    SegmentClosest, closest_point_on_segment, closest_points_segment_segment, distance_point_segment,
    distance_segment_segment,
};
