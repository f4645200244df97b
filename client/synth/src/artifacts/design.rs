//! The physical side of the results (docs/interfaces.md §5 "Additions"): the physical values of
//! the normalized parameters (`structures/<NAME>/parameters.csv`, the report's dimension table)
//! and every selected design as a robot file (`designs/<label>.toml`, docs/interfaces.md §1)
//! that `prfit robot` reads.
//!
//! A design is re-evaluated on the run's task (the evaluation is deterministic, docs/model.md
//! §5.6, so this is the particle the run evaluated): the robot file gets the robot of
//! [`ParameterLayout::to_robot`](prfit_core::robot::params::ParameterLayout::to_robot), the task's
//! inertial model with the link section of the design search (docs/model.md §7), and as
//! `[robot.assembly]` the joint angles of the chosen assembly mode at the start of the task
//! trajectory, which make `prfit robot` solve every leg on the design's branch.

use prfit_core::analysis::RobotSpec;
use prfit_core::dynamics::TubeSection;
use prfit_core::evaluation::{Model, Workspace, evaluate_detail};
use prfit_core::input::write_robot_file;
use prfit_core::robot::params::PhysicalUnit;

use crate::data::{Particle, SelectedDesign, StructureRun, SynthResult, elbow_signs_text};
use crate::run::SynthTask;

/// The compiled model of every structure of `result` (in structure order) on the run's `task`
/// whose parameter layout is the one the run used; `None` for structures whose layout differs
/// (a result not made by this version or not on this task).
pub(super) fn models(result: &SynthResult, task: &SynthTask) -> Vec<Option<Model>> {
    result
        .structures
        .iter()
        .map(|run| {
            let model = task.compile(&run.name).ok()?;
            let names = model.layout().parameters().iter().map(|p| p.name);
            names.eq(run.parameters.iter().map(|p| p.name.as_str())).then_some(model)
        })
        .collect()
}

/// One physical value of a parameter: `<name>_m` (m) or `<name>_deg` (converted from rad).
#[derive(Clone, Debug, PartialEq)]
pub struct PhysicalValue {
    /// Column name: the layout name with the unit suffix (`leg_a2_m`, `base_rot_z_deg`).
    pub column: String,
    /// The value in metres or degrees.
    pub value: f64,
}

/// Column names of the physical values of `model`'s parameters (`<name>_m`, `<name>_deg`).
pub(super) fn physical_columns(model: &Model) -> Vec<String> {
    let layout = model.layout();
    layout
        .parameters()
        .iter()
        .zip(layout.physical_units())
        .map(|(p, unit)| match unit {
            PhysicalUnit::Metre => format!("{}_m", p.name),
            PhysicalUnit::Radian => format!("{}_deg", p.name),
        })
        .collect()
}

/// The physical values of the normalized parameters `params` of `model` (docs/model.md §1.7,
/// [`ParameterLayout::physical`](prfit_core::robot::params::ParameterLayout::physical)), angles
/// in degrees; `None` if `params` is not a valid vector of the layout.
pub(super) fn physical_values(model: &Model, params: &[f64]) -> Option<Vec<PhysicalValue>> {
    let layout = model.layout();
    let values = layout.physical(params).ok()?;
    Some(
        physical_columns(model)
            .into_iter()
            .zip(layout.physical_units())
            .zip(values)
            .map(|((column, unit), v)| PhysicalValue {
                column,
                value: if unit == PhysicalUnit::Radian { v.to_degrees() } else { v },
            })
            .collect(),
    )
}

/// A design as a concrete robot.
#[derive(Clone, Debug, PartialEq)]
pub struct DesignExport {
    /// The robot with its inertial model and the per-leg IK start of its assembly mode.
    pub spec: RobotSpec,
    /// End-effector pose at the start of the task trajectory in the base frame (m; rad), where
    /// the IK start angles are the mode's exact joint angles (the `--pose` of `prfit robot`).
    pub start_pose: [f64; 6],
    /// Chosen assembly mode (docs/model.md §2.3).
    pub assembly_mode: Option<u8>,
    /// Elbow signs of the chosen mode (docs/model.md §2.3).
    pub elbow_signs: Option<[i8; 6]>,
}

