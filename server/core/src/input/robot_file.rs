//! The robot file (docs/interfaces.md §1): one concrete robot as TOML text, parsed into a
//! [`RobotSpec`] with SI units and radians inside.
//!
//! The text is read into a TOML table tree and walked section by section, so every error
//! names its full key path (`robot.links.outer_diameter: must be positive`) and has a kind
//! ([`RobotFileError`]). The walker plays the role of `deny_unknown_fields` raw structs
//! plus a validation pass: which keys exist depends on the structure (the free MDH
//! parameters of the leg chain, the parameters of each coupling), so the structure is
//! read first and decides what the other sections may contain. An error in one element of
//! an array names the array (`robot.base.position: expected an array of 3 numbers, found a
//! string at index 1`).
//!
//! A parameter the structure does not use (`pair_distance` on G1, `a3` for 6-RUS) is an
//! error unless it is written with exactly the value the structure implies (the fixed
//! MDH entry of the chain; 0 for a coupling parameter): the docs/interfaces.md §1 example
//! itself writes `elevation = 0.0` for G6 and `axis_angle = 0.0` for P4.

use nalgebra::Vector3;
use toml::Table;

use super::reader::{self, Section, file_error};
use crate::analysis::RobotSpec;
use crate::dynamics::{InertialModel, Payload, TubeSection};
use crate::robot::catalog::{Catalog, CatalogEntry, CatalogError};
use crate::robot::chain::{DhKind, DhParam, LegChain, LegDh, MIN_SEGMENT_LENGTH, UnknownChain};
use crate::robot::coupling::{BaseCoupling, CouplingParams, PlatformCoupling, UnknownCoupling};
use crate::robot::geometry::{GRAVITY_WORLD, JointLimits, Mounting, RobotDescription};
use crate::robot::structure::Structure;

/// Default cone elevation γ of G4 and G8 when `robot.base.elevation` is omitted (deg, docs/model.md §1.3).
pub const DEFAULT_ELEVATION_DEG: f64 = 30.0;

/// Tolerance for "written with the value the structure implies" (m or rad).
const FIXED_VALUE_TOL: f64 = 1e-9;

file_error! {
    /// Why a robot file was rejected. Every variant except [`RobotFileError::Syntax`] names the
    /// full key path (`robot.base.radius`) in its message.
    pub enum RobotFileError {
        /// A parameter that the leg chain, the coupling or the catalog row does not leave free
        /// (`pair_distance` on G1, `a3` for 6-RUS, `mirror_legs` without G6); the reason names
        /// which structure element fixes or lacks it.
        NotApplicable,
        /// The coupling combination is not defined for the leg chain (no catalog row, docs/model.md
        /// §1.6); the reason is the catalog's explanation.
        UndefinedCoupling,
        /// The structure is rejected by the catalog as rank-deficient (docs/model.md §1.6); the key is
        /// `robot.platform_coupling`.
        RankDeficient,
        /// The catalog rejects the structure for another reason (docs/model.md §1.6 admission rules).
        Inadmissible,
    }
}

type Result<T> = std::result::Result<T, RobotFileError>;

/// Parses robot-file text (docs/interfaces.md §1) into a [`RobotSpec`]: degrees → radians, the
/// docs/model.md §1.3/§1.4 coupling defaults, the §3.4 inertial defaults, gravity [`GRAVITY_WORLD`],
/// and catalog admission of the structure (docs/model.md §1.6).
pub fn parse_robot_file(text: &str) -> Result<RobotSpec> {
    let root: Table = reader::parse(text)?;
    let root = Section::root(&root);
    root.check_keys(&["robot"])?;
    let robot = root.required_table("robot")?;
    robot.check_keys(&[
        "leg_chain",
        "base_coupling",
        "platform_coupling",
        "mounting",
        "mirror_legs",
        "leg",
        "base",
        "platform",
        "end_effector",
        "links",
        "payload",
        "joint_limits",
        "assembly",
    ])?;

    let structure = read_structure(&robot)?;
    let entry = admit(&structure)?;
    let mounting = read_mounting(&robot)?;
    let leg = read_leg(&robot.required_table("leg")?, structure.chain, &entry)?;
    let (base, base_position, rotation_z) = read_base(&robot.required_table("base")?, structure.base)?;
    let platform = read_platform(&robot.required_table("platform")?, structure.platform)?;
    let (ee_position, ee_rotation) = match robot.table("end_effector")? {
        Some(ee) => read_end_effector(&ee)?,
        None => (Vector3::zeros(), Vector3::zeros()),
    };
    let mut inertia = InertialModel::default();
    if let Some(links) = robot.table("links")? {
        read_links(&links, &mut inertia)?;
    }
    if let Some(payload) = robot.table("payload")? {
        inertia.payload = read_payload(&payload)?;
    }
    let joint_limits = robot.table("joint_limits")?.map(|s| read_joint_limits(&s)).transpose()?;
    let ik_start = robot.table("assembly")?.map(|s| read_assembly(&s)).transpose()?;

    let description = RobotDescription {
        structure,
        leg,
        base,
        platform,
        mounting,
        base_position,
        base_rotation: Vector3::new(0.0, 0.0, rotation_z),
        ee_position,
        ee_rotation,
        gravity: GRAVITY_WORLD,
    };
    Ok(RobotSpec { description, inertia, joint_limits, ik_start })
}

