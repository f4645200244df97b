//! Task files (docs/model.md §4.5): a TOML description of a custom task, parsed into a [`Task`].
//!
//! Units in the file: metres, seconds, newtons, pascals, and **degrees** for every angle and
//! angular rate (pose angles, `clamping_angle`, `configuration_jump`, `joint_span` in °,
//! `joint_velocity` in °/s, `joint_acceleration` in °/s², `ee_rotation` in °). Unknown keys
//! are errors; every error names the full key path (`limits.condition.max`,
//! `installation_space[1].bodies`, `trajectory.sequence[3]`) and the reason.
//!
//! Sections (all optional except `[task]`):
//!
//! * `[task]` `mounting` (required: `floor`|`ceiling`), `payload = { mass, sphere_radius }`
//!   (default 3 kg, 0.06 m), `hrc_force` (N, default 140), `gravity` (m/s², default
//!   `[0, 0, −9.81]`).
//! * `[reference_points]` `cylinder = { center, radius, height, n_circle, centers = true }`
//!   (per end circle, bottom = `center` first: the centre, then `n_circle` points from θ = 0°;
//!   all φ = 0) and/or `points = [[x, y, z, φ1, φ2, φ3], …]`, cylinder points first.
//! * `[trajectory]` `ts`, `v_max`, `a_max`, `jerk_time` (defaults 0.01, 1, 3, 0.01),
//!   `poses = { NAME = [x, y, z, φ1, φ2, φ3], … }`, `sequence = ["NAME", …]`; absent =
//!   points-only task.
//! * `[[installation_space]]` shape keys plus `bodies` (0 = base, 1..6 = leg bodies);
//!   `[interaction_space]` one shape; `[[obstacles]]` shapes. Shapes: `shape = "cuboid"` with
//!   `min`/`max` or `corner`/`u1`/`u2`/`height`; `cylinder`, `capsule` with `p1`, `p2`,
//!   `radius`; `sphere` with `center`, `radius` (obstacles only).
//! * `[parameters]` `base_position = { optimize ⊆ ["x", "y", "z"], min, max }` (absolute
//!   limits of the optimized coordinates; without `min`/`max` the relative mapping; fixed
//!   coordinates sit at the task centre, which must lie within their `min`/`max` if given;
//!   default `optimize = ["z"]`, relative), `base_rotation_z`, `base_tilt` (default false),
//!   `base_radius`, `platform_radius`, `scale` (`[lo, hi]` m; absent = relative / default),
//!   `ee_position`, `ee_rotation` (values or `"optimize"`; default 0).
//! * `[limits]` `condition = { max, hard = true }`, `position_error = { max, hard = true,
//!   encoder_arcsec = 7 }`, `material_stress = { max, hard = true }` (default 1.0),
//!   `detection_torque`, `clamping_angle`, `clamping_distance = { min, hard = false }`,
//!   `actuator_torque = { max, hard = false }`, `joint_span = { actuated, universal,
//!   spherical }`, `joint_velocity`, `joint_acceleration = { actuated, passive }`,
//!   `leg_singularity`, `leg_singularity_traj`, `configuration_jump`, `inactive_joint`,
//!   `max_chain_length`, `max_platform_base_ratio`, `yield_strength`; defaults docs/model.md §4.3.
//! * `[objectives]` `list` (default f1..f6), `weights` (default 1 each), `f1_mode`
//!   (`sampled`|`exact`), `f1_segments` (`all`|`last`).
//! * `[options]` `assembly`, `design_optimization`, `collision_diameter`,
//!   `installspace_segment_points`, `self_collision`, `ik_random_starts`, `mode_selection`.
//!
//! Size limits: `n_circle` ≤ 10 000; at most [`crate::task::definition::MAX_IK_POINTS`] reference
//! points, key poses, and IK points in all (reference points plus distinct key poses); fewer than
//! [`crate::task::trajectory::MAX_SAMPLES`] trajectory samples (`≈ duration / ts`). Loading a model
//! also checks its memory budget ([`crate::memory::MemoryBudget`]: `max_model_bytes` of the
//! server, half the physical memory by default, the same default for `prfit eval`): every
//! evaluation thread needs about 6.5 kB per trajectory sample and 56 kB per IK point
//! ([`crate::evaluation::Workspace::bytes_for`]), so e.g. the HRC task with `ts = 6e-7`
//! (9.2 million samples, 60 GB per thread) is refused at load.

use nalgebra::Vector3;
use toml::Value;

use super::reader::{self, Field, Section, file_error};
use crate::dynamics::Payload;
use crate::robot::params::{BaseCoordinate, EeSetting, ParameterSettings, RadiusLimits};
use crate::robot::{GRAVITY_WORLD, Mounting};
use crate::task::definition::{Task, TaskDefinition, TrajectoryDefinition, cylinder_points, pose_from_deg};
use crate::task::limits::{FLAGGED_LIMITS, Limit, Limits, arcsec_to_rad};
use crate::task::objectives::{Objective, ObjectiveSettings};
use crate::task::options::{TaskOptions, UnknownOption};
use crate::task::spaces::{
    BodyMask, Capsule, Cuboid, Cylinder, InstallationShape, Shape, ShapeError, Sphere,
};
use crate::task::trajectory::TrajectoryLimits;

/// Default `|f|` of the f1 contact force when `task.hrc_force` is omitted (N, docs/model.md §5.3).
pub const DEFAULT_HRC_FORCE: f64 = 140.0;

file_error! {
    /// Why a task file was rejected. Every variant except [`TaskFileError::Syntax`] names the full
    /// key path in its message; inconsistent tasks (docs/model.md §4.5 checks) are
    /// [`TaskFileError::InvalidValue`].
    pub enum TaskFileError {}
}

type Result<T> = std::result::Result<T, TaskFileError>;

