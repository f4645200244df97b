//! Small numeric building blocks shared by every algorithm: rotations and
//! Euler angles (docs/model.md §1.1), deterministic random streams (docs/model.md §2.2)
//! and fixed-size linear algebra helpers.

pub mod euler;
pub mod fold;
pub mod linalg;
pub mod pose;
pub mod rng;

pub use euler::{
    euler_xyz, euler_xyz_dot_matrix, euler_xyz_matrix, rot_x, rot_xyz, rot_y, rot_z, rotation_vector, skew,
};
pub use pose::Pose;
pub use rng::{Fnv1a64, SplitMix64};

/// `sat(x) = (2/π)·atan(x)`, the saturation used by every penalty band (docs/model.md §0.2).
#[inline]
pub fn sat(x: f64) -> f64 {
    std::f64::consts::FRAC_2_PI * x.atan()
}

/// Wraps an angle to `(−π, π]` (rad).
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let mut w = a.rem_euclid(TAU);
    if w > PI {
        w -= TAU;
    }
    w
}