// ---------------------------------------------------------------------------------------------
// Sections

fn read_structure(robot: &Section<'_>) -> Result<Structure> {
    let chain_key = "leg_chain";
    let chain: LegChain = robot
        .required_string(chain_key)?
        .parse()
        .map_err(|e: UnknownChain| robot.invalid(chain_key, e.to_string()))?;
    let base_key = "base_coupling";
    let base: BaseCoupling = robot
        .required_string(base_key)?
        .parse()
        .map_err(|e: UnknownCoupling| robot.invalid(base_key, e.to_string()))?;
    let platform_key = "platform_coupling";
    let platform: PlatformCoupling = robot
        .required_string(platform_key)?
        .parse()
        .map_err(|e: UnknownCoupling| robot.invalid(platform_key, e.to_string()))?;
    let mirror = robot.boolean("mirror_legs")?.unwrap_or(false);
    if mirror && base.number() != 6 {
        return Err(not_applicable(
            robot,
            "mirror_legs",
            format!("the mirror option exists for base coupling G6 only, not {base} (docs/model.md §1.5)"),
        ));
    }
    Ok(Structure { chain, base, platform, mirror })
}

fn read_mounting(robot: &Section<'_>) -> Result<Mounting> {
    let key = "mounting";
    let name = robot.required_string(key)?;
    if name.eq_ignore_ascii_case("floor") {
        Ok(Mounting::Floor)
    } else if name.eq_ignore_ascii_case("ceiling") {
        Ok(Mounting::Ceiling)
    } else {
        Err(robot.invalid(key, format!("unknown mounting `{name}` (expected `floor` or `ceiling`)")).into())
    }
}

/// `[robot.leg]`: the free MDH parameters of the chain (`pkin`, docs/model.md §1.2), 0 when omitted.
/// Free angles that the catalog row fixes (`p` → 0, `o` → π/2) take that value and must match it
/// if written.
fn read_leg(leg: &Section<'_>, chain: LegChain, entry: &CatalogEntry) -> Result<LegDh> {
    let free = chain.pkin();
    let free_names = free.iter().map(DhParam::name).collect::<Vec<_>>().join(", ");
    let fixed = chain.mdh(&vec![0.0; free.len()]);
    let mut pkin = vec![0.0; free.len()];
    let mut given = vec![false; free.len()];
    for key in leg.table.keys() {
        let Some(param) = parse_dh_name(key) else {
            return Err(RobotFileError::UnknownKey { key: leg.key(key), allowed: free_names.clone() });
        };
        let value = leg.required_number(key)?;
        let (value, unit) = match param.kind {
            DhKind::Alpha => (value.to_radians(), "°"),
            DhKind::A | DhKind::D => (value, " m"),
        };
        if let Some(i) = free.iter().position(|p| *p == param) {
            pkin[i] = value;
            given[i] = true;
            continue;
        }
        let j = param.joint - 1;
        let fixed_value = match param.kind {
            DhKind::A => fixed.a[j],
            DhKind::Alpha => fixed.alpha[j],
            DhKind::D => fixed.d[j],
        };
        if (value - fixed_value).abs() > FIXED_VALUE_TOL {
            let shown = if param.kind == DhKind::Alpha { fixed_value.to_degrees() } else { fixed_value };
            return Err(not_applicable(
                leg,
                key,
                format!(
                    "not a free parameter of the 6-{chain} chain, which fixes it to {shown}{unit} \
                     (free: {free_names})"
                ),
            ));
        }
    }

    for (i, param) in free.iter().enumerate().filter(|(_, p)| p.kind == DhKind::Alpha) {
        let Some(required) = entry.fixed_alphas.get(param.joint) else { continue };
        if given[i] && (pkin[i] - required).abs() > FIXED_VALUE_TOL {
            return Err(not_applicable(
                leg,
                &param.name(),
                format!("fixed to {}° by the structure catalog row {}", required.to_degrees(), entry.name),
            ));
        }
        pkin[i] = required;
    }

    let dh = chain.mdh(&pkin);
    if dh.reach() < MIN_SEGMENT_LENGTH {
        return Err(RobotFileError::InvalidValue {
            key: leg.path.clone(),
            reason: "the leg has no links: all its lengths and offsets (a, d) are zero".to_string(),
        });
    }
    Ok(dh)
}

/// `a2`, `alpha4`, `d1` → the MDH parameter (joints 1..6), any joint of any chain.
fn parse_dh_name(name: &str) -> Option<DhParam> {
    let (kind, joint) = if let Some(j) = name.strip_prefix("alpha") {
        (DhKind::Alpha, j)
    } else if let Some(j) = name.strip_prefix('a') {
        (DhKind::A, j)
    } else if let Some(j) = name.strip_prefix('d') {
        (DhKind::D, j)
    } else {
        return None;
    };
    match joint.as_bytes() {
        [c @ b'1'..=b'6'] => Some(DhParam { kind, joint: usize::from(c - b'0') }),
        _ => None,
    }
}

