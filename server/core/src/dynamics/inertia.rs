//! Inertial model of links, platform and payload (docs/model.md §3.4).
//!
//! Every body is described about the origin of its own frame by [`BodyInertia`]
//! (mass, first moment, inertia tensor). All three are linear in the material and
//! section data, and so is everything derived from them; link tubes enter only
//! through the two line densities of [`TubeCoefficients`], which makes a change of
//! section (docs/model.md §7) a linear combination of precomputed parts.

use std::ops::{Add, AddAssign, Mul};

use nalgebra::{Matrix3, Vector3};

use crate::math::{Pose, skew};
use crate::robot::chain::MIN_SEGMENT_LENGTH;
use crate::robot::{LegDh, Robot};

/// Cross-section of the identical tube used for every link segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TubeSection {
    /// Outer diameter `D` (m).
    pub outer_diameter: f64,
    /// Wall thickness `e` (m); `D/2` is a solid rod.
    pub wall_thickness: f64,
}

impl TubeSection {
    /// The docs/model.md §3.4 default: 80 mm and 5 mm divided by NLEG/2 = 3.
    pub const DEFAULT: TubeSection = TubeSection { outer_diameter: 0.08 / 3.0, wall_thickness: 0.005 / 3.0 };

    /// Outer radius `R_o = D/2` (m).
    #[inline]
    pub fn outer_radius(&self) -> f64 {
        0.5 * self.outer_diameter
    }

    /// Inner radius `R_i = R_o − e` (m), 0 for a solid rod (`e ≥ D/2`).
    #[inline]
    pub fn inner_radius(&self) -> f64 {
        (self.outer_radius() - self.wall_thickness).max(0.0)
    }

    /// Cross-section area `A = π(R_o² − R_i²)` (m², docs/model.md §3.5).
    #[inline]
    pub fn area(&self) -> f64 {
        let (ro, ri) = (self.outer_radius(), self.inner_radius());
        std::f64::consts::PI * (ro * ro - ri * ri)
    }

    /// Bending section modulus `W = π(R_o⁴ − R_i⁴)/(4R_o)` (m³, docs/model.md §3.5).
    #[inline]
    pub fn section_modulus(&self) -> f64 {
        let (ro, ri) = (self.outer_radius(), self.inner_radius());
        std::f64::consts::PI * (ro.powi(4) - ri.powi(4)) / (4.0 * ro)
    }

    /// Line densities of this section in a material of density `density` (kg/m³).
    #[inline]
    pub fn coefficients(&self, density: f64) -> TubeCoefficients {
        let (ro, ri) = (self.outer_radius(), self.inner_radius());
        let mass = density * self.area();
        TubeCoefficients { mass_per_length: mass, radial_per_length: mass * (ro * ro + ri * ri) }
    }
}

/// The two section quantities that tube inertias are linear in (docs/model.md §7.3).
///
/// A tube of length `L` has `m = λL`, axial moment `κL/2` and transverse moment
/// `κL/4 + λL³/12` about its centre, with `λ = ρA` and `κ = ρA(R_o² + R_i²)`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TubeCoefficients {
    /// `λ = ρA` (kg/m).
    pub mass_per_length: f64,
    /// `κ = ρA(R_o² + R_i²)` (kg·m).
    pub radial_per_length: f64,
}

impl TubeCoefficients {
    /// No tube material.
    pub const ZERO: TubeCoefficients = TubeCoefficients { mass_per_length: 0.0, radial_per_length: 0.0 };
}

/// Payload sphere at the end effector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Payload {
    /// Mass (kg).
    pub mass: f64,
    /// Sphere radius (m).
    pub sphere_radius: f64,
}

impl Payload {
    /// Robot-file default: 3 kg sphere of radius 0.06 m (the reference).
    pub const ROBOT_FILE_DEFAULT: Payload = Payload { mass: 3.0, sphere_radius: 0.06 };
    /// The HRC task payload: 2 kg (the paper).
    pub const HRC: Payload = Payload { mass: 2.0, sphere_radius: 0.06 };
}

