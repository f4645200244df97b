//! Base couplings G1..G9 and platform couplings P1..P6, P8 (docs/model.md §1.3, §1.4):
//! where each leg is attached and how its joint frame is oriented.

use std::f64::consts::{FRAC_PI_2, TAU};
use std::fmt;
use std::str::FromStr;

use nalgebra::Vector3;

use crate::math::{Pose, rot_x, rot_y, rot_z};

/// Base coupling G1..G9 (docs/model.md §1.3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct BaseCoupling(u8);

/// Platform coupling P1..P6 or P8 (docs/model.md §1.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PlatformCoupling(u8);

/// Orientation family shared by base and platform couplings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Axis {
    /// Joint axis along +z (paper "v").
    Vertical,
    /// Joint axis tangential (paper "t").
    Tangential,
    /// Joint axis radial inward (paper "r").
    Radial,
    /// Joint axis on a cone with elevation γ (paper "c", base only).
    Conic,
}

impl Axis {
    /// Rotation of the leg frame at angle `beta` (rad) with cone elevation `gamma` (rad).
    fn rotation(self, beta: f64, gamma: f64) -> nalgebra::Matrix3<f64> {
        match self {
            Axis::Vertical => rot_z(FRAC_PI_2 + beta),
            Axis::Tangential => rot_x(-FRAC_PI_2) * rot_y(-beta) * rot_z(-FRAC_PI_2),
            Axis::Radial => rot_x(-FRAC_PI_2) * rot_y(-FRAC_PI_2 - beta),
            Axis::Conic => rot_z(FRAC_PI_2 + beta) * rot_x(-gamma),
        }
    }
}

/// Geometric parameters of a coupling (m, rad); unused ones are ignored.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CouplingParams {
    /// Radius `r_b`/`r_p` (m); pair-centre radius for pairwise couplings.
    pub radius: f64,
    /// Pair distance `d_b`/`d_p` (m), pairwise couplings only.
    pub pair_distance: f64,
    /// Cone elevation γ (rad, G4/G8) or platform axis angle ψ (rad, P8).
    pub angle: f64,
}

/// Positions on a circle (`pairwise = false`) or in three pairs (docs/model.md §1.3) and the
/// azimuth used for each leg's orientation.
fn attachment(i: usize, params: &CouplingParams, pairwise: bool) -> (Vector3<f64>, f64) {
    if pairwise {
        let k = i / 2;
        let beta = TAU * k as f64 / 3.0;
        let sign = if i.is_multiple_of(2) { -1.0 } else { 1.0 };
        let local = Vector3::new(params.radius, sign * params.pair_distance / 2.0, 0.0);
        (rot_z(beta) * local, beta)
    } else {
        let beta = TAU * i as f64 / 6.0;
        (rot_z(beta) * Vector3::new(params.radius, 0.0, 0.0), beta)
    }
}

fn effective_radius(params: &CouplingParams, pairwise: bool) -> f64 {
    if pairwise { params.radius.hypot(params.pair_distance / 2.0) } else { params.radius }
}

macro_rules! coupling_name_impls {
    ($ty:ident, $letter:literal, $valid:expr) => {
        impl $ty {
            /// The coupling with number `n`, if defined.
            pub fn new(n: u8) -> Option<Self> {
                let valid: &[u8] = $valid;
                valid.contains(&n).then_some(Self(n))
            }

            /// Its number (G1 → 1).
            pub const fn number(self) -> u8 {
                self.0
            }

            /// All defined couplings in order.
            pub fn all() -> impl Iterator<Item = Self> {
                let valid: &'static [u8] = $valid;
                valid.iter().map(|&n| Self(n))
            }
        }

        impl fmt::Display for $ty {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, concat!($letter, "{}"), self.0)
            }
        }

        impl FromStr for $ty {
            type Err = UnknownCoupling;

            fn from_str(s: &str) -> Result<Self, Self::Err> {
                let t = s.trim().to_ascii_uppercase();
                t.strip_prefix($letter)
                    .and_then(|n| n.parse::<u8>().ok())
                    .and_then(Self::new)
                    .ok_or_else(|| UnknownCoupling(s.to_string()))
            }
        }
    };
}

/// Error for an unknown coupling name.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown coupling `{0}` (base G1..G9, platform P1..P6 or P8)")]
pub struct UnknownCoupling(pub String);

coupling_name_impls!(BaseCoupling, "G", &[1, 2, 3, 4, 5, 6, 7, 8, 9]);
coupling_name_impls!(PlatformCoupling, "P", &[1, 2, 3, 4, 5, 6, 8]);