/// `[robot.base]` → coupling parameters, base position `r_W_0` (m) and base z rotation (rad).
fn read_base(base: &Section<'_>, coupling: BaseCoupling) -> Result<(CouplingParams, Vector3<f64>, f64)> {
    base.check_keys(&["radius", "pair_distance", "elevation", "position", "rotation_z"])?;
    let radius = base.required_positive("radius")?;
    let pair_distance = if coupling.is_pairwise() {
        base.positive("pair_distance")?.unwrap_or(radius / 2.0)
    } else {
        unused_zero(base, "pair_distance", &format!("used by base couplings G5..G8 only, not {coupling}"))?;
        0.0
    };
    let angle = if coupling.has_elevation() {
        let gamma = base.number("elevation")?.unwrap_or(DEFAULT_ELEVATION_DEG);
        if !(0.0..=180.0).contains(&gamma) {
            return Err(base
                .invalid("elevation", format!("must lie in [0, 180] degrees, got {gamma}"))
                .into());
        }
        gamma.to_radians()
    } else {
        unused_zero(base, "elevation", &format!("used by base couplings G4 and G8 only, not {coupling}"))?;
        0.0
    };
    let position = base.numbers_at_array::<3>("position")?.map_or_else(Vector3::zeros, Vector3::from);
    let rotation_z = base.number("rotation_z")?.unwrap_or(0.0).to_radians();
    Ok((CouplingParams { radius, pair_distance, angle }, position, rotation_z))
}

/// `[robot.platform]` → coupling parameters (`r_p`, `d_p`, ψ).
fn read_platform(platform: &Section<'_>, coupling: PlatformCoupling) -> Result<CouplingParams> {
    platform.check_keys(&["radius", "pair_distance", "axis_angle"])?;
    let radius = platform.required_positive("radius")?;
    let pair_distance = if coupling.is_pairwise() {
        platform.positive("pair_distance")?.unwrap_or(radius / 2.0)
    } else {
        let why = format!("used by platform couplings P4..P6 only, not {coupling}");
        unused_zero(platform, "pair_distance", &why)?;
        0.0
    };
    let angle = if coupling.number() == 8 {
        platform.number("axis_angle")?.unwrap_or(0.0).to_radians()
    } else {
        unused_zero(platform, "axis_angle", &format!("used by platform coupling P8 only, not {coupling}"))?;
        0.0
    };
    Ok(CouplingParams { radius, pair_distance, angle })
}

/// `[robot.end_effector]` → `r_P_E` (m) and `φ_PE` (rad).
fn read_end_effector(ee: &Section<'_>) -> Result<(Vector3<f64>, Vector3<f64>)> {
    ee.check_keys(&["position", "rotation"])?;
    let position = ee.numbers_at_array::<3>("position")?.map_or_else(Vector3::zeros, Vector3::from);
    let rotation = ee
        .numbers_at_array::<3>("rotation")?
        .map_or_else(Vector3::zeros, |r| Vector3::from(r.map(f64::to_radians)));
    Ok((position, rotation))
}

/// `[robot.links]`: tube section, density and platform thickness; omitted ones keep the defaults.
fn read_links(links: &Section<'_>, inertia: &mut InertialModel) -> Result<()> {
    links.check_keys(&["outer_diameter", "wall_thickness", "density", "platform_thickness"])?;
    let outer = links.positive("outer_diameter")?;
    let wall = links.positive("wall_thickness")?;
    let section = TubeSection {
        outer_diameter: outer.unwrap_or(TubeSection::DEFAULT.outer_diameter),
        wall_thickness: wall.unwrap_or(TubeSection::DEFAULT.wall_thickness),
    };
    if section.wall_thickness > section.outer_diameter / 2.0 {
        let (key, reason) = if wall.is_some() {
            (
                "wall_thickness",
                format!("must not exceed outer_diameter/2 = {} m", section.outer_diameter / 2.0),
            )
        } else {
            (
                "outer_diameter",
                format!("must be at least 2·wall_thickness = {} m", 2.0 * section.wall_thickness),
            )
        };
        return Err(links.invalid(key, reason).into());
    }
    inertia.section = section;
    inertia.density = links.positive("density")?.unwrap_or(inertia.density);
    inertia.platform_thickness =
        links.non_negative("platform_thickness")?.unwrap_or(inertia.platform_thickness);
    Ok(())
}

/// `[robot.payload]`: sphere at the end effector; omitted ones keep [`Payload::ROBOT_FILE_DEFAULT`].
fn read_payload(payload: &Section<'_>) -> Result<Payload> {
    payload.check_keys(&["mass", "sphere_radius"])?;
    let d = Payload::ROBOT_FILE_DEFAULT;
    Ok(Payload {
        mass: payload.non_negative("mass")?.unwrap_or(d.mass),
        sphere_radius: payload.non_negative("sphere_radius")?.unwrap_or(d.sphere_radius),
    })
}

