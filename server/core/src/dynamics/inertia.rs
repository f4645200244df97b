//! Inertial model of links, platform and payload (SPEC.md §3.4).

/// Cross-section of the identical tube used for every link segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TubeSection {
    /// Outer diameter `D` (m).
    pub outer_diameter: f64,
    /// Wall thickness `e` (m); `D/2` is a solid rod.
    pub wall_thickness: f64,
}

impl TubeSection {
    /// The SPEC.md §3.4 default: 80 mm and 5 mm divided by NLEG/2 = 3.
    pub const DEFAULT: TubeSection = TubeSection { outer_diameter: 0.08 / 3.0, wall_thickness: 0.005 / 3.0 };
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

/// Material and geometry from which all inertial parameters follow (SPEC.md §3.4).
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