/// Parses task-file text (docs/model.md §4.5) into a checked [`Task`].
pub fn parse_task_file(text: &str) -> Result<Task> {
    let root = reader::parse(text)?;
    let root = Section::root(&root);
    root.check_keys(&[
        "task",
        "reference_points",
        "trajectory",
        "installation_space",
        "interaction_space",
        "obstacles",
        "parameters",
        "limits",
        "objectives",
        "options",
    ])?;

    let task = root.required_table("task")?;
    task.check_keys(&["mounting", "payload", "hrc_force", "gravity"])?;
    let mounting = match task.required_string("mounting")? {
        "floor" => Mounting::Floor,
        "ceiling" => Mounting::Ceiling,
        other => {
            let reason = format!("unknown mounting `{other}` (expected floor, ceiling)");
            return Err(task.invalid("mounting", reason).into());
        }
    };
    let payload = match task.table("payload")? {
        Some(p) => {
            p.check_keys(&["mass", "sphere_radius"])?;
            let d = Payload::ROBOT_FILE_DEFAULT;
            Payload {
                mass: p.number("mass")?.unwrap_or(d.mass),
                sphere_radius: p.number("sphere_radius")?.unwrap_or(d.sphere_radius),
            }
        }
        None => Payload::ROBOT_FILE_DEFAULT,
    };
    let hrc_force = task.number("hrc_force")?.unwrap_or(DEFAULT_HRC_FORCE);
    let gravity = task.vec3("gravity")?.unwrap_or(GRAVITY_WORLD);

    let reference_points = match root.table("reference_points")? {
        Some(r) => read_reference_points(&r)?,
        None => Vec::new(),
    };
    let trajectory = root.table("trajectory")?.map(|t| read_trajectory(&t)).transpose()?;

    let installation_space = root
        .table_array("installation_space")?
        .iter()
        .map(|n| {
            let shape = read_shape(n, false, &["bodies"])?;
            let bodies = n.required_integers("bodies")?;
            let bodies = BodyMask::from_bodies(&bodies)
                .ok_or_else(|| n.invalid("bodies", "body numbers are 0 (base) to 6".into()))?;
            Ok(InstallationShape { shape, bodies })
        })
        .collect::<Result<Vec<_>>>()?;
    let interaction_space =
        root.table("interaction_space")?.map(|n| read_shape(&n, false, &[])).transpose()?;
    let obstacles = root
        .table_array("obstacles")?
        .iter()
        .map(|n| read_shape(n, true, &[]))
        .collect::<Result<Vec<_>>>()?;

    let (parameters, base_box) = match root.table("parameters")? {
        Some(p) => read_parameters(&p)?,
        None => (default_parameters(), None),
    };
    let limits = match root.table("limits")? {
        Some(l) => read_limits(&l)?,
        None => Limits::custom_default(),
    };
    let objectives = match root.table("objectives")? {
        Some(o) => read_objectives(&o)?,
        None => ObjectiveSettings::default(),
    };
    let options = match root.table("options")? {
        Some(o) => read_options(&o)?,
        None => TaskOptions::custom_default(),
    };

    let def = TaskDefinition {
        mounting,
        gravity,
        payload,
        hrc_force,
        reference_points,
        trajectory,
        installation_space,
        interaction_space,
        obstacles,
        parameters,
        limits,
        objectives,
        options,
    };
    let task = Task::new(def).map_err(|e| TaskFileError::InvalidValue { key: e.key, reason: e.reason })?;

    // Fixed base coordinates sit at the task centre (docs/model.md §1.7): it must respect the
    // limits written for them.
    if let Some([min, max]) = base_box {
        let center = task.parameters().task_center;
        for k in 0..3 {
            let fixed = task.parameters().base_position[k] == BaseCoordinate::Fixed;
            let c = center[k];
            if fixed && !(min[k] - 1e-12 <= c && c <= max[k] + 1e-12) {
                return Err(TaskFileError::InvalidValue {
                    key: "parameters.base_position".into(),
                    reason: format!(
                        "coordinate {} is not optimized and sits at the task centre {c} m, outside its \
                         limits [{}, {}] m",
                        ["x", "y", "z"][k],
                        min[k],
                        max[k]
                    ),
                });
            }
        }
    }
    Ok(task)
}

// ---------------------------------------------------------------------------------------------
// Sections

fn read_reference_points(r: &Section<'_>) -> Result<Vec<[f64; 6]>> {
    r.check_keys(&["cylinder", "points"])?;
    let mut out = Vec::new();
    if let Some(c) = r.table("cylinder")? {
        c.check_keys(&["center", "radius", "height", "n_circle", "centers"])?;
        let center = c.vec3("center")?.ok_or_else(|| c.missing("center"))?;
        let radius = c.required_positive("radius")?;
        let height = c.required_positive("height")?;
        let n_circle = c.integer("n_circle")?.ok_or_else(|| c.missing("n_circle"))?;
        let centers = c.boolean("centers")?.unwrap_or(true);
        if n_circle > 10_000 {
            return Err(c.invalid("n_circle", format!("must be ≤ 10000, got {n_circle}")).into());
        }
        if n_circle == 0 && !centers {
            let reason = "the cylinder yields no points (n_circle = 0, centers = false)";
            return Err(c.invalid("n_circle", reason.into()).into());
        }
        out.extend(cylinder_points(center, radius, height, n_circle, centers));
    }
    if let Some(points) = r.field("points") {
        for point in points.elements("an array of poses")? {
            out.push(pose_from_deg(&point.numbers::<6>()?));
        }
    }
    if out.is_empty() {
        return Err(r.missing("cylinder").into());
    }
    Ok(out)
}

fn read_trajectory(t: &Section<'_>) -> Result<TrajectoryDefinition> {
    t.check_keys(&["ts", "v_max", "a_max", "jerk_time", "poses", "sequence"])?;
    let d = TrajectoryLimits::HRC;
    let limits = TrajectoryLimits {
        v_max: t.number("v_max")?.unwrap_or(d.v_max),
        a_max: t.number("a_max")?.unwrap_or(d.a_max),
        jerk_time: t.number("jerk_time")?.unwrap_or(d.jerk_time),
        ts: t.number("ts")?.unwrap_or(d.ts),
    };
    let poses = t
        .required_table("poses")?
        .fields()
        .map(|(name, pose)| Ok((name.to_string(), pose_from_deg(&pose.numbers::<6>()?))))
        .collect::<Result<Vec<_>>>()?;
    let sequence = t.required_strings("sequence")?;
    Ok(TrajectoryDefinition { limits, poses, sequence })
}