/// `[robot.joint_limits]`: `lower` and `upper` per leg joint 1..6 (deg → rad).
fn read_joint_limits(limits: &Section<'_>) -> Result<JointLimits> {
    limits.check_keys(&["lower", "upper"])?;
    let lower = limits.numbers_at_array::<6>("lower")?.ok_or_else(|| limits.missing("lower"))?;
    let upper = limits.numbers_at_array::<6>("upper")?.ok_or_else(|| limits.missing("upper"))?;
    if let Some(j) = (0..6).find(|&j| lower[j] > upper[j]) {
        return Err(limits
            .invalid(
                "lower",
                format!("joint {}: lower limit {}° exceeds upper limit {}°", j + 1, lower[j], upper[j]),
            )
            .into());
    }
    Ok(JointLimits { lower: lower.map(f64::to_radians), upper: upper.map(f64::to_radians) })
}

/// `[robot.assembly]`: `start_deg`, six rows (legs 1..6) of six IK start angles (joints 1..6,
/// deg → rad) that pick the assembly mode (docs/model.md §2.3).
fn read_assembly(assembly: &Section<'_>) -> Result<[[f64; 6]; 6]> {
    assembly.check_keys(&["start_deg"])?;
    let field = assembly.required("start_deg")?;
    let expected = "an array of 6 arrays (legs) of 6 numbers (joints)";
    let rows = field.elements(expected)?;
    if rows.len() != 6 {
        return Err(RobotFileError::WrongType {
            key: field.key,
            expected: expected.to_string(),
            found: format!("an array of {} elements", rows.len()),
        });
    }
    let mut start = [[0.0; 6]; 6];
    for (leg, row) in start.iter_mut().zip(&rows) {
        *leg = row.numbers::<6>()?.map(f64::to_radians);
    }
    Ok(start)
}

/// [`RobotFileError::NotApplicable`] for key `k` of `section`.
fn not_applicable(section: &Section<'_>, k: &str, reason: String) -> RobotFileError {
    RobotFileError::NotApplicable { key: section.key(k), reason }
}

/// A parameter the structure does not use: absent or exactly 0.
fn unused_zero(section: &Section<'_>, k: &str, why: &str) -> Result<()> {
    match section.number(k)? {
        Some(x) if x != 0.0 => Err(not_applicable(section, k, format!("{why} (remove it or set it to 0)"))),
        _ => Ok(()),
    }
}

// ---------------------------------------------------------------------------------------------
// Catalog admission

/// Admits the structure through the built-in catalog (docs/model.md §1.6) and returns its row. A row
/// whose rank is unknown (`rank_loss = 3`) is admitted: a concrete robot's actuation singularity
/// shows in its condition number.
fn admit(structure: &Structure) -> Result<CatalogEntry> {
    let catalog = Catalog::builtin();
    let entry = catalog.lookup(structure).and_then(|e| e.admission().map(|_| e)).map_err(|e| {
        let base_known = catalog.couplings(structure.chain).any(|(g, _)| g == structure.base);
        let key = if base_known { "robot.platform_coupling" } else { "robot.base_coupling" }.to_string();
        let reason = e.to_string();
        match e {
            CatalogError::CouplingNotDefined { .. } => RobotFileError::UndefinedCoupling { key, reason },
            CatalogError::RankDeficient { .. } => RobotFileError::RankDeficient { key, reason },
            _ => RobotFileError::Inadmissible { key, reason },
        }
    })?;
    Ok(entry.clone())
}

#[cfg(test)]
mod tests {
    use std::f64::consts::{FRAC_PI_2, PI};

    use super::*;
    use crate::fixtures::case_a::ROBOT_FILE as EXAMPLE;
    use crate::robot::catalog::FixedAlphas;

    /// A file with only the required keys.
    const MINIMAL: &str = r#"
[robot]
leg_chain = "RUS"
base_coupling = "G6"
platform_coupling = "P4"
mounting = "floor"
[robot.leg]
a2 = 0.2
a4 = 0.5
alpha2 = 90
alpha4 = 90
[robot.base]
radius = 0.4
[robot.platform]
radius = 0.1
"#;

    /// `text` with every `(from, to)` substitution applied (each `from` must occur).
    fn edit(text: &str, subs: &[(&str, &str)]) -> String {
        subs.iter().fold(text.to_string(), |t, (from, to)| {
            assert!(t.contains(from), "test edit: `{from}` not in the file");
            t.replacen(from, to, 1)
        })
    }

    fn err(text: &str) -> RobotFileError {
        parse_robot_file(text).expect_err("the file must be rejected")
    }

    fn assert_key(e: &RobotFileError, key: &str) {
        assert_eq!(e.key(), Some(key), "{e}");
        assert!(e.to_string().starts_with(&format!("{key}: ")), "{e}");
    }

