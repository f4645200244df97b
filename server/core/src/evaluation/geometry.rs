//! Geometric checks of one configuration, shared by the IK points (group 3, codes 25, 24, 23) and
//! the trajectory samples (group 4, codes 13, 12, 11): which checks the task enables, the
//! installation-space excess and obstacle depth (docs/model.md §4.2), and the verdict in band order
//! from the self-collision measure (§6.3), the excess and the depth.

use super::particle::ModeValues;
use super::stage::Penalty;
use crate::collision::{BodyKind, CollisionMeasure, CollisionModel, CollisionPoints};
use crate::math::fold::{max_ignoring_nan, max_propagating_nan, min_ignoring_nan};
use crate::robot::Robot;
use crate::robot::chain::MIN_SEGMENT_LENGTH;
use crate::task::spaces::segment_interior_points;
use crate::task::{Spaces, TaskOptions};

/// The geometric checks a task enables (docs/model.md §4.2, §4.5 options).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct GeometryChecks {
    /// Self-collision (option `self_collision`).
    pub collide: bool,
    /// Installation space (the task has one).
    pub install: bool,
    /// Obstacles (the task has some).
    pub obstacles: bool,
}

impl GeometryChecks {
    /// The checks of `options` with the task spaces `spaces`.
    pub(super) fn of(options: &TaskOptions, spaces: &Spaces) -> Self {
        Self {
            collide: options.self_collision,
            install: spaces.has_installation_space(),
            obstacles: !spaces.obstacles().is_empty(),
        }
    }
}

/// Decides self-collision, installation space and obstacles in this order from their measures
/// (IK points: codes 25, 24, 23; trajectory: 13, 12, 11), filling the values it reaches.
pub(super) fn geometry_verdict(
    v: &mut ModeValues,
    measure: Option<&CollisionMeasure>,
    n_pairs: usize,
    excess: Option<f64>,
    depth: Option<f64>,
    penalties: [fn(f64) -> Penalty; 3],
    numeric: Penalty,
) -> Result<(), Penalty> {
    if let Some(m) = measure {
        if !m.finite {
            return Err(numeric);
        }
        v.collision_distance = min_ignoring_nan(v.collision_distance, m.min_distance);
        if m.collides() {
            return Err(penalties[0](m.value(n_pairs)));
        }
    }
    let spaces =
        [(excess, &mut v.installation_excess, penalties[1]), (depth, &mut v.obstacle_depth, penalties[2])];
    for (value, reached, penalty) in spaces {
        if let Some(d) = value {
            if d.is_nan() {
                return Err(numeric);
            }
            *reached = max_ignoring_nan(*reached, d);
            if d > 0.0 {
                return Err(penalty(d));
            }
        }
    }
    Ok(())
}

/// Installation-space excess `d_out` of one configuration (docs/model.md §4.2): the largest outside
/// distance of the base origin and all `A_i` (body 0) and, per leg body k = 1..6, of `O_k` and
/// `installspace_segment_points` interior points of its segment (m; 0 inside).
pub(super) fn installation_excess(
    spaces: &Spaces,
    robot: &Robot,
    points: &CollisionPoints,
    options: &TaskOptions,
) -> f64 {
    (0..6).fold(installation_base_excess(spaces, points), |d, leg| {
        max_propagating_nan(d, installation_leg_excess(spaces, robot, points, leg, options))
    })
}

/// The body-0 part of [`installation_excess`]: base origin and every `A_i`.
pub(super) fn installation_base_excess(spaces: &Spaces, points: &CollisionPoints) -> f64 {
    let mut d = spaces.installation_outside_distance(&points.pos[CollisionPoints::BASE], 0);
    for i in 0..6 {
        d = max_propagating_nan(
            d,
            spaces.installation_outside_distance(&points.pos[CollisionPoints::leg(i, 0)], 0),
        );
    }
    d
}

/// The part of [`installation_excess`] of leg `leg`'s bodies 1..6.
pub(super) fn installation_leg_excess(
    spaces: &Spaces,
    robot: &Robot,
    points: &CollisionPoints,
    leg: usize,
    options: &TaskOptions,
) -> f64 {
    let dh = &robot.legs[leg];
    let mut d = 0.0_f64;
    for k in 1..=6 {
        let o = points.pos[CollisionPoints::leg(leg, k)];
        d = max_propagating_nan(d, spaces.installation_outside_distance(&o, k));
        if k <= 5 && dh.segment_length(k) >= MIN_SEGMENT_LENGTH {
            let next = points.pos[CollisionPoints::leg(leg, k + 1)];
            for p in segment_interior_points(o, next, options.installspace_segment_points) {
                d = max_propagating_nan(d, spaces.installation_outside_distance(&p, k));
            }
        }
    }
    d
}

/// Largest penetration depth of any collision body (§6.1) into the obstacles (docs/model.md §4.2; m,
/// 0 = free).
pub(super) fn obstacle_depth(spaces: &Spaces, model: &CollisionModel, points: &CollisionPoints) -> f64 {
    bodies_depth(spaces, model, points, |_| true)
}

/// [`obstacle_depth`] over the bodies selected by `select`.
pub(super) fn bodies_depth(
    spaces: &Spaces,
    model: &CollisionModel,
    points: &CollisionPoints,
    select: impl Fn(&BodyKind) -> bool,
) -> f64 {
    model.bodies().iter().filter(|b| select(&b.kind)).fold(0.0, |d, body| {
        let (a, b) = body.axis(points);
        max_propagating_nan(d, spaces.obstacle_capsule_penetration(a, b, body.radius))
    })
}

/// Marker of a body that is not a leg link in [`super::workspace::RefGeometry::pair_legs`].
pub(super) const NOT_A_LEG: u8 = u8::MAX;

/// Leg (0..5) of a leg-link body, else [`NOT_A_LEG`].
pub(super) fn body_leg(kind: &BodyKind) -> u8 {
    match kind {
        BodyKind::LegLink { leg, .. } => *leg,
        _ => NOT_A_LEG,
    }
}