/// One shape table; `extra` are further keys of the table (`bodies`).
fn read_shape(n: &Section<'_>, allow_sphere: bool, extra: &[&str]) -> Result<Shape> {
    let kind = n.required_string("shape")?;
    let keys: &[&str] = match kind {
        "cuboid" => &["shape", "min", "max", "corner", "u1", "u2", "height"],
        "cylinder" | "capsule" => &["shape", "p1", "p2", "radius"],
        "sphere" if allow_sphere => &["shape", "center", "radius"],
        "sphere" => {
            return Err(n.invalid("shape", "shape `sphere` is allowed for obstacles only".into()).into());
        }
        other => {
            let expected =
                if allow_sphere { "cuboid, cylinder, capsule, sphere" } else { "cuboid, cylinder, capsule" };
            return Err(n.invalid("shape", format!("unknown shape `{other}` (expected {expected})")).into());
        }
    };
    n.check_keys(&[keys, extra].concat())?;
    let req = |k: &str| n.vec3(k)?.ok_or_else(|| n.missing(k));
    let shape = match kind {
        "cuboid" => {
            let box_form = ["min", "max"].iter().any(|k| n.get(k).is_some());
            let corner_form = ["corner", "u1", "u2", "height"].iter().any(|k| n.get(k).is_some());
            if box_form && corner_form {
                let reason = "a cuboid takes either `min`, `max` or `corner`, `u1`, `u2`, `height`, not both";
                return Err(n.invalid("shape", reason.into()).into());
            }
            if corner_form {
                let height = n.required_number("height")?;
                Cuboid::from_corner(req("corner")?, req("u1")?, req("u2")?, height).map(Shape::Cuboid)
            } else {
                Cuboid::from_min_max(req("min")?, req("max")?).map(Shape::Cuboid)
            }
        }
        "cylinder" => {
            let r = n.required_number("radius")?;
            Cylinder::new(req("p1")?, req("p2")?, r).map(Shape::Cylinder)
        }
        "capsule" => {
            let r = n.required_number("radius")?;
            Capsule::new(req("p1")?, req("p2")?, r).map(Shape::Capsule)
        }
        _ => {
            let r = n.required_number("radius")?;
            Sphere::new(req("center")?, r).map(Shape::Sphere)
        }
    };
    Ok(shape.map_err(|e: ShapeError| n.invalid(e.key(), e.to_string()))?)
}

/// Parameter choices when `[parameters]` or `base_position` is omitted: base z optimized
/// with the relative mapping, everything else fixed or relative.
fn default_parameters() -> ParameterSettings {
    ParameterSettings {
        reference_length: 1.0,
        task_center: Vector3::zeros(),
        mounting: Mounting::Floor,
        scale_limits: None,
        base_position: [BaseCoordinate::Fixed, BaseCoordinate::Fixed, BaseCoordinate::Optimized(None)],
        base_rotation_z: false,
        base_tilt: false,
        base_radius: RadiusLimits::Relative,
        platform_radius: RadiusLimits::Relative,
        ee_position: EeSetting::Fixed(Vector3::zeros()),
        ee_rotation: EeSetting::Fixed(Vector3::zeros()),
    }
}

/// `[parameters]` → settings and the written base-position box (for the fixed-coordinate check).
fn read_parameters(p: &Section<'_>) -> Result<(ParameterSettings, Option<[Vector3<f64>; 2]>)> {
    p.check_keys(&[
        "base_position",
        "base_rotation_z",
        "base_tilt",
        "base_radius",
        "platform_radius",
        "scale",
        "ee_position",
        "ee_rotation",
    ])?;
    let mut s = default_parameters();
    let mut base_box = None;
    if let Some(b) = p.table("base_position")? {
        b.check_keys(&["optimize", "min", "max"])?;
        let mut optimized = [false; 3];
        for (axis, name) in strings(&b.required("optimize")?)? {
            let k = match name {
                "x" => 0,
                "y" => 1,
                "z" => 2,
                other => {
                    return Err(axis
                        .invalid(format!("unknown coordinate `{other}` (expected x, y, z)"))
                        .into());
                }
            };
            if optimized[k] {
                return Err(axis.invalid(format!("coordinate `{name}` is listed twice")).into());
            }
            optimized[k] = true;
        }
        let (min, max) = (b.vec3("min")?, b.vec3("max")?);
        let limits = match (min, max) {
            (Some(lo), Some(hi)) => {
                if let Some(k) = (0..3).find(|&k| lo[k] > hi[k]) {
                    let reason = format!("min {} exceeds max {} in coordinate {k}", lo[k], hi[k]);
                    return Err(b.invalid("min", reason).into());
                }
                base_box = Some([lo, hi]);
                Some([lo, hi])
            }
            (None, None) => None,
            (Some(_), None) => return Err(b.missing("max").into()),
            (None, Some(_)) => return Err(b.missing("min").into()),
        };
        s.base_position = std::array::from_fn(|k| match (optimized[k], limits) {
            (false, _) => BaseCoordinate::Fixed,
            (true, Some([lo, hi])) => BaseCoordinate::Optimized(Some([lo[k], hi[k]])),
            (true, None) => BaseCoordinate::Optimized(None),
        });
    }
    s.base_rotation_z = p.boolean("base_rotation_z")?.unwrap_or(false);
    s.base_tilt = p.boolean("base_tilt")?.unwrap_or(false);
    if let Some([lo, hi]) = p.numbers::<2>("base_radius")? {
        s.base_radius = RadiusLimits::Absolute([lo, hi]);
    }
    if let Some([lo, hi]) = p.numbers::<2>("platform_radius")? {
        s.platform_radius = RadiusLimits::Absolute([lo, hi]);
    }
    s.scale_limits = p.numbers::<2>("scale")?;
    s.ee_position = ee_setting(p, "ee_position", 1.0)?;
    s.ee_rotation = ee_setting(p, "ee_rotation", 1f64.to_radians())?;
    Ok((s, base_box))
}