    #[test]
    fn interfaces_example_parses_to_case_a() {
        let spec = parse_robot_file(EXAMPLE).unwrap();
        let d = &spec.description;
        assert_eq!(d.structure.to_string(), "6-RUS:G6P4");
        assert!(!d.structure.mirror);
        let expected_leg = LegChain::Rus.mdh(&[0.240, 0.564, FRAC_PI_2, FRAC_PI_2, 0.0, 0.0, 0.0]);
        for j in 0..6 {
            assert!((d.leg.alpha[j] - expected_leg.alpha[j]).abs() < 1e-15, "alpha{}", j + 1);
        }
        assert_eq!((d.leg.a, d.leg.d), (expected_leg.a, expected_leg.d));
        assert_eq!(d.base, CouplingParams { radius: 0.360, pair_distance: 0.1032, angle: 0.0 });
        assert_eq!(d.platform, CouplingParams { radius: 0.05196, pair_distance: 0.1032, angle: 0.0 });
        assert_eq!(d.mounting, Mounting::Floor);
        assert_eq!(d.gravity, GRAVITY_WORLD);
        assert_eq!(d.base_position, Vector3::zeros());
        assert_eq!(d.base_rotation, Vector3::zeros());
        assert_eq!((d.ee_position, d.ee_rotation), (Vector3::zeros(), Vector3::zeros()));
        // Written link values are used as written, not snapped to 0.08/3.
        assert_eq!(
            spec.inertia.section,
            TubeSection { outer_diameter: 0.0266667, wall_thickness: 0.0016667 }
        );
        assert_eq!(spec.inertia.density, 2700.0);
        assert_eq!(spec.inertia.platform_thickness, 0.010);
        assert_eq!(spec.inertia.payload, Payload::ROBOT_FILE_DEFAULT);
        let limits = spec.joint_limits.unwrap();
        assert_eq!(limits.lower[0], 0.0);
        assert!((limits.upper[0] - 150f64.to_radians()).abs() < 1e-15);
        assert!((limits.lower[1] + std::f64::consts::TAU).abs() < 1e-15);
        assert!((limits.upper[5] - std::f64::consts::TAU).abs() < 1e-15);
    }

    #[test]
    fn omitted_sections_take_spec_defaults() {
        let spec = parse_robot_file(MINIMAL).unwrap();
        assert_eq!(spec.inertia, InertialModel::default());
        assert_eq!(spec.inertia.section, TubeSection::DEFAULT);
        assert_eq!(spec.inertia.payload, Payload::ROBOT_FILE_DEFAULT);
        assert_eq!(spec.joint_limits, None);
        let d = &spec.description;
        // G6 and P4 pair distances default to half the radius (docs/model.md §1.3, §1.4).
        assert_eq!(d.base, CouplingParams { radius: 0.4, pair_distance: 0.2, angle: 0.0 });
        assert_eq!(d.platform, CouplingParams { radius: 0.1, pair_distance: 0.05, angle: 0.0 });
        // Integers are numbers; omitted MDH parameters are 0.
        assert!((d.leg.alpha[1] - FRAC_PI_2).abs() < 1e-15);
        assert_eq!(d.leg.d, [0.0; 6]);
    }

    #[test]
    fn coupling_defaults_and_angles() {
        // 6-RUUR (alpha4 is fixed there) has every coupling, including P8.
        let ruur = edit(MINIMAL, &[("\"RUS\"", "\"RUUR\""), ("alpha4 = 90\n", "")]);
        let g4 = parse_robot_file(&edit(&ruur, &[("G6", "G4"), ("P4", "P8")])).unwrap().description;
        assert_eq!(g4.base, CouplingParams { radius: 0.4, pair_distance: 0.0, angle: 30f64.to_radians() });
        assert_eq!(g4.platform, CouplingParams { radius: 0.1, pair_distance: 0.0, angle: 0.0 });

        let g8 =
            edit(&ruur, &[("G6", "G8"), ("P4", "P8"), ("radius = 0.1", "radius = 0.1\naxis_angle = -45")]);
        let g8 = parse_robot_file(&g8).unwrap().description;
        assert_eq!(g8.base, CouplingParams { radius: 0.4, pair_distance: 0.2, angle: 30f64.to_radians() });
        assert_eq!(g8.platform.angle, (-45f64).to_radians());

        let g4 = edit(MINIMAL, &[("G6", "G4"), ("radius = 0.4", "radius = 0.4\nelevation = 90")]);
        assert_eq!(parse_robot_file(&g4).unwrap().description.base.angle, FRAC_PI_2);

        let g1 = parse_robot_file(&edit(MINIMAL, &[("G6", "G1"), ("P4", "P1")])).unwrap().description;
        assert_eq!((g1.base.pair_distance, g1.platform.pair_distance), (0.0, 0.0));
    }

    #[test]
    fn mounting_pose_end_effector_and_names() {
        let text = edit(
            MINIMAL,
            &[
                ("\"RUS\"", "\"S6RRRRRR10V6\""),
                ("\"floor\"", "\"ceiling\""),
                ("radius = 0.4", "radius = 0.4\nposition = [0.1, -0.2, 2.5]\nrotation_z = 90"),
            ],
        ) + "[robot.end_effector]\nposition = [0, 0, 0.1]\nrotation = [180, 0, -90]\n";
        let d = parse_robot_file(&text).unwrap().description;
        assert_eq!(d.structure.chain, LegChain::Rus);
        assert_eq!(d.mounting, Mounting::Ceiling);
        assert_eq!(d.base_position, Vector3::new(0.1, -0.2, 2.5));
        assert_eq!(d.base_rotation, Vector3::new(0.0, 0.0, FRAC_PI_2));
        assert_eq!(d.ee_position, Vector3::new(0.0, 0.0, 0.1));
        assert_eq!(d.ee_rotation, Vector3::new(std::f64::consts::PI, 0.0, -FRAC_PI_2));
        assert_eq!(d.gravity, GRAVITY_WORLD);
    }

