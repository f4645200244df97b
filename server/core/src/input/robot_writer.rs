//! The robot file (docs/interfaces.md §1) written from a [`RobotSpec`]: the inverse of
//! [`super::parse_robot_file`] for everything the file can hold.
//!
//! Every value is written, defaults included, so that a file does not depend on the defaults of
//! the version that reads it. Lengths, masses and densities are written as Rust's shortest
//! round-trip decimals and read back bit for bit. Angles are written in degrees, as the shortest
//! decimal that reads back as the same radian value where one exists next to `r·180/π`, and else
//! to within an ulp or two; a file read and written again is therefore written identically.

use std::fmt::Write as _;

use crate::analysis::RobotSpec;
use crate::robot::chain::DhKind;
use crate::robot::geometry::{GRAVITY_WORLD, Mounting};

/// Why a [`RobotSpec`] cannot be written as a robot file.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RobotWriteError {
    /// A value the file format has no key for differs from the value the parser implies.
    #[error("{0} cannot be written to a robot file (docs/interfaces.md §1 has no key for it)")]
    NotRepresentable(&'static str),
    /// A value is NaN or infinite; the key names it.
    #[error("{key}: not finite ({value})")]
    NonFinite {
        /// Full key path (`robot.base.radius`).
        key: String,
        /// The value.
        value: f64,
    },
}

/// A value as TOML text: the shortest decimal that reads back as the same `f64`.
fn number(key: &str, value: f64) -> Result<String, RobotWriteError> {
    if value.is_finite() {
        Ok(format!("{value:?}"))
    } else {
        Err(RobotWriteError::NonFinite { key: key.to_owned(), value })
    }
}

/// `[a, b, …]` of [`number`]s.
fn array(key: &str, values: &[f64]) -> Result<String, RobotWriteError> {
    let items = values.iter().map(|&v| number(key, v)).collect::<Result<Vec<_>, _>>()?;
    Ok(format!("[{}]", items.join(", ")))
}

/// Neighbours of `r·180/π` tried for an exact degree value ([`degrees`]), on each side.
const DEGREE_NEIGHBOURS: usize = 4;

/// Radians `r` as degrees (the unit of every angle in the file): of `r.to_degrees()` and its
/// [`DEGREE_NEIGHBOURS`] neighbouring doubles on each side, the one with the shortest text whose
/// `to_radians()` (what the parser computes) is exactly `r`, the nearest on ties; if none is,
/// `r.to_degrees()`.
fn degrees(r: f64) -> f64 {
    let d0 = r.to_degrees();
    let (mut down, mut up) = (d0, d0);
    let mut candidates = vec![d0];
    for _ in 0..DEGREE_NEIGHBOURS {
        (down, up) = (down.next_down(), up.next_up());
        candidates.extend([down, up]);
    }
    candidates
        .into_iter()
        .filter(|d| d.to_radians() == r)
        .min_by_key(|d| format!("{d:?}").len())
        .unwrap_or(d0)
}

/// [`degrees`] of every entry.
fn degrees_all<const N: usize>(values: [f64; N]) -> [f64; N] {
    values.map(degrees)
}

/// The lines of one table under construction.
struct TableText<'a> {
    out: &'a mut String,
    path: &'static str,
}

impl<'a> TableText<'a> {
    /// Starts `[path]` (after a blank line, except at the top).
    fn new(out: &'a mut String, path: &'static str) -> Self {
        if !out.is_empty() {
            out.push('\n');
        }
        let _ = writeln!(out, "[{path}]");
        TableText { out, path }
    }

    fn key(&self, k: &str) -> String {
        format!("{}.{k}", self.path)
    }

    fn text(&mut self, k: &str, value: &str) {
        let _ = writeln!(self.out, "{k} = {value}");
    }

    fn number(&mut self, k: &str, value: f64) -> Result<(), RobotWriteError> {
        let v = number(&self.key(k), value)?;
        self.text(k, &v);
        Ok(())
    }

    fn array(&mut self, k: &str, values: &[f64]) -> Result<(), RobotWriteError> {
        let v = array(&self.key(k), values)?;
        self.text(k, &v);
        Ok(())
    }
}

