//! The fitness pipeline (SPEC.md §5.1): a pure function of (model, p) with early abort in band
//! order. Scratch lives in a per-thread [`Workspace`], allocated once per model and reset per
//! particle (SPEC.md §10.2 rule 1).
//!
//! Groups, each checked in descending band order:
//! 1. input (§1.7) → `invalid_input`;
//! 2. parameter checks, codes 44 … 36 (this module);
//! 3. reference points: pre-checks 35, 34, assembly modes (33, 32 for discovery failures), then
//!    per mode codes 33 … 23 (`reference.rs`);
//! 4. trajectory of every surviving mode in ascending index: monitored codes 22, 21, 20, 19, 14,
//!    then 18 … 15 and 13 … 11 (`trajectory.rs`);
//! 5. post-trajectory codes 10 … 1 and the objectives (`post.rs`);
//! 6. mode selection (§5.5).
//!
//! Conventions where SPEC.md leaves room:
//! * A failure before any assembly mode exists (groups 1–2, codes 35 and 34, a failed discovery)
//!   ends the particle; every later failure ends only its mode, and a NaN or failed
//!   factorization inside a mode is that mode's `numeric_error` with the group's value.
//! * Physical values and raw constraints G are reported for the quantities reached in band
//!   order (`null` otherwise); `hierarchy` always. Soft f1–f3 and the objectives without a check
//!   are reached only by valid modes.
//! * G of the condition number, position error, joint range, self-collision, installation space
//!   and obstacles is the worst value over every configuration evaluated (IK points and
//!   trajectory samples); the `condition`, `positionerror` and `jointrange` objectives and the
//!   selection tie-breaker use the trajectory samples only.
//! * `material_stress` G is taken after §7: the chosen section's stress, `r_min·f_lim` if no
//!   section is strong enough, else (design off, or all feasible sections collide) the default
//!   section's stress.
//! * Without an interaction space f1–f3 are normalized 0 with physical `null` and G = −1, like f1
//!   without a qualifying contact point.
//! * Codes 41 (`param_base_tilt`), 40 (`param_min_joint_distance`) and 37
//!   (`param_conic_base_elevation`) need limits that no task can set, so they never apply.
//! * Points-only tasks: the IK points at rest are the samples; the trajectory-IK events
//!   (22, 21, 20, 19, 14) and the inactive-joint check (18) do not apply, joint spans (17) are
//!   max − min over the points, dynamics are static and f6 = 0.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::Matrix3;

use super::constraints::{
    ConstraintValues, hierarchy, installation_space, lower_limit, obstacle, self_collision, upper_limit,
};
use super::detail::{Detail, mode_detail};
use super::model::Model;
use super::result::Evaluation;
use super::selection::{MAX_OBJECTIVES, ModeSummary, select_mode};
use super::stage::{NumericErrorGroup, Penalty};
use super::{post, reference, trajectory};
use crate::collision::CollisionConfig;
use crate::dynamics::{InertialModel, RobotInertia, TubeSection};
use crate::kinematics::assembly::AssemblyMode;
use crate::kinematics::{ACTUATOR_RESOLUTION, TrajIkLimits, particle_seed};
use crate::math::Pose;
use crate::robot::params::RadiusLimits;
use crate::robot::{JointKind, Robot, RobotDescription};
use crate::task::{Constraint, Objective, Task, WorldToBase};

pub use super::workspace::Workspace;

/// Half-width of the forbidden neighbourhoods of the conic base elevation around 0, 90° and 180°
/// (rad, `param_conic_base_near_axis`, SPEC.md §5.2 code 36).
pub const CONIC_AXIS_MARGIN: f64 = 5.0 * PI / 180.0;

/// Smallest admissible `Σ|d|/Σ|a|` of a mirrored leg (`param_mirror_ratio`, SPEC.md §5.2 code 44).
pub const MIN_MIRROR_RATIO: f64 = 0.05;

/// Evaluates the normalized parameter vector `p` (SPEC.md §5): the chosen assembly mode's stage,
/// penalty or aggregate, objectives, physical values and raw constraints. Deterministic in
/// `(model, p)`; `ws` should come from [`Workspace::new`] for `model` (another model's workspace
/// is rebuilt, which allocates) and is reset here. No heap allocation.
pub fn evaluate(model: &Model, p: &[f64], ws: &mut Workspace) -> Evaluation {
    run(model, p, ws).0
}

/// [`evaluate`] plus the per-sample detail of the chosen mode (SPEC.md §5.7, INTERFACES.md §3
/// `--detail`): time, end-effector pose vector `x` in frame 0, joint angles and actuator torques.
/// The chosen mode's trajectory is recomputed (allocates the detail).
pub fn evaluate_detail(model: &Model, p: &[f64], ws: &mut Workspace) -> (Evaluation, Detail) {
    let (evaluation, particle) = run(model, p, ws);
    let detail = match (particle, evaluation.assembly_mode) {
        (Some(particle), Some(index)) => {
            let mode = ws.assembly.modes().iter().find(|m| m.index == usize::from(index)).copied();
            let record = ws.modes.iter().find(|r| r.index == index).copied();
            match (mode, record) {
                (Some(mode), Some(record)) => mode_detail(&particle, ws, &mode, &record),
                _ => Detail::default(),
            }
        }
        _ => Detail::default(),
    };
    (evaluation, detail)
}