impl BaseCoupling {
    /// Legs attached in three pairs (G5–G8).
    pub const fn is_pairwise(self) -> bool {
        matches!(self.0, 5..=8)
    }

    /// Conic joint-1 axes with elevation γ (G4, G8).
    pub const fn has_elevation(self) -> bool {
        matches!(self.0, 4 | 8)
    }

    fn axis(self) -> Option<Axis> {
        match self.0 {
            1 | 5 => Some(Axis::Vertical),
            2 | 6 => Some(Axis::Tangential),
            3 | 7 => Some(Axis::Radial),
            4 | 8 => Some(Axis::Conic),
            _ => None,
        }
    }

    /// Leg base frames `T_0_Ai` (docs/model.md §1.3).
    pub fn frames(self, params: &CouplingParams) -> [Pose; 6] {
        std::array::from_fn(|i| {
            let (pos, beta) = attachment(i, params, self.is_pairwise());
            let rot = match self.axis() {
                Some(axis) => axis.rotation(beta, params.angle),
                None => rot_x(FRAC_PI_2) * rot_z(FRAC_PI_2),
            };
            Pose::new(rot, pos)
        })
    }

    /// `r_b,eff` (m): radius, or `√(r_b² + d_b²/4)` for pairwise couplings.
    pub fn effective_radius(self, params: &CouplingParams) -> f64 {
        effective_radius(params, self.is_pairwise())
    }
}

impl PlatformCoupling {
    /// Legs attached in three pairs (P4–P6).
    pub const fn is_pairwise(self) -> bool {
        matches!(self.0, 4..=6)
    }

    /// Coupling frames `T_P_Bi` (docs/model.md §1.4).
    pub fn frames(self, params: &CouplingParams) -> [Pose; 6] {
        std::array::from_fn(|i| {
            let (pos, beta) = attachment(i, params, self.is_pairwise());
            let rot = match self.0 {
                1 | 4 => Axis::Vertical.rotation(beta, 0.0),
                2 | 5 => Axis::Tangential.rotation(beta, 0.0),
                3 | 6 => Axis::Radial.rotation(beta, 0.0),
                _ => rot_y(FRAC_PI_2) * rot_x(params.angle),
            };
            Pose::new(rot, pos)
        })
    }

    /// `r_p,eff` (m).
    pub fn effective_radius(self, params: &CouplingParams) -> f64 {
        effective_radius(params, self.is_pairwise())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn z_axis(p: &Pose) -> Vector3<f64> {
        p.rot.column(2).into_owned()
    }

    #[test]
    fn base_axes_follow_table() {
        let params = CouplingParams { radius: 0.4, pair_distance: 0.1, angle: 0.5 };
        for g in BaseCoupling::all() {
            let frames = g.frames(&params);
            for (i, f) in frames.iter().enumerate() {
                let beta = if g.is_pairwise() { TAU * (i / 2) as f64 / 3.0 } else { TAU * i as f64 / 6.0 };
                let (s, c) = beta.sin_cos();
                let (sg, cg) = params.angle.sin_cos();
                let z = match g.number() {
                    1 | 5 => Vector3::z(),
                    2 | 6 => Vector3::new(-s, c, 0.0),
                    3 | 7 => Vector3::new(-c, -s, 0.0),
                    4 | 8 => Vector3::new(-c * sg, -s * sg, cg),
                    _ => -Vector3::y(),
                };
                assert!((z_axis(f) - z).norm() < 1e-14, "{g} leg {i}");
                assert!((f.rot.determinant() - 1.0).abs() < 1e-14);
            }
        }
    }

    #[test]
    fn pairwise_positions() {
        let params = CouplingParams { radius: 0.36, pair_distance: 0.1032, angle: 0.0 };
        let f = BaseCoupling::new(6).unwrap().frames(&params);
        assert!((f[0].pos - Vector3::new(0.36, -0.0516, 0.0)).norm() < 1e-15);
        assert!((f[1].pos - Vector3::new(0.36, 0.0516, 0.0)).norm() < 1e-15);
        // Both legs of a pair share the orientation.
        assert_eq!(f[2].rot, f[3].rot);
        let r = BaseCoupling::new(6).unwrap().effective_radius(&params);
        assert!((r - (0.36f64.powi(2) + 0.0516f64.powi(2)).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn p8_axis() {
        let params = CouplingParams { radius: 0.1, pair_distance: 0.0, angle: 0.3 };
        let f = PlatformCoupling::new(8).unwrap().frames(&params);
        let z = z_axis(&f[3]);
        assert!((z - Vector3::new(0.3f64.cos(), -0.3f64.sin(), 0.0)).norm() < 1e-14);
        assert!(PlatformCoupling::new(7).is_none());
    }
}