/// Material and geometry from which all inertial parameters follow (docs/model.md §3.4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InertialModel {
    /// Link tube section.
    pub section: TubeSection,
    /// Material density ρ (kg/m³).
    pub density: f64,
    /// Platform disc thickness (m).
    pub platform_thickness: f64,
    /// Payload at the end effector.
    pub payload: Payload,
    /// Yield strength `R_e` (Pa).
    pub yield_strength: f64,
}

impl Default for InertialModel {
    /// Aluminium (2700 kg/m³, 300 MPa), default tube, 10 mm platform, robot-file payload.
    fn default() -> Self {
        Self {
            section: TubeSection::DEFAULT,
            density: 2700.0,
            platform_thickness: 0.010,
            payload: Payload::ROBOT_FILE_DEFAULT,
            yield_strength: 300e6,
        }
    }
}

impl InertialModel {
    /// Line densities of the link tubes (docs/model.md §3.4).
    #[inline]
    pub fn tube(&self) -> TubeCoefficients {
        self.section.coefficients(self.density)
    }
}

/// Rigid-body inertia about the origin O of the body's frame, in that frame (docs/model.md §3.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyInertia {
    /// Mass `m` (kg).
    pub mass: f64,
    /// First moment `h = m·r_S` (kg·m), `r_S` the centre of mass.
    pub h: Vector3<f64>,
    /// Inertia tensor `I_O` about O (kg·m²).
    pub i_o: Matrix3<f64>,
}

impl Default for BodyInertia {
    fn default() -> Self {
        Self::ZERO
    }
}

impl BodyInertia {
    /// A massless body.
    pub const ZERO: BodyInertia = BodyInertia {
        mass: 0.0,
        h: Vector3::new(0.0, 0.0, 0.0),
        i_o: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// From mass (kg), centre of mass `com` (m) and the inertia tensor `i_c` about it (kg·m²),
    /// shifted to O by Steiner: `I_O = I_C + m(‖c‖²I − ccᵀ)`.
    pub fn from_central(mass: f64, com: &Vector3<f64>, i_c: &Matrix3<f64>) -> Self {
        let steiner = (Matrix3::identity() * com.norm_squared() - com * com.transpose()) * mass;
        BodyInertia { mass, h: com * mass, i_o: i_c + steiner }
    }

    /// Centre of mass `r_S = h/m` (m); `None` for a massless body.
    pub fn com(&self) -> Option<Vector3<f64>> {
        (self.mass > 0.0).then(|| self.h / self.mass)
    }

    /// Inertia tensor about the centre of mass, `I_C = I_O + [h]×[h]×/m` (kg·m²);
    /// `None` for a massless body.
    pub fn central_inertia(&self) -> Option<Matrix3<f64>> {
        let s = skew(&self.h);
        (self.mass > 0.0).then(|| self.i_o + s * s / self.mass)
    }

    /// The same body expressed in a parent frame A, `pose = T_A_B` with B this body's frame:
    /// `h' = Rh + mp`, `I_O' = R I_O Rᵀ − m[p]×[p]× − [p]×[Rh]× − [Rh]×[p]×`.
    pub fn transformed(&self, pose: &Pose) -> Self {
        let g = pose.rot * self.h;
        let (sp, sg) = (skew(&pose.pos), skew(&g));
        BodyInertia {
            mass: self.mass,
            h: g + pose.pos * self.mass,
            i_o: pose.rot * self.i_o * pose.rot.transpose() - sp * sp * self.mass - sp * sg - sg * sp,
        }
    }

    /// Inertia components `[xx, yy, zz, xy, xz, yz]` of `I_O` (kg·m², docs/model.md §8.3 order).
    pub fn inertia_components(&self) -> [f64; 6] {
        let i = &self.i_o;
        [i[(0, 0)], i[(1, 1)], i[(2, 2)], i[(0, 1)], i[(0, 2)], i[(1, 2)]]
    }
}

impl Add for BodyInertia {
    type Output = BodyInertia;