/// The pipeline; also returns the particle context for [`evaluate_detail`] when modes exist.
pub(super) fn run<'a>(model: &'a Model, p: &[f64], ws: &mut Workspace) -> (Evaluation, Option<Particle<'a>>) {
    if !ws.fits(model) {
        // A workspace of another model (a caller error): rebuild it rather than misindex.
        *ws = Workspace::new(model);
    }
    ws.reset();
    let Ok(desc) = model.layout().to_robot(p) else {
        return (particle_evaluation(model, Penalty::invalid_input()), None);
    };
    if let Some(penalty) = parameter_checks(model, &desc) {
        return (particle_evaluation(model, penalty), None);
    }
    let particle = match Particle::new(model, desc, p, ws) {
        Ok(pt) => pt,
        Err(penalty) => return (particle_evaluation(model, penalty), None),
    };
    if let Err(penalty) = reference::particle_checks(&particle, ws) {
        return (particle_evaluation(model, penalty), None);
    }
    for m in 0..ws.assembly.modes().len() {
        let mode = ws.assembly.modes()[m];
        let rec = evaluate_mode(&particle, ws, &mode);
        ws.summaries.push(rec.summary(model.task()));
        ws.modes.push(rec);
    }
    let task = model.task();
    let Some(chosen) = select_mode(&ws.summaries, task.options().mode_selection, task.objectives()) else {
        let penalty = Penalty::numeric_error(NumericErrorGroup::ReferencePoints);
        return (particle_evaluation(model, penalty), None);
    };
    let evaluation = mode_evaluation(model, &ws.modes[chosen]);
    (evaluation, Some(particle))
}

/// One mode through groups 3–5 (SPEC.md §5.1); the first violation ends it.
fn evaluate_mode(pt: &Particle<'_>, ws: &mut Workspace, mode: &AssemblyMode) -> ModeRecord {
    let mut values = ModeValues::new();
    let outcome = reference::mode_checks(pt, ws, mode, &mut values)
        .and_then(|()| trajectory::mode_trajectory(pt, ws, mode, &mut values))
        .and_then(|()| post::post_trajectory(pt, ws, mode, &mut values));
    let penalty = match outcome {
        Ok(aggregate) => Penalty::valid(aggregate),
        Err(penalty) => penalty,
    };
    ModeRecord { index: mode.index as u8, penalty, values }
}

/// Everything a particle needs that does not change between its modes.
pub(super) struct Particle<'a> {
    /// The task.
    pub task: &'a Task,
    /// The robot of the particle, with the task's gravity.
    pub robot: Robot,
    /// World → base frame change (SPEC.md §4.1).
    pub world_to_base: WorldToBase,
    /// `R_W_0`.
    pub rot_w_0: Matrix3<f64>,
    /// `R_W_0 R_0_Ai` per leg: forces given in the world frame act on leg-base coordinates (f1).
    pub rot_w_a: [Matrix3<f64>; 6],
    /// Particle seed of every random stream (SPEC.md §2.2).
    pub seed: u64,
    /// Leg reach `L_leg` (m).
    pub leg_reach: f64,
    /// Inertial model of the task (default section).
    pub inertial: InertialModel,
    /// Inertial parameters with the default section.
    pub inertia: RobotInertia,
    /// Encoder resolution of the task relative to the 7″ of [`ACTUATOR_RESOLUTION`].
    pub encoder_scale: f64,
    /// Joint kinds j = 1..6 of the leg chain.
    pub kinds: [JointKind; 6],
    /// Trajectory IK limits (SPEC.md §2.4, §4.3).
    pub traj_limits: TrajIkLimits,
    /// Collision bodies (SPEC.md §6.1).
    pub collision_config: CollisionConfig,
}

impl<'a> Particle<'a> {
    /// The robot of `desc` (gravity of the task), its frame change, the IK points, spaces and
    /// collision model in frame 0 (written into `ws`). An IK point that is invalid in frame 0 is a
    /// numeric error of the reference-point group.
    fn new(
        model: &'a Model,
        mut desc: RobotDescription,
        p: &[f64],
        ws: &mut Workspace,
    ) -> Result<Self, Penalty> {
        let task = model.task();
        desc.gravity = *task.gravity();
        let robot = Robot::new(&desc);
        let world_to_base = WorldToBase::new(&robot.t_w_0);
        let numeric = Penalty::numeric_error(NumericErrorGroup::ReferencePoints);
        for (k, x_w) in task.ik_points().iter().enumerate() {
            let x = world_to_base.pose(x_w, None).ok_or(numeric)?;
            ws.ik_x[k] = x;
            ws.ik_poses[k] = Pose::from_xyz_euler(&x);
        }
        task.spaces().to_base_into(&world_to_base, &mut ws.spaces);
        let collision_config = CollisionConfig::with_collision_diameter(task.options().collision_diameter);
        ws.collision.rebuild(&robot, &collision_config);
        let inertial = task.inertial_model();
        let inertia = RobotInertia::new(&robot, &inertial);
        let rot_w_0 = robot.t_w_0.rot;
        let rot_w_a = std::array::from_fn(|i| rot_w_0 * robot.base_frames[i].rot);
        let leg_reach = robot.legs[0].reach();
        if !leg_reach.is_finite() || !robot.t_w_0.pos.iter().all(|v| v.is_finite()) {
            return Err(numeric);
        }
        Ok(Particle {
            task,
            kinds: robot.structure.chain.joint_kinds(),
            robot,
            world_to_base,
            rot_w_0,
            rot_w_a,
            seed: particle_seed(&ws.structure_name, p),
            leg_reach,
            inertial,
            inertia,
            encoder_scale: task.limits().encoder_resolution / ACTUATOR_RESOLUTION,
            traj_limits: TrajIkLimits::from_limits(task.limits()),
            collision_config,
        })
    }

    /// Number of evaluated samples of a mode: trajectory samples, or the IK points of a
    /// points-only task (SPEC.md §2.4 last paragraph).
    pub fn n_samples(&self) -> usize {
        self.task.trajectory().map_or(self.task.ik_points().len(), |t| t.len())
    }

    /// Sampling period `Ts` (s); 0 for a points-only task.
    pub fn ts(&self) -> f64 {
        self.task.trajectory().map_or(0.0, |t| t.limits().ts)
    }
}