    #[test]
    fn mirror_and_other_chains() {
        let text = edit(
            MINIMAL,
            &[("mounting", "mirror_legs = true\nmounting"), ("a4 = 0.5", "a4 = 0.5\nd2 = 0.05")],
        );
        let d = parse_robot_file(&text).unwrap().description;
        assert!(d.structure.mirror);
        assert_eq!(d.leg.d[1], 0.05);

        let rrrs = r#"
[robot]
leg_chain = "RRRS"
base_coupling = "G2"
platform_coupling = "P1"
mounting = "floor"
[robot.leg]
a2 = 0.2
a3 = 0.3
a4 = 0.25
alpha3 = 45
d3 = -0.04
[robot.base]
radius = 0.4
[robot.platform]
radius = 0.1
"#;
        let d = parse_robot_file(rrrs).unwrap().description;
        assert_eq!(d.structure.to_string(), "6-RRRS:G2P1");
        assert_eq!(d.leg.a, [0.0, 0.2, 0.3, 0.25, 0.0, 0.0]);
        assert!((d.leg.alpha[2] - 45f64.to_radians()).abs() < 1e-15);
        assert_eq!(d.leg.alpha[4], FRAC_PI_2);
        assert_eq!(d.leg.d[2], -0.04);
    }

    #[test]
    fn assembly_start_angles() {
        assert_eq!(parse_robot_file(MINIMAL).unwrap().ik_start, None);
        let rows: Vec<String> = (0..6).map(|i| format!("[{i}, 90, -45, 0, 0, 180]")).collect();
        let text = format!("{MINIMAL}[robot.assembly]\nstart_deg = [{}]\n", rows.join(", "));
        let start = parse_robot_file(&text).unwrap().ik_start.unwrap();
        assert_eq!(start[3][0], 3f64.to_radians());
        for (v, want) in [(start[5][1], FRAC_PI_2), (start[0][2], -FRAC_PI_2 / 2.0), (start[2][5], PI)] {
            assert!((v - want).abs() < 1e-15, "{v} vs {want}");
        }
        for (edit_from, edit_to, key) in [
            (rows[5].as_str(), "", "robot.assembly.start_deg"),
            (rows[1].as_str(), "[1, 2, 3]", "robot.assembly.start_deg[1]"),
            (rows[2].as_str(), "\"zero\"", "robot.assembly.start_deg[2]"),
        ] {
            let bad = text.replace(&format!(", {edit_from}"), &format!(", {edit_to}")).replace(", ]", "]");
            let e = err(&bad);
            assert!(matches!(e, RobotFileError::WrongType { .. }), "{e:?}");
            assert_key(&e, key);
        }
        let e = err(&format!("{MINIMAL}[robot.assembly]\nmode = 3\n"));
        assert!(matches!(e, RobotFileError::UnknownKey { .. }), "{e:?}");
        let e = err(&format!("{MINIMAL}[robot.assembly]\n"));
        assert_key(&e, "robot.assembly.start_deg");
    }

    #[test]
    fn syntax_error_reports_line() {
        let e = err("[robot]\nleg_chain = \"RUS\"\nbase_coupling = \n");
        let RobotFileError::Syntax { line, .. } = e else { panic!("{e:?}") };
        assert_eq!(line, 3);
        assert!(e.to_string().starts_with("TOML syntax error at line 3"), "{e}");
        assert!(!e.to_string().contains('\n'));
    }

    #[test]
    fn unknown_keys() {
        for (text, key) in [
            (edit(EXAMPLE, &[("[robot.base]", "[robot.bse]")]), "robot.bse"),
            (edit(EXAMPLE, &[("d4 = 0.0", "a7 = 0.1")]), "robot.leg.a7"),
            (edit(EXAMPLE, &[("d4 = 0.0", "length = 0.1")]), "robot.leg.length"),
            (edit(EXAMPLE, &[("density", "densty")]), "robot.links.densty"),
            (edit(EXAMPLE, &[("rotation_z", "rotation_y")]), "robot.base.rotation_y"),
            (format!("{EXAMPLE}\n[task]\nmounting = \"floor\"\n"), "task"),
        ] {
            let e = err(&text);
            assert!(matches!(e, RobotFileError::UnknownKey { .. }), "{e:?}");
            assert_key(&e, key);
        }
        let e = err(&edit(EXAMPLE, &[("d4 = 0.0", "a7 = 0.1")]));
        assert!(e.to_string().contains("a2, a4, alpha2, alpha4, d1, d2, d4"), "{e}");
    }

