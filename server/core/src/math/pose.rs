//! Rigid transforms as a rotation matrix plus a translation (m).

use nalgebra::{Matrix3, Vector3};

use super::euler::{euler_xyz, rot_xyz};

/// A rigid transform `T = (R, p)` mapping child coordinates to parent ones:
/// `x_parent = R·x_child + p`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Rotation child → parent.
    pub rot: Matrix3<f64>,
    /// Origin of the child frame in parent coordinates (m).
    pub pos: Vector3<f64>,
}

impl Default for Pose {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Pose {
    /// The identity transform.
    pub const IDENTITY: Self = Self {
        rot: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        pos: Vector3::new(0.0, 0.0, 0.0),
    };

    /// A transform from its parts.
    pub const fn new(rot: Matrix3<f64>, pos: Vector3<f64>) -> Self {
        Self { rot, pos }
    }

    /// From a pose vector `x = [r; φ]` (m; XYZ Euler rad, docs/model.md §0.2).
    pub fn from_xyz_euler(x: &[f64; 6]) -> Self {
        Self::new(rot_xyz(&Vector3::new(x[3], x[4], x[5])), Vector3::new(x[0], x[1], x[2]))
    }

    /// The pose vector `[r; φ]` of this transform (m; XYZ Euler rad).
    pub fn to_xyz_euler(&self) -> [f64; 6] {
        let phi = euler_xyz(&self.rot);
        [self.pos[0], self.pos[1], self.pos[2], phi[0], phi[1], phi[2]]
    }

    /// `self · other`.
    #[inline]
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose::new(self.rot * other.rot, self.rot * other.pos + self.pos)
    }

    /// `self⁻¹`.
    #[inline]
    pub fn inverse(&self) -> Pose {
        let rt = self.rot.transpose();
        Pose::new(rt, -(rt * self.pos))
    }

    /// Maps a point from child to parent coordinates.
    #[inline]
    pub fn transform_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rot * p + self.pos
    }
}