/// Raw results of one assembly mode as far as its evaluation got; NaN = not reached.
#[derive(Clone, Copy, Debug)]
pub(super) struct ModeValues {
    /// Largest `cond(J_qa_x)` over every evaluated configuration (IK points, samples).
    pub cond_max: f64,
    /// Largest position error over every evaluated configuration (m).
    pub position_error_max: f64,
    /// Largest joint span relative to its allowed span (circular at the IK points, max − min on
    /// the trajectory).
    pub joint_range_ratio: f64,
    /// Largest `|q̇_j|/q̇_max,j` on the trajectory.
    pub velocity_ratio: f64,
    /// Largest `|q̈_j|/q̈_max,j` on the trajectory.
    pub acceleration_ratio: f64,
    /// Smallest signed §6 pair distance over the checked configurations (m).
    pub collision_distance: f64,
    /// Largest installation-space excess `d_out` (m).
    pub installation_excess: f64,
    /// Largest obstacle penetration depth (m).
    pub obstacle_depth: f64,
    /// Material stress `f_ms` for G (dimensionless): the chosen section's after §7, `r_min·f_lim`
    /// if no section is strong enough, else the default section's.
    pub material_stress: f64,
    /// f1, f2, f3 reached without a qualifying point or interaction space: physical `null`,
    /// normalized 0, G = −1 (SPEC.md §5.3).
    pub no_point: [bool; 3],
    /// Link section chosen by the design optimization (SPEC.md §7), if it ran and succeeded.
    pub section: Option<TubeSection>,
    /// Physical objective values by [`Objective`] (`o as usize`).
    pub physical: [f64; MAX_OBJECTIVES],
    /// Normalized objective values by [`Objective`] (valid modes).
    pub normalized: [f64; MAX_OBJECTIVES],
    /// `max_k cond(J_qa_x)` over the samples (selection tie-breaker, `condition` objective).
    pub sample_cond_max: f64,
    /// Largest position error over the samples (m, `positionerror` objective).
    pub sample_position_error_max: f64,
    /// Largest trajectory span (max − min) relative to its allowed span (`jointrange`).
    pub traj_span_ratio: f64,
    /// Span of that critical joint (rad, `jointrange` physical value).
    pub traj_span_critical: f64,
    /// Moved mass (kg, selection tie-breaker).
    pub moved_mass: f64,
}

impl ModeValues {
    pub(super) fn new() -> Self {
        Self {
            cond_max: f64::NAN,
            position_error_max: f64::NAN,
            joint_range_ratio: f64::NAN,
            velocity_ratio: f64::NAN,
            acceleration_ratio: f64::NAN,
            collision_distance: f64::NAN,
            installation_excess: f64::NAN,
            obstacle_depth: f64::NAN,
            material_stress: f64::NAN,
            no_point: [false; 3],
            section: None,
            physical: [f64::NAN; MAX_OBJECTIVES],
            normalized: [f64::NAN; MAX_OBJECTIVES],
            sample_cond_max: f64::NAN,
            sample_position_error_max: f64::NAN,
            traj_span_ratio: f64::NAN,
            traj_span_critical: f64::NAN,
            moved_mass: f64::NAN,
        }
    }

    /// The physical value of `o`.
    #[inline]
    pub(super) fn phys(&self, o: Objective) -> f64 {
        self.physical[o as usize]
    }

    /// Sets the physical value of `o`.
    #[inline]
    pub(super) fn set_phys(&mut self, o: Objective, v: f64) {
        self.physical[o as usize] = v;
    }
}

/// `max(a, b)` where NaN means "not reached yet" (a reached value wins).
#[inline]
pub(super) fn max_reached(a: f64, b: f64) -> f64 {
    if a.is_nan() {
        b
    } else if b.is_nan() {
        a
    } else {
        a.max(b)
    }
}

/// `min(a, b)` where NaN means "not reached yet".
#[inline]
pub(super) fn min_reached(a: f64, b: f64) -> f64 {
    if a.is_nan() {
        b
    } else if b.is_nan() {
        a
    } else {
        a.min(b)
    }
}

/// The outcome of one assembly mode.
#[derive(Clone, Copy, Debug)]
pub(super) struct ModeRecord {
    /// `assembly_mode` (0..63).
    pub index: u8,
    /// First violation or `valid` with the aggregate.
    pub penalty: Penalty,
    /// What was computed.
    pub values: ModeValues,
}

impl ModeRecord {
    /// What the mode selection needs (SPEC.md §5.5): the normalized values in the order of the
    /// enabled objective list.
    fn summary(&self, task: &Task) -> ModeSummary {
        if !self.penalty.stage().is_valid() {
            return ModeSummary::invalid(self.penalty.value());
        }
        let list = &task.objectives().list;
        let mut enabled = [0.0; MAX_OBJECTIVES];
        for (v, o) in enabled.iter_mut().zip(list) {
            *v = self.values.normalized[*o as usize];
        }
        let n = list.len().min(MAX_OBJECTIVES);
        ModeSummary::valid(&enabled[..n], self.values.sample_cond_max, self.values.moved_mass)
    }
}

/// An evaluation that ended before any assembly mode existed (groups 1–3): every objective equals
/// the penalty, only the hierarchy value is reported.
fn particle_evaluation(model: &Model, penalty: Penalty) -> Evaluation {
    let record = model.record();
    let mut e = Evaluation::penalty(penalty.stage(), penalty.value(), record);
    if let Some(k) = record.constraint_index(Constraint::Hierarchy) {
        e.constraints[k] = hierarchy(&penalty);
    }
    e
}

/// The reported evaluation of a mode (SPEC.md §5.7).
fn mode_evaluation(model: &Model, rec: &ModeRecord) -> Evaluation {
    let record = model.record();
    let penalty = rec.penalty;
    let v = &rec.values;
    let mut e = Evaluation::penalty(penalty.stage(), penalty.value(), record);
    e.assembly_mode = Some(rec.index);
    let valid = penalty.stage().is_valid();
    for (k, &o) in record.objectives.iter().enumerate() {
        if valid {
            e.objectives[k] = v.normalized[o as usize];
        }
        e.physical[k] = v.physical[o as usize];
    }
    let g = constraint_values(model.task(), v, &penalty);
    for (k, info) in record.constraints.iter().enumerate() {
        e.constraints[k] = g.get(info.constraint);
    }
    if let Some(s) = v.section {
        e.link_section = [s.outer_diameter, s.wall_thickness];
    }
    e
}