/// Writes `spec` as robot-file text (docs/interfaces.md §1) that [`super::parse_robot_file`] reads
/// back as the same robot: structure and mounting; the free MDH parameters of the leg chain
/// (lengths in m, α in deg); base and platform coupling parameters, base position and z
/// rotation; end effector; link section, density and platform thickness; payload; the joint
/// limits and the per-leg IK start (`[robot.assembly]`) if the spec has them. The yield strength
/// is not part of the file.
///
/// Fails for what the format cannot hold: a base tilt (only `rotation_z` exists), gravity other
/// than [`GRAVITY_WORLD`], and non-finite values.
pub fn write_robot_file(spec: &RobotSpec) -> Result<String, RobotWriteError> {
    let d = &spec.description;
    if d.base_rotation.x != 0.0 || d.base_rotation.y != 0.0 {
        return Err(RobotWriteError::NotRepresentable("a base tilt (base_rotation x, y)"));
    }
    if d.gravity != GRAVITY_WORLD {
        return Err(RobotWriteError::NotRepresentable("gravity other than [0, 0, -9.81] m/s²"));
    }
    let mut out = String::new();
    let s = d.structure;

    let mut t = TableText::new(&mut out, "robot");
    t.text("leg_chain", &format!("\"{}\"", s.chain.short_name()));
    t.text("base_coupling", &format!("\"{}\"", s.base));
    t.text("platform_coupling", &format!("\"{}\"", s.platform));
    let mounting = match d.mounting {
        Mounting::Floor => "floor",
        Mounting::Ceiling => "ceiling",
    };
    t.text("mounting", &format!("\"{mounting}\""));
    t.text("mirror_legs", if s.mirror { "true" } else { "false" });

    let mut t = TableText::new(&mut out, "robot.leg");
    for p in s.chain.pkin() {
        let j = p.joint - 1;
        let value = match p.kind {
            DhKind::A => d.leg.a[j],
            DhKind::Alpha => degrees(d.leg.alpha[j]),
            DhKind::D => d.leg.d[j],
        };
        t.number(&p.name(), value)?;
    }

    let mut t = TableText::new(&mut out, "robot.base");
    t.number("radius", d.base.radius)?;
    if s.base.is_pairwise() {
        t.number("pair_distance", d.base.pair_distance)?;
    }
    if s.base.has_elevation() {
        t.number("elevation", degrees(d.base.angle))?;
    }
    t.array("position", d.base_position.as_slice())?;
    t.number("rotation_z", degrees(d.base_rotation.z))?;

    let mut t = TableText::new(&mut out, "robot.platform");
    t.number("radius", d.platform.radius)?;
    if s.platform.is_pairwise() {
        t.number("pair_distance", d.platform.pair_distance)?;
    }
    if s.platform.number() == 8 {
        t.number("axis_angle", degrees(d.platform.angle))?;
    }

    let mut t = TableText::new(&mut out, "robot.end_effector");
    t.array("position", d.ee_position.as_slice())?;
    t.array("rotation", &degrees_all(d.ee_rotation.into()))?;

    let inertia = &spec.inertia;
    let mut t = TableText::new(&mut out, "robot.links");
    t.number("outer_diameter", inertia.section.outer_diameter)?;
    t.number("wall_thickness", inertia.section.wall_thickness)?;
    t.number("density", inertia.density)?;
    t.number("platform_thickness", inertia.platform_thickness)?;

    let mut t = TableText::new(&mut out, "robot.payload");
    t.number("mass", inertia.payload.mass)?;
    t.number("sphere_radius", inertia.payload.sphere_radius)?;

    if let Some(limits) = &spec.joint_limits {
        let mut t = TableText::new(&mut out, "robot.joint_limits");
        t.array("lower", &degrees_all(limits.lower))?;
        t.array("upper", &degrees_all(limits.upper))?;
    }

    if let Some(start) = &spec.ik_start {
        let t = TableText::new(&mut out, "robot.assembly");
        let key = t.key("start_deg");
        let rows = start.iter().map(|leg| array(&key, &degrees_all(*leg))).collect::<Result<Vec<_>, _>>()?;
        let _ = writeln!(out, "start_deg = [\n    {},\n]", rows.join(",\n    "));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;
    use crate::analysis::{PoseQuery, analyze_pose};
    use crate::dynamics::{Payload, TubeSection};
    use crate::fixtures::case_a::{CASE_A_POSE, CASE_A_Q, case_a_spec};
    use crate::fixtures::robots::rrrs_spec;
    use crate::input::parse_robot_file;
    use crate::robot::JointLimits;
    use crate::robot::catalog::Catalog;
    use crate::robot::params::{ParameterLayout, ParameterSettings};

    /// Angles in rad that went through degrees: within a few ulp.
    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-14 * a.abs().max(1.0)
    }

    fn close_all(a: &[f64], b: &[f64]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| close(*x, *y))
    }

    /// `back` is `spec`: every length, mass and flag bit for bit, every angle to an ulp or two.
    fn assert_same_robot(spec: &RobotSpec, back: &RobotSpec) {
        let (a, b) = (&spec.description, &back.description);
        let name = a.structure.to_string();
        assert_eq!((a.structure, a.mounting, a.gravity), (b.structure, b.mounting, b.gravity), "{name}");
        assert_eq!((a.leg.a, a.leg.d), (b.leg.a, b.leg.d), "{name}");
        assert!(close_all(&a.leg.alpha, &b.leg.alpha), "{name}: {:?} vs {:?}", a.leg.alpha, b.leg.alpha);
        for (x, y) in [(&a.base, &b.base), (&a.platform, &b.platform)] {
            assert_eq!((x.radius, x.pair_distance), (y.radius, y.pair_distance), "{name}");
            assert!(close(x.angle, y.angle), "{name}");
        }
        assert_eq!((a.base_position, a.ee_position), (b.base_position, b.ee_position), "{name}");
        assert!(close_all(a.base_rotation.as_slice(), b.base_rotation.as_slice()), "{name}");
        assert!(close_all(a.ee_rotation.as_slice(), b.ee_rotation.as_slice()), "{name}");
        let (i, j) = (&spec.inertia, &back.inertia);
        assert_eq!(
            (i.section, i.density, i.platform_thickness, i.payload),
            (j.section, j.density, j.platform_thickness, j.payload)
        );
        assert_eq!(spec.joint_limits.is_some(), back.joint_limits.is_some(), "{name}");
        if let (Some(x), Some(y)) = (spec.joint_limits, back.joint_limits) {
            assert!(close_all(&x.lower, &y.lower) && close_all(&x.upper, &y.upper), "{name}");
        }
        assert_eq!(spec.ik_start.is_some(), back.ik_start.is_some(), "{name}");
        if let (Some(x), Some(y)) = (spec.ik_start, back.ik_start) {
            assert!(close_all(x.as_flattened(), y.as_flattened()), "{name}");
        }
    }

    fn round_trip(spec: &RobotSpec) -> RobotSpec {
        let text = write_robot_file(spec).unwrap_or_else(|e| panic!("{e}"));
        let back = parse_robot_file(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
        assert_same_robot(spec, &back);
        // A robot read from a file is written and read back exactly.
        let again = write_robot_file(&back).unwrap();
        assert_eq!(parse_robot_file(&again).unwrap(), back, "{again}");
        assert_eq!(write_robot_file(&back).unwrap(), again);
        back
    }

    #[test]
    fn fixture_robots_round_trip() {
        round_trip(&case_a_spec());
        round_trip(&rrrs_spec());
        let mut spec = case_a_spec();
        spec.inertia.section = TubeSection { outer_diameter: 0.031, wall_thickness: 0.0024 };
        spec.inertia.payload = Payload::HRC;
        spec.inertia.density = 7850.0;
        spec.joint_limits =
            Some(JointLimits { lower: [-0.5, -6.0, -6.0, -6.0, -6.0, -6.0], upper: [2.5; 6] });
        spec.ik_start =
            Some(std::array::from_fn(|i| std::array::from_fn(|j| 0.1 * i as f64 - 0.37 * j as f64)));
        round_trip(&spec);
    }

    #[test]
    fn synthesized_robots_of_every_coupling_family_round_trip() {
        // HRC layouts: ceiling mounting, base height and z rotation, every coupling parameter.
        let catalog = Catalog::builtin();
        let settings = ParameterSettings::hrc();
        for name in
            ["6-RUS:G6P4", "6-RRRS:G8P4", "6-RURU:G5P5", "6-RUUR:G4P8", "6-RRUU:G8P4", "6-RUS:G6P4:mirror"]
        {
            let (entry, structure) = catalog.resolve_structure(name).unwrap();
            let layout = ParameterLayout::new(structure, &entry.fixed_alphas, &settings).unwrap();
            let p: Vec<f64> =
                layout.parameters().iter().map(|q| q.lower + 0.37 * (q.upper - q.lower)).collect();
            let spec = RobotSpec {
                description: layout.to_robot(&p).unwrap(),
                inertia: crate::dynamics::InertialModel { payload: Payload::HRC, ..Default::default() },
                joint_limits: None,
                ik_start: Some([[0.25, -1.0, 0.5, 2.0, -0.125, 3.0]; 6]),
            };
            let back = round_trip(&spec);
            assert_eq!(back.description.mounting, Mounting::Ceiling, "{name}");
        }
    }

    #[test]
    fn the_ik_start_picks_the_assembly_mode() {
        // The written start angles (the Case A solution, given to 9 digits) lead every leg to
        // the Case A branch at the Case A pose.
        let query = PoseQuery { pose: CASE_A_POSE, ..PoseQuery::default() };
        let mut spec = case_a_spec();
        spec.ik_start = Some(CASE_A_Q);
        let back = round_trip(&spec);
        let a = analyze_pose(&back, &query).unwrap();
        for (leg, want) in a.q.iter().zip(&CASE_A_Q) {
            for (q, w) in leg.iter().zip(want) {
                assert!((crate::math::wrap_angle(q - w)).abs() < 1e-6, "{q} vs {w}");
            }
        }
        // A per-leg start overrides the query's.
        let other = PoseQuery { start: [1.0; 6], ..query };
        assert_eq!(analyze_pose(&back, &other).unwrap().q, a.q);
    }

    #[test]
    fn degrees_read_back_exactly_where_possible() {
        use std::f64::consts::{FRAC_PI_2, PI};
        assert_eq!(format!("{:?}", degrees(90f64.to_radians())), "90.0");
        assert_eq!(format!("{:?}", degrees(-180f64.to_radians())), "-180.0");
        assert_eq!(degrees(0.0), 0.0);
        for k in 0..1000 {
            let r = (k as f64 * 0.7310585786300049).sin() * PI + 1e-3 * FRAC_PI_2;
            let d = degrees(r);
            assert!((d - r.to_degrees()).abs() <= 1e-12 * r.to_degrees().abs().max(1.0), "{r}");
            // What the parser makes of it is written so that it reads back exactly.
            let read = d.to_radians();
            assert_eq!(degrees(read).to_radians(), read, "{r}");
        }
    }

    #[test]
    fn what_the_format_cannot_hold_is_an_error() {
        let mut spec = case_a_spec();
        spec.description.base_rotation.x = 0.1;
        assert!(matches!(write_robot_file(&spec), Err(RobotWriteError::NotRepresentable(_))));
        let mut spec = case_a_spec();
        spec.description.gravity = Vector3::new(0.0, 0.0, -1.62);
        assert!(matches!(write_robot_file(&spec), Err(RobotWriteError::NotRepresentable(_))));
        let mut spec = case_a_spec();
        spec.description.platform.radius = f64::NAN;
        let e = write_robot_file(&spec).unwrap_err();
        assert_eq!(e.to_string(), "robot.platform.radius: not finite (NaN)");
        let mut spec = case_a_spec();
        spec.ik_start = Some([[f64::INFINITY; 6]; 6]);
        assert!(write_robot_file(&spec).unwrap_err().to_string().starts_with("robot.assembly.start_deg"));
    }
}
