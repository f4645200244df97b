//! Collision bodies (docs/model.md §6.1): configuration, body descriptions and the per-sample point
//! set they are spanned by.
//!
//! Every body is a capsule between two points of [`CollisionPoints`] (a sphere is a capsule of
//! zero length), so a configuration is fully described by 51 points in frame 0.

use nalgebra::Vector3;

use crate::kinematics::LegFrames;
use crate::math::Pose;
use crate::robot::Robot;

/// Default leg-link capsule radius `r_c` = collision diameter / 2 (m, docs/model.md §6.1).
pub const DEFAULT_LINK_RADIUS: f64 = 0.020;
/// Radius of the base and platform ring/star capsules and of the TCP capsule (m, docs/model.md §6.1).
pub const AUX_CAPSULE_RADIUS: f64 = 0.010;
/// Cover added to the tube radius for the enlarged capsules of the §7 re-check (m, docs/model.md §6.1).
pub const ENLARGED_LINK_COVER: f64 = 0.010;
/// Length by which f3 shortens each leg's last segment at the platform end (m, docs/model.md §5.3).
pub const F3_PLATFORM_CLEARANCE: f64 = 0.075;

/// Radius of the platform sphere at P: `max(0.75·r_p − 0.04 m, 0)` (m, docs/model.md §6.1).
#[inline]
pub fn platform_sphere_radius(platform_radius: f64) -> f64 {
    (0.75 * platform_radius - 0.04).max(0.0)
}

/// Which bodies exist and the leg-link radius (docs/model.md §6.1). Defaults as in the table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollisionConfig {
    /// Leg-link capsule radius `r_c` (m).
    pub link_radius: f64,
    /// Base ring capsules `A_i → A_{i+1}` (cyclic); default on.
    pub base_ring: bool,
    /// Base star capsules base origin → `A_i`; default on.
    pub base_star: bool,
    /// Platform ring capsules `B_i → B_{i+1}` (cyclic); default on.
    pub platform_ring: bool,
    /// Platform star capsules `B_i → P`; default off.
    pub platform_star: bool,
    /// Sphere at P of radius [`platform_sphere_radius`]; default on.
    pub platform_sphere: bool,
    /// TCP capsule P → E (only if `r_P_E ≠ 0`); default on.
    pub tcp: bool,
}

impl Default for CollisionConfig {
    fn default() -> Self {
        Self {
            link_radius: DEFAULT_LINK_RADIUS,
            base_ring: true,
            base_star: true,
            platform_ring: true,
            platform_star: false,
            platform_sphere: true,
            tcp: true,
        }
    }
}

impl CollisionConfig {
    /// Default bodies with `r_c = collision_diameter / 2` (m, task option `collision_diameter`).
    pub fn with_collision_diameter(collision_diameter: f64) -> Self {
        Self { link_radius: 0.5 * collision_diameter, ..Self::default() }
    }

    /// The same bodies with the enlarged link radius `max(r_c, D/2 + 10 mm)` of the §7
    /// self-collision re-check for tube outer diameter `D` (m, docs/model.md §6.1, §7.2).
    pub fn enlarged(&self, outer_diameter: f64) -> Self {
        Self { link_radius: self.link_radius.max(0.5 * outer_diameter + ENLARGED_LINK_COVER), ..*self }
    }
}

/// What a body is (docs/model.md §6.1); `leg` is 0-based (leg i + 1), `body` the MDH body k = 1..5.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodyKind {
    /// Capsule on segment `O_k → O_{k+1}` of a leg.
    LegLink {
        /// Leg index 0..5.
        leg: u8,
        /// MDH body k = 1..5 carrying the segment.
        body: u8,
    },
    /// Base ring capsule `A_i → A_{i+1}`.
    BaseRing {
        /// Leg index of `A_i`.
        leg: u8,
    },
    /// Base star capsule base origin → `A_i`.
    BaseStar {
        /// Leg index of `A_i`.
        leg: u8,
    },
    /// Platform ring capsule `B_i → B_{i+1}`.
    PlatformRing {
        /// Leg index of `B_i`.
        leg: u8,
    },
    /// Platform star capsule `B_i → P`.
    PlatformStar {
        /// Leg index of `B_i`.
        leg: u8,
    },
    /// Sphere at P.
    PlatformSphere,
    /// TCP capsule P → E.
    Tcp,
}

/// The rigid part a body belongs to; pairs are formed between groups (docs/model.md §6.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodyGroup {
    /// A link of leg `0..5`.
    Leg(u8),
    /// The base.
    Base,
    /// The platform (with the TCP).
    Platform,
}

impl BodyKind {
    /// The group of this body.
    pub const fn group(self) -> BodyGroup {
        match self {
            BodyKind::LegLink { leg, .. } => BodyGroup::Leg(leg),
            BodyKind::BaseRing { .. } | BodyKind::BaseStar { .. } => BodyGroup::Base,
            BodyKind::PlatformRing { .. }
            | BodyKind::PlatformStar { .. }
            | BodyKind::PlatformSphere
            | BodyKind::Tcp => BodyGroup::Platform,
        }
    }
}