    #[test]
    fn wrong_types() {
        for (text, key) in [
            (edit(EXAMPLE, &[("radius = 0.360", "radius = \"0.360\"")]), "robot.base.radius"),
            (edit(EXAMPLE, &[("mirror_legs = false", "mirror_legs = 0")]), "robot.mirror_legs"),
            (edit(EXAMPLE, &[("\"RUS\"", "6")]), "robot.leg_chain"),
            (
                edit(EXAMPLE, &[("position = [0.0, 0.0, 0.0] #", "position = [0.0, 0.0] #")]),
                "robot.base.position",
            ),
            (
                edit(EXAMPLE, &[("position = [0.0, 0.0, 0.0] #", "position = [0.0, \"a\", 0.0] #")]),
                "robot.base.position",
            ),
            (edit(EXAMPLE, &[("mass = 3.0", "mass = true")]), "robot.payload.mass"),
            (edit(EXAMPLE, &[("[robot.payload]", "[robot.payload.x]")]), "robot.payload.x"),
        ] {
            let e = err(&text);
            assert!(
                matches!(e, RobotFileError::WrongType { .. } | RobotFileError::UnknownKey { .. }),
                "{e:?}"
            );
            assert_key(&e, key);
        }
        let e = err(&edit(EXAMPLE, &[("radius = 0.360", "radius = \"0.360\"")]));
        assert_eq!(e.to_string(), "robot.base.radius: expected a number, found a string");
        let e = err(&edit(EXAMPLE, &[("[robot.leg]", "robot.leg = 1\n[robot.other]")]));
        assert!(matches!(e, RobotFileError::UnknownKey { .. } | RobotFileError::WrongType { .. }), "{e:?}");
        let e = err("robot = 1\n");
        assert!(matches!(e, RobotFileError::WrongType { .. }), "{e:?}");
        assert_key(&e, "robot");
    }

    #[test]
    fn missing_keys() {
        for (text, key) in [
            (edit(EXAMPLE, &[("leg_chain = \"RUS\"", "")]), "robot.leg_chain"),
            (edit(EXAMPLE, &[("mounting = \"floor\"", "")]), "robot.mounting"),
            (edit(EXAMPLE, &[("radius = 0.05196", "")]), "robot.platform.radius"),
            (edit(MINIMAL, &[("[robot.base]\nradius = 0.4\n", "")]), "robot.base"),
            (edit(EXAMPLE, &[("upper = [150, 360, 360, 360, 360, 360]", "")]), "robot.joint_limits.upper"),
            ("# nothing\n".to_string(), "robot"),
        ] {
            let e = err(&text);
            assert!(matches!(e, RobotFileError::MissingKey { .. }), "{e:?}");
            assert_key(&e, key);
        }
    }

    #[test]
    fn invalid_values() {
        for (text, key, reason) in [
            (edit(EXAMPLE, &[("radius = 0.360", "radius = -0.360")]), "robot.base.radius", "positive"),
            (edit(EXAMPLE, &[("radius = 0.05196", "radius = nan")]), "robot.platform.radius", "finite"),
            (edit(EXAMPLE, &[("a4 = 0.564", "a4 = inf")]), "robot.leg.a4", "finite"),
            (
                edit(EXAMPLE, &[("outer_diameter = 0.0266667", "outer_diameter = -1")]),
                "robot.links.outer_diameter",
                "positive",
            ),
            (
                edit(EXAMPLE, &[("wall_thickness = 0.0016667", "wall_thickness = 0.02")]),
                "robot.links.wall_thickness",
                "outer_diameter/2",
            ),
            (
                edit(EXAMPLE, &[("wall_thickness = 0.0016667", "")]).replace("0.0266667", "0.003"),
                "robot.links.outer_diameter",
                "wall_thickness",
            ),
            (edit(EXAMPLE, &[("density = 2700.0", "density = 0")]), "robot.links.density", "positive"),
            (edit(EXAMPLE, &[("mass = 3.0", "mass = -1")]), "robot.payload.mass", "negative"),
            (edit(EXAMPLE, &[("lower = [0,", "lower = [160,")]), "robot.joint_limits.lower", "joint 1"),
            (edit(EXAMPLE, &[("\"RUS\"", "\"RSS\"")]), "robot.leg_chain", "unknown leg chain"),
            (edit(EXAMPLE, &[("\"G6\"", "\"G10\"")]), "robot.base_coupling", "unknown coupling"),
            (edit(EXAMPLE, &[("\"P4\"", "\"P7\"")]), "robot.platform_coupling", "unknown coupling"),
            (edit(EXAMPLE, &[("\"floor\"", "\"wall\"")]), "robot.mounting", "floor"),
            (edit(EXAMPLE, &[("a2 = 0.240", ""), ("a4 = 0.564", "")]), "robot.leg", "no links"),
        ] {
            let e = err(&text);
            assert!(matches!(e, RobotFileError::InvalidValue { .. }), "{e:?}");
            assert_key(&e, key);
            assert!(e.to_string().contains(reason), "{e}");
        }
        let e = err(&edit(EXAMPLE, &[("outer_diameter = 0.0266667", "outer_diameter = -1")]));
        assert_eq!(e.to_string(), "robot.links.outer_diameter: must be positive, got -1");
        let g4 = edit(MINIMAL, &[("G6", "G4"), ("radius = 0.4", "radius = 0.4\nelevation = 200")]);
        assert_key(&err(&g4), "robot.base.elevation");
    }