/// Re-evaluates the normalized parameters `params` of `model` and returns the design as a
/// robot: geometry from the layout (gravity of the task), the task's inertial model with the
/// link section chosen by the design search (if it ran), and as IK start of each leg the joint
/// angles of the chosen mode at the first trajectory sample. Fails, with the reason, for a
/// vector the layout rejects or a design that reaches no trajectory sample.
pub fn export_design(model: &Model, params: &[f64]) -> Result<DesignExport, String> {
    let mut description = model.layout().to_robot(params).map_err(|e| format!("invalid parameters: {e}"))?;
    description.gravity = *model.task().gravity();
    let (evaluation, detail) = evaluate_detail(model, params, &mut Workspace::new(model));
    let Some(first) = detail.samples.first() else {
        return Err(format!("the design reaches no trajectory sample (stage {})", evaluation.stage));
    };
    let mut inertia = model.task().inertial_model();
    let [outer_diameter, wall_thickness] = evaluation.link_section;
    if outer_diameter.is_finite() && wall_thickness.is_finite() {
        inertia.section = TubeSection { outer_diameter, wall_thickness };
    }
    Ok(DesignExport {
        spec: RobotSpec { description, inertia, joint_limits: None, ik_start: Some(first.q) },
        start_pose: first.x,
        assembly_mode: evaluation.assembly_mode,
        elbow_signs: evaluation.elbow_signs,
    })
}

impl DesignExport {
    /// The `--pose` value of `prfit robot` for [`DesignExport::start_pose`]: `X,Y,Z,RX,RY,RZ`
    /// in m and deg, shortest round-trip decimals.
    pub fn pose_argument(&self) -> String {
        let x = &self.start_pose;
        let values = [x[0], x[1], x[2], x[3].to_degrees(), x[4].to_degrees(), x[5].to_degrees()];
        values.map(|v| v.to_string()).join(",")
    }
}

/// One selected design with what the results say about it physically.
#[derive(Clone, Debug, PartialEq)]
pub struct DesignSheet {
    /// The selection (label, title, member).
    pub design: SelectedDesign,
    /// Short structure name.
    pub structure: String,
    /// Physical values of its parameters (empty without a model).
    pub dimensions: Vec<PhysicalValue>,
    /// The robot and the text of `designs/<label>.toml`, or why it could not be exported.
    pub robot: Result<(DesignExport, String), String>,
}

/// The sheet of every design of `designs` (members in range), with the `models` of
/// [`models`].
pub(super) fn sheets(
    result: &SynthResult,
    designs: &[SelectedDesign],
    models: &[Option<Model>],
) -> Vec<DesignSheet> {
    designs
        .iter()
        .map(|d| {
            let (s, i) = d.member;
            let run = &result.structures[s];
            let params = &run.particles[i].params;
            let model = models.get(s).and_then(Option::as_ref);
            let dimensions = model.and_then(|m| physical_values(m, params)).unwrap_or_default();
            let robot = match model {
                Some(m) => export_design(m, params).and_then(|export| {
                    let text = design_file(d, &export, run, &run.particles[i])?;
                    Ok((export, text))
                }),
                None => Err(format!(
                    "the parameter layout of {} on task `{}` is not the one of this run",
                    run.name, result.settings.task
                )),
            };
            DesignSheet { design: d.clone(), structure: run.name.clone(), dimensions, robot }
        })
        .collect()
}

/// The text of `designs/<label>.toml`: a comment header (design, structure, assembly mode,
/// elbow signs, physical objective values and the `prfit robot` command of the trajectory
/// start), then the robot file.
fn design_file(
    design: &SelectedDesign,
    export: &DesignExport,
    run: &StructureRun,
    particle: &Particle,
) -> Result<String, String> {
    let (iteration, phys) = (particle.iteration, &particle.phys);
    let body = write_robot_file(&export.spec).map_err(|e| e.to_string())?;
    let line = |s: &str| s.replace(['\n', '\r'], " ");
    let mut h = String::new();
    h.push_str(&format!("# prfit synth design `{}`: {}\n", line(&design.label), line(&design.title)));
    h.push_str(&format!("# structure {} ({}), iteration {iteration}\n", run.name, run.catalog_name));
    let mode = export.assembly_mode.map_or("none".to_owned(), |m| m.to_string());
    let signs = export.elbow_signs.as_ref().map_or("none".to_owned(), elbow_signs_text);
    h.push_str(&format!("# assembly mode {mode}, elbow signs {signs} (legs 1..6, docs/model.md §2.3)\n"));
    let values: Vec<String> = run
        .objectives
        .iter()
        .zip(phys)
        .filter(|(_, v)| !v.is_nan())
        .map(|(o, v)| format!("{} = {v} {}", o.name, o.unit))
        .collect();
    if !values.is_empty() {
        h.push_str(&format!("# objectives (physical): {}\n", values.join(", ")));
    }
    h.push_str(&format!(
        "# at the start of the task trajectory (pose in the base frame, m and deg):\n#   prfit robot designs/{}.toml --pose={}\n\n",
        line(&design.label),
        export.pose_argument()
    ));
    h.push_str(&body);
    Ok(h)
}