/// One collision body: capsule of `radius` around the segment between two points of
/// [`CollisionPoints`] (`start == end` for the sphere).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Body {
    /// What the body is.
    pub kind: BodyKind,
    /// Index of the first axis point in [`CollisionPoints::pos`].
    pub start: u8,
    /// Index of the second axis point in [`CollisionPoints::pos`].
    pub end: u8,
    /// Capsule/sphere radius (m).
    pub radius: f64,
}

impl Body {
    /// Axis end points of this body in the configuration `points` (m, frame 0).
    #[inline]
    pub fn axis<'a>(&self, points: &'a CollisionPoints) -> (&'a Vector3<f64>, &'a Vector3<f64>) {
        (&points.pos[self.start as usize], &points.pos[self.end as usize])
    }
}

/// The points spanning all collision bodies of one configuration, in frame 0 (m): the seven
/// frame origins `O_0 = A_i, …, O_6` of every leg, the platform coupling points `B_i`, the
/// platform centre P, the TCP E and the base origin. Fixed size: fill in place per sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollisionPoints {
    /// Points by index (see the associated index functions).
    pub pos: [Vector3<f64>; CollisionPoints::LEN],
}

impl Default for CollisionPoints {
    fn default() -> Self {
        Self { pos: [Vector3::zeros(); Self::LEN] }
    }
}

impl CollisionPoints {
    /// Number of points.
    pub const LEN: usize = 51;
    /// Index of the platform centre P.
    pub const PLATFORM: usize = 48;
    /// Index of the end effector E.
    pub const EE: usize = 49;
    /// Index of the base origin.
    pub const BASE: usize = 50;

    /// Index of `O_j` (j = 0..6) of leg `leg` (0..5); `O_0 = A_i`.
    #[inline]
    pub const fn leg(leg: usize, j: usize) -> usize {
        7 * leg + j
    }

    /// Index of the platform coupling point `B_i` of leg `leg` (0..5).
    #[inline]
    pub const fn coupling(leg: usize) -> usize {
        42 + leg
    }

    /// Stores the frame origins of leg `leg` from its forward kinematics in the leg base frame
    /// (transformed to frame 0 with `T_0_Ai`).
    #[inline]
    pub fn set_leg(&mut self, robot: &Robot, leg: usize, frames: &LegFrames) {
        let t_0_a = &robot.base_frames[leg];
        for j in 0..7 {
            self.pos[Self::leg(leg, j)] = t_0_a.transform_point(&frames.pos[j]);
        }
    }

    /// Stores `B_i`, P and E from the platform pose `T_0_P`, and the base origin.
    #[inline]
    pub fn set_platform(&mut self, robot: &Robot, t_0_p: &Pose) {
        for i in 0..6 {
            self.pos[Self::coupling(i)] = t_0_p.transform_point(&robot.platform_frames[i].pos);
        }
        self.pos[Self::PLATFORM] = t_0_p.pos;
        self.pos[Self::EE] = t_0_p.transform_point(&robot.t_p_e.pos);
        self.pos[Self::BASE] = Vector3::zeros();
    }

    /// Stores the whole configuration: all legs ([`Self::set_leg`]) and the platform
    /// ([`Self::set_platform`]).
    #[inline]
    pub fn set(&mut self, robot: &Robot, frames: &[LegFrames; 6], t_0_p: &Pose) {
        for (i, f) in frames.iter().enumerate() {
            self.set_leg(robot, i, f);
        }
        self.set_platform(robot, t_0_p);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::case_a::{CASE_A_POSE, CASE_A_Q, case_a};
    use crate::fixtures::robots::frames_of;

    #[test]
    fn points_of_a_closed_configuration() {
        let robot = case_a();
        let frames = frames_of(&robot, &CASE_A_Q);
        let t_0_p = robot.platform_pose(&Pose::from_xyz_euler(&CASE_A_POSE));
        let mut pts = CollisionPoints::default();
        pts.set(&robot, &frames, &t_0_p);
        for i in 0..6 {
            // A_i from the coupling, leg end O_6 meets B_i (closure of the printed solution).
            assert!((pts.pos[CollisionPoints::leg(i, 0)] - robot.base_frames[i].pos).norm() < 1e-15);
            let gap = pts.pos[CollisionPoints::leg(i, 6)] - pts.pos[CollisionPoints::coupling(i)];
            assert!(gap.norm() < 1e-6, "leg {i}: {}", gap.norm());
        }
        // Case A has r_P_E = 0: E coincides with P.
        assert_eq!(pts.pos[CollisionPoints::EE], pts.pos[CollisionPoints::PLATFORM]);
        assert_eq!(pts.pos[CollisionPoints::BASE], Vector3::zeros());
    }

    #[test]
    fn config_radii() {
        let c = CollisionConfig::with_collision_diameter(0.04);
        assert_eq!(c, CollisionConfig::default());
        assert!((c.enlarged(0.05).link_radius - 0.035).abs() < 1e-15);
        assert_eq!(c.enlarged(0.01).link_radius, 0.02);
        assert_eq!(platform_sphere_radius(0.05196), 0.0);
        assert!((platform_sphere_radius(0.2) - 0.11).abs() < 1e-15);
    }
}