fn read_limits(l: &Section<'_>) -> Result<Limits> {
    let others = [
        "joint_span",
        "joint_velocity",
        "joint_acceleration",
        "leg_singularity",
        "leg_singularity_traj",
        "configuration_jump",
        "inactive_joint",
        "max_chain_length",
        "max_platform_base_ratio",
        "yield_strength",
    ];
    let keys: Vec<&str> = FLAGGED_LIMITS.into_iter().chain(others).collect();
    l.check_keys(&keys)?;
    let mut out = Limits::custom_default();
    let deg = 1f64.to_radians();
    out.condition = limit(l, "condition", "max", true, 1.0)?;
    if let Some(pe) = l.table("position_error")? {
        pe.check_keys(&["max", "hard", "encoder_arcsec"])?;
        let hard = pe.boolean("hard")?.unwrap_or(true);
        out.position_error = pe.number("max")?.map(|value| Limit { value, hard });
        if let Some(a) = pe.number("encoder_arcsec")? {
            out.encoder_resolution = arcsec_to_rad(a);
        }
    }
    if let Some(ms) = limit(l, "material_stress", "max", true, 1.0)? {
        out.material_stress = ms;
    }
    out.detection_torque = limit(l, "detection_torque", "min", false, 1.0)?;
    out.clamping_angle = limit(l, "clamping_angle", "min", false, deg)?;
    out.clamping_distance = limit(l, "clamping_distance", "min", false, 1.0)?;
    out.actuator_torque = limit(l, "actuator_torque", "max", false, 1.0)?;
    if let Some(js) = l.table("joint_span")? {
        js.check_keys(&["actuated", "universal", "spherical"])?;
        let d = out.joint_span;
        out.joint_span.actuated = js.number("actuated")?.map_or(d.actuated, |v| v * deg);
        out.joint_span.universal = js.number("universal")?.map_or(d.universal, |v| v * deg);
        out.joint_span.spherical = js.number("spherical")?.map_or(d.spherical, |v| v * deg);
    }
    for (key, target) in
        [("joint_velocity", &mut out.joint_velocity), ("joint_acceleration", &mut out.joint_acceleration)]
    {
        if let Some(t) = l.table(key)? {
            t.check_keys(&["actuated", "passive"])?;
            target.actuated = t.number("actuated")?.map_or(target.actuated, |v| v * deg);
            target.passive = t.number("passive")?.map_or(target.passive, |v| v * deg);
        }
    }
    out.leg_singularity = l.number("leg_singularity")?.unwrap_or(out.leg_singularity);
    out.leg_singularity_traj = l.number("leg_singularity_traj")?.unwrap_or(out.leg_singularity_traj);
    out.configuration_jump = l.number("configuration_jump")?.map_or(out.configuration_jump, |v| v * deg);
    out.inactive_joint = l.boolean("inactive_joint")?.unwrap_or(out.inactive_joint);
    out.max_chain_length = l.number("max_chain_length")?;
    out.max_platform_base_ratio = l.number("max_platform_base_ratio")?;
    out.yield_strength = l.number("yield_strength")?.unwrap_or(out.yield_strength);
    Ok(out)
}

fn read_objectives(o: &Section<'_>) -> Result<ObjectiveSettings> {
    o.check_keys(&["list", "weights", "f1_mode", "f1_segments"])?;
    let mut out = ObjectiveSettings::default();
    if let Some(list) = o.field("list") {
        out.list = strings(&list)?
            .into_iter()
            .map(|(f, name)| name.parse::<Objective>().map_err(|e| f.invalid(e.to_string()).into()))
            .collect::<Result<_>>()?;
        out.weights = vec![1.0; out.list.len()];
    }
    if let Some(w) = o.number_list("weights")? {
        out.weights = w;
    }
    if let Some(m) = o.string("f1_mode")? {
        out.f1_mode = m.parse().map_err(|e: UnknownOption| o.invalid("f1_mode", e.to_string()))?;
    }
    if let Some(m) = o.string("f1_segments")? {
        out.f1_segments = m.parse().map_err(|e: UnknownOption| o.invalid("f1_segments", e.to_string()))?;
    }
    Ok(out)
}

fn read_options(o: &Section<'_>) -> Result<TaskOptions> {
    o.check_keys(&[
        "assembly",
        "design_optimization",
        "collision_diameter",
        "installspace_segment_points",
        "self_collision",
        "ik_random_starts",
        "mode_selection",
    ])?;
    let mut out = TaskOptions::custom_default();
    if let Some(a) = o.string("assembly")? {
        out.assembly = a.parse().map_err(|e: UnknownOption| o.invalid("assembly", e.to_string()))?;
    }
    if let Some(m) = o.string("mode_selection")? {
        out.mode_selection =
            m.parse().map_err(|e: UnknownOption| o.invalid("mode_selection", e.to_string()))?;
    }
    out.design_optimization = o.boolean("design_optimization")?.unwrap_or(out.design_optimization);
    out.collision_diameter = o.number("collision_diameter")?.unwrap_or(out.collision_diameter);
    out.installspace_segment_points =
        o.integer("installspace_segment_points")?.unwrap_or(out.installspace_segment_points);
    out.self_collision = o.boolean("self_collision")?.unwrap_or(out.self_collision);
    out.ik_random_starts = o.integer("ik_random_starts")?.unwrap_or(out.ik_random_starts);
    Ok(out)
}

// ---------------------------------------------------------------------------------------------
// Task-file values

/// An array of strings: each element (named `key[i]`) with its text. Every element is checked
/// to be a string before the caller interprets any of them.
fn strings<'a>(list: &Field<'a>) -> Result<Vec<(Field<'a>, &'a str)>> {
    let elements = list.elements("an array of strings")?;
    let texts = elements.iter().map(Field::string).collect::<std::result::Result<Vec<_>, _>>()?;
    Ok(elements.into_iter().zip(texts).collect())
}