    #[test]
    fn parameters_not_used_by_the_structure() {
        let g1p1 = |extra: (&str, &str)| edit(EXAMPLE, &[("\"G6\"", "\"G1\""), ("\"P4\"", "\"P1\""), extra]);
        for (text, key) in [
            (g1p1(("", "")), "robot.base.pair_distance"),
            (edit(EXAMPLE, &[("\"P4\"", "\"P1\"")]), "robot.platform.pair_distance"),
            (edit(EXAMPLE, &[("elevation = 0.0", "elevation = 10.0")]), "robot.base.elevation"),
            (edit(EXAMPLE, &[("axis_angle = 0.0", "axis_angle = 5.0")]), "robot.platform.axis_angle"),
            (edit(EXAMPLE, &[("d4 = 0.0", "a3 = 0.1")]), "robot.leg.a3"),
            (edit(EXAMPLE, &[("d4 = 0.0", "alpha3 = 0.0")]), "robot.leg.alpha3"),
            (
                edit(EXAMPLE, &[("mirror_legs = false", "mirror_legs = true"), ("\"G6\"", "\"G5\"")]),
                "robot.mirror_legs",
            ),
        ] {
            let e = err(&text);
            assert!(matches!(e, RobotFileError::NotApplicable { .. }), "{e:?}");
            assert_key(&e, key);
        }
        let e = err(&edit(EXAMPLE, &[("d4 = 0.0", "alpha3 = 0.0")]));
        assert!(e.to_string().contains("fixes it to 90°"), "{e}");
        // Written with the value the structure implies: accepted.
        let ok = edit(EXAMPLE, &[("d4 = 0.0", "a3 = 0\nalpha3 = 90.0\nd5 = 0.0")]);
        assert_eq!(
            parse_robot_file(&ok).unwrap().description.leg,
            parse_robot_file(EXAMPLE).unwrap().description.leg
        );
        let ok = g1p1(("pair_distance = 0.1032     # m", "pair_distance = 0.0     # m"))
            .replace("pair_distance = 0.1032     # P4", "pair_distance = 0     # P4");
        assert!(parse_robot_file(&ok).is_ok());
    }

    #[test]
    fn catalog_admission() {
        // 6-RUS exists with P1 and P4 only.
        let e =
            err(&edit(EXAMPLE, &[("\"P4\"", "\"P2\""), ("pair_distance = 0.1032     # P4..P6 only", "")]));
        assert!(matches!(e, RobotFileError::UndefinedCoupling { .. }), "{e:?}");
        assert_key(&e, "robot.platform_coupling");
        assert!(e.to_string().contains("not defined for 6-RUS"), "{e}");
        // 6-RRRS has no G4 row with actuated joint 1.
        let rrrs = edit(MINIMAL, &[("\"RUS\"", "\"RRRS\""), ("\"G6\"", "\"G4\"")]);
        let e = err(&rrrs);
        assert!(matches!(e, RobotFileError::UndefinedCoupling { .. }), "{e:?}");
        assert_key(&e, "robot.base_coupling");
        // 6-RURU:G1P1 is structurally rank-deficient.
        let ruru = edit(MINIMAL, &[("\"RUS\"", "\"RURU\""), ("\"G6\"", "\"G1\""), ("\"P4\"", "\"P1\"")]);
        let ruru = ruru.replace("alpha4 = 90\n", "");
        let e = err(&ruru);
        assert!(matches!(e, RobotFileError::RankDeficient { .. }), "{e:?}");
        assert!(e.to_string().contains("rank-deficient"), "{e}");
        assert_key(&e, "robot.platform_coupling");
        // The same chain with P2 is admitted.
        assert!(parse_robot_file(&ruru.replace("\"P1\"", "\"P2\"")).is_ok());
    }

    #[test]
    fn catalog_fixed_angles_must_match() {
        let table: Table = "a2 = 0.2\na4 = 0.5\nalpha4 = 90\n".parse().unwrap();
        let leg = Section { path: "robot.leg".into(), table: &table };
        let rus = Catalog::builtin().resolve("6-RUS:G6P4").unwrap().clone();
        let entry = |fixed| CatalogEntry { fixed_alphas: fixed, ..rus.clone() };
        let e = read_leg(&leg, LegChain::Rus, &entry(FixedAlphas::NONE.with(2, FRAC_PI_2).with(4, 0.0)))
            .unwrap_err();
        assert!(matches!(e, RobotFileError::NotApplicable { .. }), "{e:?}");
        assert_key(&e, "robot.leg.alpha4");
        // Omitted fixed angles take the catalog value.
        assert!(e.to_string().contains("fixed to 0° by the structure catalog row P6RRRRRR10V6G6P4A1"), "{e}");
        let dh = read_leg(&leg, LegChain::Rus, &entry(FixedAlphas::NONE.with(2, FRAC_PI_2))).unwrap();
        assert_eq!(dh.alpha[1], FRAC_PI_2);
        assert!((dh.alpha[3] - FRAC_PI_2).abs() < 1e-15);
    }
}