    /// Two bodies rigidly joined (both about the same origin, same frame).
    fn add(self, o: BodyInertia) -> BodyInertia {
        BodyInertia { mass: self.mass + o.mass, h: self.h + o.h, i_o: self.i_o + o.i_o }
    }
}

impl AddAssign for BodyInertia {
    fn add_assign(&mut self, o: BodyInertia) {
        *self = *self + o;
    }
}

impl Mul<f64> for BodyInertia {
    type Output = BodyInertia;

    /// All inertial parameters scaled (linear combination of parts, docs/model.md §7.3).
    fn mul(self, s: f64) -> BodyInertia {
        BodyInertia { mass: self.mass * s, h: self.h * s, i_o: self.i_o * s }
    }
}

/// Thin-walled or solid tube from the frame origin to `r` (m), docs/model.md §3.4:
/// `m = λL`, CoM `c = r/2`, `I_O = R_S I_C R_Sᵀ + m(‖c‖²I − ccᵀ)` with the tube along x of `R_S`.
///
/// `I_C` is axisymmetric, so `R_S I_C R_Sᵀ` only depends on the axis `u = r/L`; the result equals
/// `(κL/4 + λL³/3)·I + (κL/4 − λL³/3)·uuᵀ`. Tubes shorter than 1e-9 m are massless.
pub fn tube_inertia(r: &Vector3<f64>, tube: &TubeCoefficients) -> BodyInertia {
    let len = r.norm();
    if len < MIN_SEGMENT_LENGTH {
        return BodyInertia::ZERO;
    }
    let mass = tube.mass_per_length * len;
    let transverse = 0.25 * tube.radial_per_length * len + mass * len * len / 3.0;
    let axial = 0.5 * tube.radial_per_length * len;
    let u = r / len;
    BodyInertia {
        mass,
        h: r * (0.5 * mass),
        i_o: Matrix3::identity() * transverse + u * u.transpose() * (axial - transverse),
    }
}

/// Link bodies 1..6 of one leg, each in its own MDH frame (index k − 1 for body k, docs/model.md §3.4):
/// a tube along the segment `r_k` for segment bodies, zero for body 6 and segment-less bodies.
/// The `d1` segment belongs to the fixed base and carries no mass.
pub fn leg_inertia(dh: &LegDh, tube: &TubeCoefficients) -> [BodyInertia; 6] {
    let mut bodies = [BodyInertia::ZERO; 6];
    for k in 1..=5 {
        bodies[k - 1] = tube_inertia(&dh.segment_vector(k), tube);
    }
    bodies
}

/// Platform with payload about P in the platform frame (docs/model.md §3.4): disc of radius
/// `radius` (m) and the model's thickness, `m = ρπr²t`, `I = diag(¼, ¼, ½)·m r²` (no thickness
/// term); a tube P → E of line densities `tube` if `r_P_E ≠ 0`; the payload sphere at E with
/// `I = (2/5)m r² I₃`, rotated by `R_P_E` and shifted to P.
pub fn platform_inertia(
    radius: f64,
    t_p_e: &Pose,
    model: &InertialModel,
    tube: &TubeCoefficients,
) -> BodyInertia {
    let disc_mass = model.density * std::f64::consts::PI * radius * radius * model.platform_thickness;
    let j = disc_mass * radius * radius;
    let disc = BodyInertia {
        mass: disc_mass,
        h: Vector3::zeros(),
        i_o: Matrix3::from_diagonal(&Vector3::new(0.25 * j, 0.25 * j, 0.5 * j)),
    };
    let p = &model.payload;
    let sphere = Matrix3::identity() * (0.4 * p.mass * p.sphere_radius * p.sphere_radius);
    let payload =
        BodyInertia::from_central(p.mass, &t_p_e.pos, &(t_p_e.rot * sphere * t_p_e.rot.transpose()));
    disc + tube_inertia(&t_p_e.pos, tube) + payload
}

/// Inertial parameters of a whole robot (docs/model.md §3.4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotInertia {
    /// Per leg i, bodies 1..6 in their MDH frames (index k − 1); legs differ when mirrored.
    pub legs: [[BodyInertia; 6]; 6],
    /// Platform including payload, about P in the platform frame.
    pub platform: BodyInertia,
}