/// `k = { <bound> = value, hard = <default_hard> }`, the value scaled by `unit`; `None` if absent.
fn limit(l: &Section<'_>, k: &str, bound: &str, default_hard: bool, unit: f64) -> Result<Option<Limit>> {
    let Some(t) = l.table(k)? else { return Ok(None) };
    t.check_keys(&[bound, "hard"])?;
    let value = t.required_number(bound)? * unit;
    let hard = t.boolean("hard")?.unwrap_or(default_hard);
    Ok(Some(Limit { value, hard }))
}

/// `k = [x, y, z]` (scaled by `unit`) or `"optimize"`; default 0.
fn ee_setting(p: &Section<'_>, k: &str, unit: f64) -> Result<EeSetting> {
    let Some(f) = p.field(k) else { return Ok(EeSetting::Fixed(Vector3::zeros())) };
    match f.value {
        Value::String(s) if s == "optimize" => Ok(EeSetting::Optimized),
        Value::String(s) => {
            Err(f.invalid(format!("unknown value `{s}` (expected `optimize` or [x, y, z])")).into())
        }
        _ => Ok(EeSetting::Fixed(Vector3::from(f.numbers::<3>()?) * unit)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::hrc::HRC_TASK_TOML;
    use crate::task::objectives::{F1Mode, F1Segments};
    use crate::task::{AssemblyFilter, ModeSelection};

    #[test]
    fn hrc_file_equals_the_builtin_task() {
        let parsed = parse_task_file(HRC_TASK_TOML).unwrap();
        assert_eq!(parsed, Task::hrc());
        // The literal block of docs/model.md §4.5, verbatim.
        assert!(HRC_TASK_TOML.starts_with("[task]\nmounting = \"ceiling\"\n"));
        assert!(HRC_TASK_TOML.contains("installspace_segment_points = 3\n"));
    }

    /// `HRC_TASK_TOML` with every `(from, to)` substitution applied (each `from` must occur).
    fn edit(subs: &[(&str, &str)]) -> String {
        subs.iter().fold(HRC_TASK_TOML.to_string(), |t, (from, to)| {
            assert!(t.contains(from), "test edit: `{from}` not in the file");
            t.replacen(from, to, 1)
        })
    }

    fn err(text: &str) -> TaskFileError {
        parse_task_file(text).expect_err("the file must be rejected")
    }

    #[test]
    fn syntax_error_has_a_position() {
        let e = err("[task]\nmounting = \"floor\n");
        assert!(matches!(e, TaskFileError::Syntax { line: 2, .. }), "{e}");
        assert_eq!(e.key(), None);
    }

    #[test]
    fn unknown_keys_are_errors() {
        let e = err(&edit(&[("hrc_force = 140.0", "hrc_forces = 140.0")]));
        assert!(
            matches!(&e, TaskFileError::UnknownKey { key, allowed }
                if key == "task.hrc_forces" && allowed.contains("hrc_force")),
            "{e}"
        );
        let e = err(&edit(&[("[limits]\n", "[limits]\ncond = 3\n")]));
        assert_eq!(e.key(), Some("limits.cond"));
        let e =
            err(&edit(&[("bodies = [1, 2, 3, 4, 5, 6]", "bodies = [1, 2, 3, 4, 5, 6]\ncolor = \"red\"")]));
        assert_eq!(e.key(), Some("installation_space[0].color"));
        let e = err(&format!("{HRC_TASK_TOML}[extra]\n"));
        assert_eq!(e.key(), Some("extra"));
        let e = err(&edit(&[("{ max = 500.0, hard = true }", "{ max = 500.0, hard = true, soft = 1 }")]));
        assert_eq!(e.key(), Some("limits.condition.soft"));
    }

    #[test]
    fn wrong_types_are_errors() {
        let e = err(&edit(&[("hrc_force = 140.0", "hrc_force = \"140\"")]));
        assert!(
            matches!(&e, TaskFileError::WrongType { key, found, .. }
                if key == "task.hrc_force" && found == "a string"),
            "{e}"
        );
        let e = err(&edit(&[("n_circle = 8", "n_circle = 8.0")]));
        assert_eq!(e.key(), Some("reference_points.cylinder.n_circle"));
        assert!(e.to_string().contains("expected an integer"), "{e}");
        let e = err(&edit(&[("P1 = [-0.15, 0.2, 0.9, 0, 0, 0]", "P1 = [-0.15, 0.2, 0.9, 0, 0]")]));
        assert_eq!(
            e.to_string(),
            "trajectory.poses.P1: expected an array of 6 numbers, found an array of 5 elements"
        );
        let e = err(&edit(&[("design_optimization = true", "design_optimization = 1")]));
        assert_eq!(e.key(), Some("options.design_optimization"));
        let e = err(&edit(&[(
            "[[installation_space]]\nshape = \"cuboid\"\nmin = [-0.5, -0.5, 0.8]",
            "[[installation_space]]\nshape = \"cuboid\"\nmin = [-0.5, \"a\", 0.8]",
        )]));
        assert_eq!(e.key(), Some("installation_space[0].min[1]"));
    }

    #[test]
    fn missing_keys_are_errors() {
        let e = err(&edit(&[("mounting = \"ceiling\"\n", "")]));
        assert_eq!(e, TaskFileError::MissingKey { key: "task.mounting".into() });
        let e = err(&edit(&[(
            "sequence = [\"P1\", \"A1\", \"P2\", \"A2\", \"P1\", \"A3\", \"P2\", \"A4\", \"P1\"]\n",
            "",
        )]));
        assert_eq!(e, TaskFileError::MissingKey { key: "trajectory.sequence".into() });
        let e = err(&edit(&[("bodies = [0, 1, 2, 3, 4, 5, 6]\n", "")]));
        assert_eq!(e.key(), Some("installation_space[1].bodies"));
        let e = err(&edit(&[("max = [0.55, 0.55, 2.0]\n", "")]));
        assert_eq!(e, TaskFileError::MissingKey { key: "interaction_space.max".into() });
        assert_eq!(err("[options]\n"), TaskFileError::MissingKey { key: "task".into() });
    }

    #[test]
    fn bad_shapes_are_errors() {
        let e = err(&edit(&[(
            "[interaction_space]\nshape = \"cuboid\"",
            "[interaction_space]\nshape = \"cone\"",
        )]));
        assert_eq!(e.key(), Some("interaction_space.shape"));
        assert!(e.to_string().contains("unknown shape `cone`"), "{e}");
        let e = err(&edit(&[("min = [-0.55, -0.55, 0.8]", "min = [0.55, -0.55, 0.8]")]));
        assert_eq!(e.key(), Some("interaction_space.min"));
        let e = err(&edit(&[(
            "[[installation_space]]\nshape = \"cuboid\"\nmin = [-0.5, -0.5, 0.8]\nmax = [0.5, 0.5, 2.1]",
            "[[installation_space]]\nshape = \"sphere\"\ncenter = [0, 0, 1]\nradius = 0.5",
        )]));
        assert_eq!(e.key(), Some("installation_space[0].shape"));
        assert!(e.to_string().contains("obstacles only"), "{e}");
        let e = err(&format!(
            "{HRC_TASK_TOML}[[obstacles]]\nshape = \"cylinder\"\n\
             p1 = [0, 0, 0]\np2 = [0, 0, 0]\nradius = 0.1\n"
        ));
        assert_eq!(e.key(), Some("obstacles[0].p2"));
        let e = err(&format!(
            "{HRC_TASK_TOML}[[obstacles]]\nshape = \"cuboid\"\n\
             corner = [0, 0, 0]\nu1 = [1, 0, 0]\nu2 = [1, 1, 0]\nheight = 1\n"
        ));
        assert_eq!(e.key(), Some("obstacles[0].u2"));
        let e = err(&format!(
            "{HRC_TASK_TOML}[[obstacles]]\nshape = \"cuboid\"\nmin = [0, 0, 0]\nu1 = [1, 0, 0]\n"
        ));
        assert!(e.to_string().contains("not both"), "{e}");
        let e = err(&format!(
            "{HRC_TASK_TOML}[[obstacles]]\nshape = \"capsule\"\np1 = [0, 0, 0]\np2 = [0, 0, 1]\nradius = -1\n"
        ));
        assert_eq!(e.key(), Some("obstacles[0].radius"));
        // Body permissions: numbers 0..6, every body covered.
        let e = err(&edit(&[("bodies = [1, 2, 3, 4, 5, 6]", "bodies = [1, 2, 3, 4, 5, 7]")]));
        assert_eq!(e.key(), Some("installation_space[0].bodies"));
        let e = err(&edit(&[
            ("bodies = [1, 2, 3, 4, 5, 6]", "bodies = [1, 2, 4, 5, 6]"),
            ("bodies = [0, 1, 2, 3, 4, 5, 6]", "bodies = [0, 1, 2, 4, 5, 6]"),
        ]));
        assert_eq!(e.key(), Some("installation_space"));
        assert!(e.to_string().contains("body 3"), "{e}");
    }

    #[test]
    fn bad_limits_are_errors() {
        let e = err(&edit(&[(
            "condition = { max = 500.0, hard = true }",
            "condition = { max = 0.5, hard = true }",
        )]));
        assert_eq!(e.key(), Some("limits.condition.max"));
        let e = err(&edit(&[(
            "clamping_angle = { min = 30.0, hard = false }",
            "clamping_angle = { min = 200.0, hard = false }",
        )]));
        assert_eq!(e.key(), Some("limits.clamping_angle.min"));
        let e = err(&edit(&[(
            "detection_torque = { min = 5.0, hard = false }",
            "detection_torque = { hard = false }",
        )]));
        assert_eq!(e, TaskFileError::MissingKey { key: "limits.detection_torque.min".into() });
        let e = err(&edit(&[("[limits]\n", "[limits]\njoint_span = { actuated = -10 }\n")]));
        assert_eq!(e.key(), Some("limits.joint_span.actuated"));
        let e = err(&edit(&[(
            "material_stress = { max = 0.5, hard = true }",
            "material_stress = { max = 0.5, hard = \"yes\" }",
        )]));
        assert_eq!(e.key(), Some("limits.material_stress.hard"));
        let e = err(&edit(&[("base_radius = [0.10, 1.00]", "base_radius = [1.0, 0.1]")]));
        assert_eq!(e.key(), Some("parameters.base_radius"));
        let e = err(&edit(&[("ts = 0.01", "ts = 0")]));
        assert_eq!(e.key(), Some("trajectory.ts"));
    }

    #[test]
    fn sequence_errors() {
        let seq = "sequence = [\"P1\", \"A1\", \"P2\", \"A2\", \"P1\", \"A3\", \"P2\", \"A4\", \"P1\"]";
        let e = err(&edit(&[(seq, "sequence = []")]));
        assert_eq!(
            e,
            TaskFileError::InvalidValue {
                key: "trajectory.sequence".into(),
                reason: "the sequence is empty".into()
            }
        );
        let e = err(&edit(&[(
            seq,
            "sequence = [\"P1\", \"A1\", \"P2\", \"A9\", \"P1\", \"A3\", \"P2\", \"A4\", \"P1\"]",
        )]));
        assert_eq!(e.key(), Some("trajectory.sequence[3]"));
        assert!(e.to_string().contains("unknown pose `A9`") && e.to_string().contains("`A2`"), "{e}");
        let e = err(&edit(&[(
            seq,
            "sequence = [\"P1\", \"A1\", \"P2\", \"A3\", \"P1\", \"A3\", \"P2\", \"A4\", \"P1\"]",
        )]));
        assert_eq!(e.key(), Some("trajectory.poses.A2"));
        assert!(e.to_string().contains("not used"), "{e}");
        let single = "[task]\nmounting = \"floor\"\n[trajectory]\nposes = { a = [0, 0, 1, 0, 0, 0] }\n";
        let e = err(&format!("{single}sequence = [\"a\"]\n"));
        assert_eq!(e.key(), Some("trajectory.sequence"));
        assert!(e.to_string().contains("at least 2 key poses"), "{e}");
        let e = err(&format!("{single}sequence = [\"a\", \"a\"]\n"));
        assert!(e.to_string().contains("no motion"), "{e}");
        let e = err(&edit(&[(seq, "sequence = [\"P1\", 2]")]));
        assert_eq!(e.key(), Some("trajectory.sequence[1]"));
        let e = err(&edit(&[("A1 = [0.1, 0, 1, 0, 15, 20]", "A1 = [0.1, 0, 1, 0, 90, 20]")]));
        assert_eq!(e.key(), Some("trajectory.poses.A1"));
    }

    #[test]
    fn point_counts_are_bounded() {
        use crate::task::definition::MAX_IK_POINTS;
        let points = |n: usize| {
            let list = vec!["[0, 0, 1, 0, 0, 0]"; n].join(", ");
            format!("[task]\nmounting = \"floor\"\n[reference_points]\npoints = [{list}]\n")
        };
        assert_eq!(parse_task_file(&points(MAX_IK_POINTS)).unwrap().ik_points().len(), MAX_IK_POINTS);
        let e = err(&points(MAX_IK_POINTS + 1));
        assert_eq!(e.key(), Some("reference_points"));
        assert!(
            e.to_string().contains(&format!("{} reference points, limit {MAX_IK_POINTS}", MAX_IK_POINTS + 1)),
            "{e}"
        );
        // The largest cylinder fits with the HRC key poses.
        let big = edit(&[("n_circle = 8", "n_circle = 10000")]);
        assert_eq!(parse_task_file(&big).unwrap().ik_points().len(), 2 * 10_001 + 6);
        let trajectory = "[trajectory]\nposes = { a = [0, 0, 1, 0, 0, 0], b = [0.1, 0, 1, 0, 0, 0] }\n\
                          sequence = [\"a\", \"b\"]\n";
        let e = err(&format!("{}{trajectory}", points(MAX_IK_POINTS)));
        assert!(e.to_string().contains("IK points"), "{e}");
    }

    #[test]
    fn names_and_values_are_checked() {
        let e = err(&edit(&[("mounting = \"ceiling\"", "mounting = \"wall\"")]));
        assert_eq!(e.key(), Some("task.mounting"));
        let e = err(&edit(&[("list = [\"f1\", \"f2\"", "list = [\"f1\", \"f7\"")]));
        assert_eq!(e.key(), Some("objectives.list[1]"));
        let e = err(&edit(&[("list = [\"f1\", \"f2\"", "list = [\"f1\", \"f1\"")]));
        assert_eq!(e.key(), Some("objectives.list"));
        let e = err(&edit(&[("[objectives]\n", "[objectives]\nweights = [1, 2]\n")]));
        assert_eq!(e.key(), Some("objectives.weights"));
        let e = err(&edit(&[("assembly = \"all\"", "assembly = \"elbow\"")]));
        assert_eq!(e.key(), Some("options.assembly"));
        let e = err(&edit(&[("installspace_segment_points = 3", "installspace_segment_points = -3")]));
        assert_eq!(e.key(), Some("options.installspace_segment_points"));
        let e = err(&edit(&[("optimize = [\"z\"]", "optimize = [\"z\", \"w\"]")]));
        assert_eq!(e.key(), Some("parameters.base_position.optimize[1]"));
        // A fixed coordinate sits at the task centre (0), outside [0.1, 0.2].
        let e = err(&edit(&[(
            "min = [0, 0, 2.1], max = [0, 0, 3.1]",
            "min = [0.1, 0, 2.1], max = [0.2, 0, 3.1]",
        )]));
        assert_eq!(e.key(), Some("parameters.base_position"));
        let e = err(&edit(&[("hrc_force = 140.0", "hrc_force = 0")]));
        assert_eq!(e.key(), Some("task.hrc_force"));
        let e = err("installation_space = 3\n[task]\nmounting = \"floor\"\n");
        assert!(matches!(&e, TaskFileError::WrongType { key, .. } if key == "installation_space"), "{e}");
    }

    const CUSTOM: &str = r#"
[task]
mounting = "floor"
gravity = [0, 0, -9.80665]
[reference_points]
points = [[0.1, 0.2, 0.5, 10, 0, -20], [0, 0, 0.6, 0, 0, 0]]
[[installation_space]]
shape = "cylinder"
p1 = [0, 0, -0.5]
p2 = [0, 0, 1.5]
radius = 1.2
bodies = [0, 1, 2, 3, 4, 5, 6]
[interaction_space]
shape = "capsule"
p1 = [0, 0, 0.3]
p2 = [0, 0, 0.9]
radius = 0.4
[[obstacles]]
shape = "sphere"
center = [1, 1, 0]
radius = 0.2
[[obstacles]]
shape = "cuboid"
corner = [-1, -1, 0]
u1 = [0.5, 0, 0]
u2 = [0, 0.5, 0]
height = 0.2
[parameters]
base_position = { optimize = ["x", "y", "z"] }
scale = [0.1, 2.0]
base_tilt = true
ee_position = "optimize"
ee_rotation = [0, 0, 90]
[limits]
joint_span = { universal = 150 }
joint_velocity = { actuated = 360, passive = 720 }
joint_acceleration = { passive = 3600 }
leg_singularity = 1e6
leg_singularity_traj = 1e5
configuration_jump = 10
inactive_joint = false
max_chain_length = 2.0
max_platform_base_ratio = 0.8
yield_strength = 250e6
position_error = { encoder_arcsec = 14 }
material_stress = { max = 0.8 }
actuator_torque = { max = 50, hard = true }
[objectives]
list = ["mass", "f4", "energy"]
weights = [1, 2, 0.5]
f1_mode = "exact"
f1_segments = "last"
[options]
assembly = "alternating"
self_collision = false
ik_random_starts = 5
mode_selection = "scalar"
collision_diameter = 0.05
"#;

    #[test]
    fn custom_file_with_the_other_keys() {
        let t = parse_task_file(CUSTOM).unwrap();
        assert_eq!(t.mounting(), Mounting::Floor);
        assert_eq!(*t.gravity(), Vector3::new(0.0, 0.0, -9.80665));
        assert_eq!(t.payload(), Payload::ROBOT_FILE_DEFAULT);
        assert_eq!(t.hrc_force(), DEFAULT_HRC_FORCE);
        assert!(t.is_points_only());
        assert_eq!(t.ik_points(), t.reference_points());
        assert_eq!(t.reference_points()[0], [0.1, 0.2, 0.5, 10f64.to_radians(), 0.0, (-20f64).to_radians()]);
        let s = t.spaces();
        assert!(matches!(s.installation()[0].shape, Shape::Cylinder(_)));
        assert!(matches!(s.interaction(), Some(Shape::Capsule(_))));
        assert_eq!(s.obstacles().len(), 2);
        assert!(s.in_interaction_space(&Vector3::new(0.0, 0.35, 0.95)));
        assert!((s.obstacle_sphere_penetration(&Vector3::new(-0.8, -0.8, 0.25), 0.1) - 0.05).abs() < 1e-15);

        let p = t.parameters();
        assert_eq!(p.base_position, [BaseCoordinate::Optimized(None); 3]);
        assert_eq!(p.scale_limits, Some([0.1, 2.0]));
        assert!(p.base_tilt && !p.base_rotation_z);
        assert_eq!((p.base_radius, p.platform_radius), (RadiusLimits::Relative, RadiusLimits::Relative));
        assert_eq!(p.ee_position, EeSetting::Optimized);
        assert_eq!(p.ee_rotation, EeSetting::Fixed(Vector3::new(0.0, 0.0, 90f64.to_radians())));
        // L_ref = diagonal of the points' box (no absolute base limits).
        let d = (Vector3::new(0.1, 0.2, 0.5) - Vector3::<f64>::new(0.0, 0.0, 0.6)).norm();
        assert!((p.reference_length - d).abs() < 1e-15);
        assert_eq!(p.mounting, Mounting::Floor);

        let l = t.limits();
        let deg = f64::to_radians;
        assert_eq!(l.joint_span.universal, deg(150.0));
        assert_eq!(l.joint_span.actuated, deg(400.0));
        assert_eq!((l.joint_velocity.actuated, l.joint_velocity.passive), (deg(360.0), deg(720.0)));
        assert_eq!((l.joint_acceleration.actuated, l.joint_acceleration.passive), (100.0, deg(3600.0)));
        assert_eq!((l.leg_singularity, l.leg_singularity_traj), (1e6, 1e5));
        assert_eq!(l.configuration_jump, deg(10.0));
        assert!(!l.inactive_joint);
        assert_eq!((l.max_chain_length, l.max_platform_base_ratio), (Some(2.0), Some(0.8)));
        assert_eq!(l.yield_strength, 250e6);
        assert_eq!(l.position_error, None);
        assert_eq!(l.encoder_resolution, arcsec_to_rad(14.0));
        assert_eq!(l.material_stress, Limit::hard(0.8));
        assert_eq!(l.actuator_torque, Some(Limit::hard(50.0)));
        assert_eq!(l.condition, None);

        let o = t.objectives();
        assert_eq!(o.list, [Objective::Mass, Objective::F4, Objective::Energy]);
        assert_eq!(o.weights, [1.0, 2.0, 0.5]);
        assert_eq!((o.f1_mode, o.f1_segments), (F1Mode::Exact, F1Segments::Last));
        let op = t.options();
        assert_eq!((op.assembly, op.mode_selection), (AssemblyFilter::Alternating, ModeSelection::Scalar));
        assert!(!op.self_collision && !op.design_optimization);
        assert_eq!(
            (op.ik_random_starts, op.collision_diameter, op.installspace_segment_points),
            (5, 0.05, 3)
        );
        let names: Vec<_> = t.constraints().iter().map(|c| c.constraint.name()).collect();
        assert_eq!(
            names,
            [
                "material_stress",
                "actuator_torque",
                "joint_range",
                "joint_velocity",
                "joint_acceleration",
                "installation_space",
                "obstacle",
                "hierarchy"
            ]
        );
    }

    #[test]
    fn minimal_files_and_defaults() {
        // A cylinder without centres, default parameters, no spaces.
        let t = parse_task_file(
            "[task]\nmounting = \"floor\"\n[reference_points]\n\
             cylinder = { center = [0, 0, 1], radius = 0.1, height = 0.2, n_circle = 4, centers = false }\n",
        )
        .unwrap();
        assert_eq!(t.reference_points().len(), 8);
        assert_eq!(t.reference_points()[4][2], 1.2);
        assert_eq!(t.parameters().base_position[2], BaseCoordinate::Optimized(None));
        assert_eq!(*t.limits(), Limits::custom_default());
        assert_eq!(*t.options(), TaskOptions::custom_default());
        assert!(!t.spaces().has_installation_space() && t.spaces().interaction().is_none());
        // A trajectory alone supplies the IK points; both points forms combine, cylinder first.
        let t = parse_task_file(
            "[task]\nmounting = \"ceiling\"\n[trajectory]\n\
             poses = { a = [0, 0, 1, 0, 0, 0], b = [0.1, 0, 1, 0, 0, 0] }\n\
             sequence = [\"b\", \"a\", \"b\"]\n",
        )
        .unwrap();
        assert_eq!(t.ik_points().len(), 2);
        assert_eq!(t.key_pose_names(), ["b", "a"]);
        assert_eq!(t.ik_point_label(0), "b");
        let e = err("[task]\nmounting = \"floor\"\n");
        assert_eq!(e.key(), Some("reference_points"));
        let e = err("[task]\nmounting = \"floor\"\n[reference_points]\n");
        assert_eq!(e, TaskFileError::MissingKey { key: "reference_points.cylinder".into() });
    }
}