/// Raw constraint values G of a mode (SPEC.md §5.4); NaN where not reached.
fn constraint_values(task: &Task, v: &ModeValues, penalty: &Penalty) -> ConstraintValues {
    let limits = task.limits();
    let mut g = ConstraintValues::new();
    if let Some(l) = limits.condition {
        g.set(Constraint::Condition, upper_limit(v.cond_max, l.value));
    }
    if let Some(l) = limits.position_error {
        g.set(Constraint::PositionError, upper_limit(v.position_error_max, l.value));
    }
    g.set(Constraint::MaterialStress, upper_limit(v.material_stress, limits.material_stress.value));
    let lower = [
        (Constraint::DetectionTorque, limits.detection_torque, Objective::F1),
        (Constraint::ClampingAngle, limits.clamping_angle, Objective::F2),
        (Constraint::ClampingDistance, limits.clamping_distance, Objective::F3),
    ];
    for (k, (c, limit, o)) in lower.into_iter().enumerate() {
        if let Some(l) = limit {
            g.set(c, if v.no_point[k] { -1.0 } else { lower_limit(v.phys(o), l.value) });
        }
    }
    if let Some(l) = limits.actuator_torque {
        g.set(Constraint::ActuatorTorque, upper_limit(v.phys(Objective::F5), l.value));
    }
    g.set(Constraint::JointRange, upper_limit(v.joint_range_ratio, 1.0));
    g.set(Constraint::JointVelocity, upper_limit(v.velocity_ratio, 1.0));
    g.set(Constraint::JointAcceleration, upper_limit(v.acceleration_ratio, 1.0));
    g.set(Constraint::SelfCollision, self_collision(v.collision_distance));
    g.set(Constraint::InstallationSpace, installation_space(v.installation_excess));
    g.set(Constraint::Obstacle, obstacle(v.obstacle_depth));
    g.set(Constraint::Hierarchy, hierarchy(penalty));
    g
}

/// Group 2 (SPEC.md §5.1, §5.2 codes 44 … 36): checks on the parameters alone, in descending
/// band order; `None` if all pass.
///
/// Codes 41 (`param_base_tilt`), 40 (`param_min_joint_distance`) and 37
/// (`param_conic_base_elevation`) need limits (`φ_max`, `L_min`, `γ_max`) that no task defines
/// (SPEC.md §4.3/§4.5 list none), so they never apply.
fn parameter_checks(model: &Model, desc: &RobotDescription) -> Option<Penalty> {
    let structure = model.structure();
    let limits = model.task().limits();
    let settings = model.layout().settings();
    if structure.mirror {
        let sum = |v: &[f64; 6]| v.iter().map(|x| x.abs()).sum::<f64>();
        let r = sum(&desc.leg.d) / sum(&desc.leg.a);
        if !(r >= MIN_MIRROR_RATIO) {
            return Some(Penalty::param_mirror_ratio(r));
        }
    }
    if let Some(limit) = limits.max_platform_base_ratio {
        let ratio = desc.platform.radius / desc.base.radius;
        if !(ratio <= limit) {
            return Some(Penalty::param_platform_base_ratio(ratio, limit));
        }
    }
    if let Some(limit) = limits.max_chain_length {
        let reach = desc.leg.reach();
        if !(reach <= limit) {
            return Some(Penalty::param_chain_length(reach, limit));
        }
    }
    if let RadiusLimits::Absolute(bounds) = settings.platform_radius {
        let r = structure.platform.effective_radius(&desc.platform);
        if let Some(rho) = relative_excess(r, bounds) {
            return Some(Penalty::param_platform_size(rho));
        }
    }
    if let RadiusLimits::Absolute(bounds) = settings.base_radius {
        let r = structure.base.effective_radius(&desc.base);
        if let Some(rho) = relative_excess(r, bounds) {
            return Some(Penalty::param_base_size(rho));
        }
    }
    if structure.base.has_elevation() {
        let gamma = desc.base.angle;
        let delta = gamma.abs().min((gamma - FRAC_PI_2).abs()).min((gamma - PI).abs());
        if !(delta >= CONIC_AXIS_MARGIN) {
            return Some(Penalty::param_conic_base_near_axis(gamma));
        }
    }
    None
}