impl RobotInertia {
    /// The inertial model of `robot` with the links of `model.section` (docs/model.md §3.4).
    pub fn new(robot: &Robot, model: &InertialModel) -> Self {
        Self::with_tube(robot, model, &model.tube())
    }

    /// As [`RobotInertia::new`] but with the link tubes (legs and P → E) given by `tube`;
    /// the disc and the payload come from `model`. The result is affine in `tube`, so
    /// `with_tube(c) = with_tube(0) + c_λ·(with_tube(e_λ) − with_tube(0)) + c_κ·(…)` (docs/model.md §7.3).
    pub fn with_tube(robot: &Robot, model: &InertialModel, tube: &TubeCoefficients) -> Self {
        RobotInertia {
            legs: robot.legs.map(|dh| leg_inertia(&dh, tube)),
            platform: platform_inertia(robot.platform.radius, &robot.t_p_e, model, tube),
        }
    }

    /// `body_masses` (kg): leg bodies 1..6 of leg 1, then the platform including the payload.
    pub fn body_masses(&self) -> [f64; 7] {
        let mut m = [0.0; 7];
        for (mk, b) in m.iter_mut().zip(&self.legs[0]) {
            *mk = b.mass;
        }
        m[6] = self.platform.mass;
        m
    }

    /// Moved mass `Σ_i Σ_k m_i,k + m_platform` (kg; `6·Σm_k + m_platform` for identical legs).
    pub fn moved_mass(&self) -> f64 {
        self.legs.iter().flatten().map(|b| b.mass).sum::<f64>() + self.platform.mass
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::case_a::case_a;
    use crate::math::{rot_x, rot_y, rot_z};
    use crate::robot::LegChain;

    fn assert_body(b: &BodyInertia, m: f64, h: [f64; 3], i: [f64; 6]) {
        // Printed to 9 significant digits: relative 1e-6 (exact zeros to 1e-15).
        let rel = |a: f64, e: f64| (a - e).abs() <= 1e-6 * e.abs() + 1e-15;
        assert!(rel(b.mass, m), "mass {} vs {m}", b.mass);
        for k in 0..3 {
            assert!(rel(b.h[k], h[k]), "h[{k}] {} vs {}", b.h[k], h[k]);
        }
        let c = b.inertia_components();
        for k in 0..6 {
            assert!(rel(c[k], i[k]), "I[{k}] {} vs {}", c[k], i[k]);
        }
    }

    #[test]
    fn case_a_inertial_parameters() {
        let robot = case_a();
        let inertia = RobotInertia::new(&robot, &InertialModel::default());
        for leg in &inertia.legs {
            assert_body(
                &leg[0],
                0.0848230016,
                [0.0101787602, 0.0, 0.0],
                [1.33124989e-05, 0.00163525788, 0.00163525788, 0.0, 0.0, 0.0],
            );
            assert_body(
                &leg[2],
                0.199334054,
                [0.0562122032, 0.0, 0.0],
                [3.12843723e-05, 0.0211514306, 0.0211514306, 0.0, 0.0, 0.0],
            );
            for k in [1, 3, 4, 5] {
                assert_eq!(leg[k], BodyInertia::ZERO, "body {}", k + 1);
            }
        }
        assert_body(
            &inertia.platform,
            3.22900867,
            [0.0; 3],
            [0.00447457178, 0.00447457178, 0.00462914356, 0.0, 0.0, 0.0],
        );
        let m = inertia.body_masses();
        assert_eq!(m[1], 0.0);
        assert!((inertia.moved_mass() - (6.0 * (m[0] + m[2]) + m[6])).abs() < 1e-12);
    }

    #[test]
    fn tube_matches_segment_frame_formula() {
        // Generic segment: compare with the literal R_S form of docs/model.md §3.4.
        let dh = LegChain::Rrrs.mdh(&[0.2, 0.3, 0.25, 0.7, 1.1, 0.4, 0.05, 0.03, -0.04, 0.1]);
        let section = TubeSection { outer_diameter: 0.03, wall_thickness: 0.004 };
        let rho = 2700.0;
        let (ro, ri) = (section.outer_radius(), section.inner_radius());
        let bodies = leg_inertia(&dh, &section.coefficients(rho));
        for k in 1..=3 {
            let (a, d, alpha) = (dh.a[k], dh.d[k], dh.alpha[k]);
            let len = dh.segment_length(k);
            let m = std::f64::consts::PI * rho * len * (ro * ro - ri * ri);
            let c = dh.segment_vector(k) / 2.0;
            let rs = rot_x(alpha) * rot_y(-d.atan2(a));
            let t = m * (ro * ro + ri * ri + len * len / 3.0) / 4.0;
            let ic = Matrix3::from_diagonal(&Vector3::new(m * (ro * ro + ri * ri) / 2.0, t, t));
            let io =
                rs * ic * rs.transpose() + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * m;
            let b = &bodies[k - 1];
            assert!((b.mass - m).abs() < 1e-15);
            assert!((b.h - c * m).norm() < 1e-15);
            assert!((b.i_o - io).norm() < 1e-15 * io.norm().max(1.0), "body {k}");
            assert!((b.central_inertia().unwrap() - rs * ic * rs.transpose()).norm() < 1e-15);
        }
        // RRRS bodies 4, 5 have no segment; body 6 never has one.
        assert_eq!(&bodies[3..], &[BodyInertia::ZERO; 3]);
    }

    #[test]
    fn tube_is_linear_in_section_coefficients() {
        let r = Vector3::new(0.1, -0.2, 0.3);
        let (l, k) = (0.7, 1.3);
        let sum = tube_inertia(&r, &TubeCoefficients { mass_per_length: 1.0, radial_per_length: 0.0 }) * l
            + tube_inertia(&r, &TubeCoefficients { mass_per_length: 0.0, radial_per_length: 1.0 }) * k;
        let direct = tube_inertia(&r, &TubeCoefficients { mass_per_length: l, radial_per_length: k });
        assert!((sum.mass - direct.mass).abs() < 1e-15);
        assert!((sum.h - direct.h).norm() < 1e-15);
        assert!((sum.i_o - direct.i_o).norm() < 1e-15);
    }

    #[test]
    fn transformed_preserves_central_inertia() {
        let b = BodyInertia::from_central(
            1.7,
            &Vector3::new(0.1, 0.2, -0.05),
            &Matrix3::new(0.02, 0.001, -0.002, 0.001, 0.03, 0.0005, -0.002, 0.0005, 0.025),
        );
        let pose = Pose::new(rot_z(0.4) * rot_x(-1.1), Vector3::new(0.3, -0.1, 0.2));
        let t = b.transformed(&pose);
        let rot = pose.rot;
        assert!((t.com().unwrap() - (rot * b.com().unwrap() + pose.pos)).norm() < 1e-14);
        let ic = rot * b.central_inertia().unwrap() * rot.transpose();
        assert!((t.central_inertia().unwrap() - ic).norm() < 1e-14);
    }

    #[test]
    fn platform_tube_and_offset_payload() {
        let model = InertialModel::default();
        let tube = model.tube();
        let t_p_e = Pose::new(rot_x(0.3), Vector3::new(0.0, 0.02, 0.1));
        let plf = platform_inertia(0.05, &t_p_e, &model, &tube);
        let disc = model.density * std::f64::consts::PI * 0.05 * 0.05 * 0.01;
        let tube_mass = tube.mass_per_length * t_p_e.pos.norm();
        assert!((plf.mass - (disc + tube_mass + 3.0)).abs() < 1e-14);
        let h = t_p_e.pos * (3.0 + 0.5 * tube_mass);
        assert!((plf.h - h).norm() < 1e-15);
        // Sphere term is rotation invariant: the reference's Rᵀ I R gives the same tensor.
        let other = Pose::new(rot_x(-0.3), t_p_e.pos);
        assert!((platform_inertia(0.05, &other, &model, &tube).i_o - plf.i_o).norm() < 1e-16);
    }
}