/// Relative excess of `r` over `[lo, hi]`: `r/hi − 1` above, `1 − r/lo` below, `None` inside
/// (NaN counts as an excess).
fn relative_excess(r: f64, [lo, hi]: [f64; 2]) -> Option<f64> {
    if r > hi {
        Some(r / hi - 1.0)
    } else if r < lo {
        Some(1.0 - r / lo)
    } else if r.is_nan() {
        Some(f64::NAN)
    } else {
        None
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::evaluation::stage::Stage;
    use crate::math::SplitMix64;
    use crate::task::hrc::hrc_definition;
    use crate::task::{Limit, TaskDefinition};

    fn hrc_model() -> Model {
        Model::compile("6-RUS:G6P4", Task::hrc(), "hrc").expect("model")
    }

    fn custom_model(edit: impl FnOnce(&mut TaskDefinition)) -> Model {
        let mut def = hrc_definition();
        edit(&mut def);
        Model::compile("6-RUS:G6P4", Task::new(def).expect("task"), "custom").expect("model")
    }

    /// Valid HRC particles of 6-RUS:G6P4 found by `search_valid` (seed 7).
    pub(crate) const VALID: [[f64; 13]; 2] = [
        [
            2.0,
            -0.14763897029005435,
            0.7843450979042172,
            0.4764699811701135,
            1.4951963993724071,
            -6.752381585019285e-5,
            -0.018043323149775928,
            2.497009336911781,
            0.6292392017143973,
            0.2585416263270408,
            0.12200309477665226,
            0.26924231886858563,
            1.1564132846374535,
        ],
        [
            2.0,
            0.17620585224775354,
            -0.7156970887184135,
            0.45878009664955277,
            1.5071584777069398,
            0.03182015481890281,
            -0.03312390662566596,
            2.409406799163098,
            -0.6231298059318697,
            0.18401998086504467,
            0.07367101146558949,
            0.5304035769868127,
            1.0847372339305177,
        ],
    ];

    /// A uniform random particle within the layout bounds.
    fn uniform_particle(model: &Model, rng: &mut SplitMix64) -> Vec<f64> {
        model.layout().parameters().iter().map(|i| rng.uniform(i.lower, i.upper)).collect()
    }

    /// A random 6-RUS:G6P4 particle biased toward the HRC geometry: scale 2 m, crank 0.15–0.5 m,
    /// rod 1.0–1.8 m, small offsets, base 2.1–2.6 m high, radii well inside their limits.
    pub(crate) fn biased_particle(rng: &mut SplitMix64) -> Vec<f64> {
        let sign = |rng: &mut SplitMix64| if rng.next_f64() < 0.5 { -1.0 } else { 1.0 };
        let half_pi = std::f64::consts::FRAC_PI_2;
        let s = 2.0;
        vec![
            s,
            sign(rng) * rng.uniform(0.15, 0.5) / s,
            sign(rng) * rng.uniform(1.0, 1.8) / s,
            rng.uniform(0.0, half_pi),
            rng.uniform(0.0, half_pi),
            rng.uniform(-0.1, 0.1) / s,
            rng.uniform(-0.1, 0.1) / s,
            rng.uniform(2.1, 2.6),
            rng.uniform(-PI, PI),
            rng.uniform(0.15, 0.5),
            rng.uniform(0.05, 0.2),
            rng.uniform(0.2, 1.0),
            rng.uniform(0.2, 1.2),
        ]
    }

    /// The flat record with `eval_us = 0`, as bits (NaN payloads included).
    fn record_bits(model: &Model, e: &Evaluation) -> Vec<u64> {
        let mut out = vec![0.0; model.record().width()];
        e.write_record(model.record(), 0.0, &mut out);
        out.iter().map(|v| v.to_bits()).collect()
    }

    /// Invariants every evaluation satisfies (SPEC.md §5.2, §5.4, §5.7).
    fn check_invariants(model: &Model, e: &Evaluation) {
        let record = model.record();
        assert!(e.fval.is_finite(), "{}: fval {}", e.stage, e.fval);
        assert!(e.stage.band().contains(e.fval), "{} = {:e} outside its band", e.stage, e.fval);
        let h = record.constraint_index(Constraint::Hierarchy).unwrap();
        let hierarchy = e.constraints[h];
        if e.stage.is_valid() {
            assert_eq!(hierarchy, -1.0);
            for k in 0..record.n_objectives() {
                assert!((0.0..=999.999).contains(&e.objectives[k]), "{}", record.objectives[k]);
            }
            for (k, c) in record.constraints.iter().enumerate() {
                assert!(!e.constraints[k].is_nan(), "valid particle with unreached {}", c.constraint);
                if c.hard {
                    assert!(e.constraints[k] <= 0.0, "valid particle violates hard {}", c.constraint);
                }
            }
            assert!(e.assembly_mode.is_some());
        } else {
            assert!((hierarchy - (1.0 + (e.fval / 1e3).log10())).abs() < 1e-12);
            assert!(e.objectives[..record.n_objectives()].iter().all(|&o| o == e.fval));
        }
    }

    #[test]
    fn random_particles_never_panic_and_stay_in_band() {
        let model = hrc_model();
        let mut ws = Workspace::new(&model);
        let mut rng = SplitMix64::new(2024);
        let mut stages = std::collections::BTreeSet::new();
        for n in 0..240 {
            let p = if n % 3 == 0 { biased_particle(&mut rng) } else { uniform_particle(&model, &mut rng) };
            let e = evaluate(&model, &p, &mut ws);
            check_invariants(&model, &e);
            stages.insert(e.stage);
        }
        // The sample reaches several groups: parameter checks, reference points, trajectory.
        assert!(stages.iter().any(|s| s.code() >= 36 && s.code() <= 44), "{stages:?}");
        assert!(stages.iter().any(|s| (23..=35).contains(&s.code())), "{stages:?}");
    }

    #[test]
    fn every_chain_and_coupling_family_evaluates() {
        let structures =
            ["6-RRRS:G1P1", "6-RURU:G5P2", "6-RUUR:G4P8", "6-RRUU:G8P5", "6-RUS:G6P4:mirror", "6-RUUR:G9P3"];
        let mut rng = SplitMix64::new(17);
        for name in structures {
            let model = Model::compile(name, Task::hrc(), "hrc").unwrap_or_else(|e| panic!("{name}: {e}"));
            let mut ws = Workspace::new(&model);
            for _ in 0..40 {
                let p = uniform_particle(&model, &mut rng);
                let e = evaluate(&model, &p, &mut ws);
                check_invariants(&model, &e);
                let again = evaluate(&model, &p, &mut ws);
                assert_eq!(record_bits(&model, &e), record_bits(&model, &again), "{name}");
            }
        }
    }

    #[test]
    fn valid_particles_of_the_hrc_task() {
        let model = hrc_model();
        let mut ws = Workspace::new(&model);
        let record = model.record();
        for p in VALID {
            let e = evaluate(&model, &p, &mut ws);
            assert_eq!(e.stage, Stage::Valid, "{p:?}: {} {:e}", e.stage, e.fval);
            check_invariants(&model, &e);
            // The aggregate is the mean of f1..f6 (equal weights).
            let mean = e.objectives[..6].iter().sum::<f64>() / 6.0;
            assert!((e.fval - mean).abs() < 1e-9 * mean);
            let phys = |o: Objective| e.physical[record.objectives.iter().position(|x| *x == o).unwrap()];
            // Soft HRC limits are reported, hard ones hold: cond < 500, position error < 500 µm.
            let g = |c: Constraint| e.constraints[record.constraint_index(c).unwrap()];
            assert!(g(Constraint::Condition) < 0.0 && g(Constraint::PositionError) < 0.0);
            assert!(g(Constraint::MaterialStress) < 0.0);
            assert!(phys(Objective::F1) > 0.0 && phys(Objective::F5) > 0.0 && phys(Objective::F4) > 2.0);
            assert!(phys(Objective::F6) > 0.0 && phys(Objective::F6) < 8.0);
            assert!((0.0..=PI).contains(&phys(Objective::F2)));
            // f1 is normalized from its physical value.
            let f1 = phys(Objective::F1);
            assert!((e.objectives[0] - crate::evaluation::normalize(Objective::F1, f1)).abs() < 1e-12);
            assert!(e.link_section.iter().all(|v| v.is_nan()), "default section suffices");
        }
    }

    #[test]
    fn determinism_with_a_reused_workspace() {
        let model = hrc_model();
        let mut rng = SplitMix64::new(99);
        let mut particles: Vec<Vec<f64>> = VALID.iter().map(|p| p.to_vec()).collect();
        for n in 0..24 {
            particles.push(if n % 2 == 0 {
                biased_particle(&mut rng)
            } else {
                uniform_particle(&model, &mut rng)
            });
        }
        let mut ws = Workspace::new(&model);
        let first: Vec<Vec<u64>> =
            particles.iter().map(|p| record_bits(&model, &evaluate(&model, p, &mut ws))).collect();
        // Reverse order with the same workspace, and each particle twice in a row.
        for (k, p) in particles.iter().enumerate().rev() {
            assert_eq!(record_bits(&model, &evaluate(&model, p, &mut ws)), first[k], "particle {k}");
            assert_eq!(record_bits(&model, &evaluate(&model, p, &mut ws)), first[k], "particle {k}");
        }
        // A fresh workspace gives the same records.
        let mut fresh = Workspace::new(&model);
        assert_eq!(record_bits(&model, &evaluate(&model, &particles[1], &mut fresh)), first[1]);
    }

    #[test]
    fn invalid_input() {
        let model = hrc_model();
        let mut ws = Workspace::new(&model);
        let p = VALID[0];
        let mut cases: Vec<Vec<f64>> = vec![p[..12].to_vec(), [p.as_slice(), &[0.0]].concat(), vec![]];
        for (k, bad) in [(0, f64::NAN), (3, f64::INFINITY), (7, 3.2), (9, 0.05), (11, -1.0)] {
            let mut q = p.to_vec();
            q[k] = bad;
            cases.push(q);
        }
        for q in &cases {
            let e = evaluate(&model, q, &mut ws);
            assert_eq!((e.stage, e.fval, e.assembly_mode), (Stage::InvalidInput, 1e14, None), "{q:?}");
            check_invariants(&model, &e);
            let h = model.record().constraint_index(Constraint::Hierarchy).unwrap();
            assert_eq!(e.constraints[h], 12.0);
            assert!(e.physical.iter().all(|v| v.is_nan()));
        }
        // Excursions up to 1e-9 of the range are clamped, not rejected.
        let mut q = p.to_vec();
        q[7] = 3.1 + 1e-10;
        assert_ne!(evaluate(&model, &q, &mut ws).stage, Stage::InvalidInput);
    }

    #[test]
    fn parameter_checks_in_band_order() {
        let model = hrc_model();
        let mut ws = Workspace::new(&model);
        // Platform pair distance 3.4: r_p,eff = 0.29·√(1 + 1.7²) = 0.572 > 0.30 (code 39) and base
        // pair distance 3.4: r_b,eff = 0.9·1.97 > 1.0 (code 38): the platform check comes first.
        let mut p = VALID[0];
        (p[9], p[10], p[11], p[12]) = (0.9, 0.29, 3.4, 3.4);
        let e = evaluate(&model, &p, &mut ws);
        assert_eq!(e.stage, Stage::ParamPlatformSize);
        let r_eff = 0.29 * (1.0 + 1.7f64.powi(2)).sqrt();
        assert!((e.fval - Penalty::param_platform_size(r_eff / 0.3 - 1.0).value()).abs() < 1.0);
        p[12] = 0.2;
        assert_eq!(evaluate(&model, &p, &mut ws).stage, Stage::ParamBaseSize);
        // A limit on the chain length (code 42) outranks both.
        let limited = custom_model(|d| d.limits.max_chain_length = Some(0.5));
        let mut ws2 = Workspace::new(&limited);
        assert_eq!(evaluate(&limited, &p, &mut ws2).stage, Stage::ParamChainLength);
        // Legs far too short for the base height: ref_coupling_unreachable, before any IK.
        let mut short = VALID[0];
        (short[1], short[2]) = (0.05, 0.2);
        let e = evaluate(&model, &short, &mut ws);
        assert_eq!(e.stage, Stage::RefCouplingUnreachable);
        assert!(e.assembly_mode.is_none());
    }

    #[test]
    fn mirror_and_conic_parameter_checks() {
        // Mirrored legs without d-parameters: the mirror has no effect (code 44).
        let mirror = Model::compile("6-RUS:G6P4:mirror", Task::hrc(), "hrc").unwrap();
        let mut ws = Workspace::new(&mirror);
        let mut p = VALID[0];
        (p[5], p[6]) = (0.0, 0.0);
        let e = evaluate(&mirror, &p, &mut ws);
        assert_eq!((e.stage, e.fval), (Stage::ParamMirrorRatio, Penalty::param_mirror_ratio(0.0).value()));
        // Conic base elevation within 5° of 90° (code 36).
        let conic = Model::compile("6-RUUR:G4P8", Task::hrc(), "hrc").unwrap();
        let mut ws = Workspace::new(&conic);
        let mut rng = SplitMix64::new(3);
        let k = conic.layout().index_of("base_elevation").unwrap();
        let mut hits = 0;
        for _ in 0..20 {
            let mut p = uniform_particle(&conic, &mut rng);
            p[k] = 88f64.to_radians();
            let e = evaluate(&conic, &p, &mut ws);
            // Size checks (38, 39) rank above and may decide first.
            if !matches!(e.stage, Stage::ParamBaseSize | Stage::ParamPlatformSize) {
                assert_eq!(e.stage, Stage::ParamConicBaseNearAxis);
                assert!((e.fval - Penalty::param_conic_base_near_axis(p[k]).value()).abs() < 1.0);
                hits += 1;
            }
        }
        assert!(hits > 0);
    }

    #[test]
    fn trajectory_checks_follow_their_limits() {
        let p = VALID[0];
        type Edit = fn(&mut TaskDefinition);
        let cases: [(Edit, Stage); 5] = [
            (|d| d.limits.joint_velocity.passive = 0.05, Stage::TrajJointVelocity),
            (|d| d.limits.joint_acceleration.actuated = 0.5, Stage::TrajJointAcceleration),
            (|d| d.limits.configuration_jump = 1e-12, Stage::TrajConfigurationJump),
            (|d| d.limits.leg_singularity_traj = 1.5, Stage::TrajLegSingularity),
            (|d| d.limits.joint_span.universal = 0.01, Stage::RefJointRange),
        ];
        let n = Task::hrc().trajectory().unwrap().len();
        for (edit, expected) in cases {
            let model = custom_model(edit);
            let mut ws = Workspace::new(&model);
            let e = evaluate(&model, &p, &mut ws);
            assert_eq!(e.stage, expected, "{:e}", e.fval);
            check_invariants(&model, &e);
            if expected == Stage::TrajConfigurationJump {
                // The first step already jumps against the tiny limit: FR = 1 − 1/N_t.
                assert_eq!(e.fval, Penalty::traj_configuration_jump(1, n).value());
            }
            if expected == Stage::TrajLegSingularity {
                assert_eq!(e.fval, Penalty::traj_leg_singularity(0, n).value());
            }
        }
        // Without the self-collision check the record has no self_collision value.
        let model = custom_model(|d| d.options.self_collision = false);
        assert!(model.record().constraint_index(Constraint::SelfCollision).is_none());
        let mut ws = Workspace::new(&model);
        assert_eq!(evaluate(&model, &p, &mut ws).stage, Stage::Valid);
    }

    #[test]
    fn hard_limits_and_design_optimization() {
        // Tighter hard condition limit: the valid particle fails in group 3 or 5 with `condition`.
        let p = VALID[0];
        let base = hrc_model();
        let mut ws = Workspace::new(&base);
        let valid = evaluate(&base, &p, &mut ws);
        let tight = custom_model(|d| d.limits.condition = Some(Limit::hard(5.0)));
        let mut wt = Workspace::new(&tight);
        let e = evaluate(&tight, &p, &mut wt);
        assert!(matches!(e.stage, Stage::Condition | Stage::RefCondition), "{}", e.stage);
        check_invariants(&tight, &e);
        // A material-stress limit below the default section's stress: design optimization on →
        // a thicker section with f_ms at or below the limit; off → material_stress.
        let f_lim = 0.05;
        let design = custom_model(|d| d.limits.material_stress = Limit::hard(f_lim));
        let mut wd = Workspace::new(&design);
        let e = evaluate(&design, &p, &mut wd);
        let record = design.record();
        let g = |e: &Evaluation, c: Constraint| e.constraints[record.constraint_index(c).unwrap()];
        assert_eq!(e.stage, Stage::Valid, "{} {:e}", e.stage, e.fval);
        check_invariants(&design, &e);
        let [d, wall] = e.link_section;
        assert!(d > TubeSection::DEFAULT.outer_diameter && d <= 0.080 + 1e-12, "{d}");
        assert!(wall >= TubeSection::DEFAULT.wall_thickness && wall <= d / 2.0);
        let stress = g(&e, Constraint::MaterialStress);
        assert!(stress <= 0.0 && stress > -0.2, "the lightest feasible section is near the limit: {stress}");
        // Heavier links than the default section: larger effective mass f4.
        assert!(e.physical[3] > valid.physical[3], "f4 {} vs {}", e.physical[3], valid.physical[3]);
        // Without the limit the same particle keeps the default section (NaN extras).
        assert!(valid.link_section.iter().all(|v| v.is_nan()));
        let off = custom_model(|d| {
            d.limits.material_stress = Limit::hard(f_lim);
            d.options.design_optimization = false;
        });
        let mut wo = Workspace::new(&off);
        let e = evaluate(&off, &p, &mut wo);
        assert_eq!(e.stage, Stage::MaterialStress);
        assert!(g(&e, Constraint::MaterialStress) > 0.0);
        assert!(e.constraints[record.constraint_index(Constraint::ActuatorTorque).unwrap()].is_nan());
    }

    #[test]
    fn objective_options_and_reference_objectives() {
        let p = VALID[1];
        let model = hrc_model();
        let mut ws = Workspace::new(&model);
        let sampled = evaluate(&model, &p, &mut ws);
        let f1 = |e: &Evaluation| e.physical[0];
        // Exact f1 is the true minimum over the directions: at most the sampled value.
        let exact = custom_model(|d| d.objectives.f1_mode = crate::task::F1Mode::Exact);
        let mut we = Workspace::new(&exact);
        let e = evaluate(&exact, &p, &mut we);
        assert!(f1(&e) <= f1(&sampled) && f1(&e) > 0.0, "{} vs {}", f1(&e), f1(&sampled));
        // Only the last segments: fewer contact points, a larger (or equal) minimum.
        let last = custom_model(|d| d.objectives.f1_segments = crate::task::F1Segments::Last);
        let mut wl = Workspace::new(&last);
        assert!(f1(&evaluate(&last, &p, &mut wl)) >= f1(&sampled));
        // Every objective enabled: the aggregate is their mean, all physical values are finite.
        let all = custom_model(|d| {
            d.objectives = crate::task::ObjectiveSettings::with_equal_weights(Objective::ALL.to_vec())
        });
        let mut wa = Workspace::new(&all);
        let e = evaluate(&all, &p, &mut wa);
        assert_eq!(e.stage, Stage::Valid);
        assert_eq!(all.record().n_objectives(), 14);
        let mean = e.objectives[..14].iter().sum::<f64>() / 14.0;
        assert!((e.fval - mean).abs() < 1e-9 * mean);
        assert!(e.physical[..14].iter().all(|v| v.is_finite()), "{:?}", e.physical);
        // Shared objectives are unchanged by enabling more.
        assert_eq!(
            record_bits(&model, &sampled)[4..10],
            {
                let mut b = record_bits(&all, &e);
                b.drain(4..10).collect::<Vec<_>>()
            }[..]
        );
        // Mass: 6 legs of two tubes plus platform and payload; power = 6·τ_max·q̇_max.
        let (mass, power) = (e.physical[6], e.physical[13]);
        assert!(mass > 2.0 && mass < 20.0, "{mass}");
        assert!((power - 6.0 * e.physical[4] * e.physical[5]).abs() < 1e-9 * power);
        // Without an interaction space f1..f3 are 0 (physical null, G = −1 where limited).
        let blind = custom_model(|d| d.interaction_space = None);
        let mut wb = Workspace::new(&blind);
        let e = evaluate(&blind, &p, &mut wb);
        assert_eq!(e.stage, Stage::Valid);
        assert_eq!(&e.objectives[..3], &[0.0; 3]);
        assert!(e.physical[..3].iter().all(|v| v.is_nan()));
        let g = |c: Constraint| e.constraints[blind.record().constraint_index(c).unwrap()];
        assert_eq!(
            [g(Constraint::DetectionTorque), g(Constraint::ClampingAngle), g(Constraint::ClampingDistance)],
            [-1.0; 3]
        );
    }

    #[test]
    fn detail_of_the_chosen_mode() {
        let model = hrc_model();
        let mut ws = Workspace::new(&model);
        let (e, detail) = evaluate_detail(&model, &VALID[1], &mut ws);
        assert_eq!(record_bits(&model, &e), record_bits(&model, &evaluate(&model, &VALID[1], &mut ws)));
        let n = model.task().trajectory().unwrap().len();
        assert_eq!(detail.samples.len(), n);
        let f5 = e.physical[4];
        let mut tau_max = 0.0_f64;
        for (k, s) in detail.samples.iter().enumerate() {
            assert!((s.t - k as f64 * 0.01).abs() < 1e-9);
            assert!(s.x.iter().chain(s.q.iter().flatten()).chain(&s.tau).all(|v| v.is_finite()));
            tau_max = s.tau.iter().fold(tau_max, |m, t| m.max(t.abs()));
        }
        // The detail torques are those of f5; E sits 0.9 m below P1's base-frame height.
        assert!((tau_max - f5).abs() <= 1e-12 * f5, "{tau_max} vs {f5}");
        let base_z = VALID[1][7];
        assert!((detail.samples[0].x[2] - (base_z - 0.9)).abs() < 1e-12, "ceiling base: z_0 points down");
        // An early abort has no detail.
        let (e, detail) = evaluate_detail(&model, &[0.5; 13], &mut ws);
        assert!(!e.stage.is_valid() && detail.samples.is_empty());
    }

    #[test]
    fn points_only_task_is_static() {
        let model = custom_model(|d| d.trajectory = None);
        let mut ws = Workspace::new(&model);
        let e = evaluate(&model, &VALID[0], &mut ws);
        check_invariants(&model, &e);
        assert_eq!(e.stage, Stage::Valid, "{} {:e}", e.stage, e.fval);
        // f6 = 0 (at rest); joint velocities and accelerations vanish.
        assert_eq!(e.physical[5], 0.0);
        let g = |c: Constraint| e.constraints[model.record().constraint_index(c).unwrap()];
        assert_eq!((g(Constraint::JointVelocity), g(Constraint::JointAcceleration)), (-1.0, -1.0));
        let (_, detail) = evaluate_detail(&model, &VALID[0], &mut ws);
        assert_eq!(detail.samples.len(), model.task().ik_points().len());
        assert!(detail.samples.iter().all(|s| s.t.is_nan() && s.tau.iter().all(|t| t.is_finite())));
    }

    /// Median evaluation time per stage (µs), printed; run with
    /// `cargo test --release -p prfit-core --lib timing_by_stage -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn timing_by_stage() {
        let model = hrc_model();
        let mut ws = Workspace::new(&model);
        let mut rng = SplitMix64::new(5);
        let mut times: Vec<Vec<f64>> = vec![Vec::new(); 47];
        let mut particles: Vec<Vec<f64>> = Vec::new();
        for n in 0..1200 {
            particles.push(if n % 2 == 0 {
                biased_particle(&mut rng)
            } else {
                uniform_particle(&model, &mut rng)
            });
        }
        particles.extend(VALID.iter().map(|p| p.to_vec()));
        for p in &particles {
            let t = std::time::Instant::now();
            let e = evaluate(&model, p, &mut ws);
            times[e.stage.code() as usize].push(t.elapsed().as_secs_f64() * 1e6);
        }
        for (c, t) in times.iter_mut().enumerate() {
            if t.is_empty() {
                continue;
            }
            t.sort_by(f64::total_cmp);
            println!(
                "{:>28} n = {:>4}  median {:>10.1} µs  max {:>10.1} µs",
                Stage::ALL[c].name(),
                t.len(),
                t[t.len() / 2],
                t[t.len() - 1]
            );
        }
        // Design optimization path: a stress limit below the default section's stress.
        let design = custom_model(|d| d.limits.material_stress = Limit::hard(0.05));
        let mut wd = Workspace::new(&design);
        let t = std::time::Instant::now();
        let e = evaluate(&design, &VALID[0], &mut wd);
        println!("design optimization ({}): {:.1} µs", e.stage, t.elapsed().as_secs_f64() * 1e6);
    }

    #[test]
    #[ignore]
    fn search_valid() {
        let model = hrc_model();
        let mut ws = Workspace::new(&model);
        let mut rng = SplitMix64::new(7);
        let mut counts = [0usize; 47];
        let n: usize = std::env::var("PRFIT_SEARCH_N").ok().and_then(|v| v.parse().ok()).unwrap_or(300);
        for _ in 0..n {
            let p = biased_particle(&mut rng);
            let t = std::time::Instant::now();
            let e = evaluate(&model, &p, &mut ws);
            let us = t.elapsed().as_secs_f64() * 1e6;
            counts[e.stage.code() as usize] += 1;
            if e.stage.code() <= 13 {
                println!("{} fval {:.6e} mode {:?} {us:.0} µs p {:?}", e.stage, e.fval, e.assembly_mode, p);
                println!("   phys {:?}", &e.physical[..6]);
            }
        }
        for (c, n) in counts.iter().enumerate() {
            if *n > 0 {
                println!("{:>30} {n}", super::super::stage::Stage::ALL[c].name());
            }
        }
    }
}
