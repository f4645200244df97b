//! The immutable task (docs/model.md §4): built once from a [`TaskDefinition`] (the built-in HRC
//! task, a task file or code), checked, and shared read-only by every evaluation.
//!
//! Building derives the trajectory (§4.1), the IK point list (§2.3: reference points, then
//! the distinct trajectory key poses in order of first appearance) and the parameter
//! settings with `L_ref` and `x_T,mean` from the bounding box of all task positions (§1.7).

use nalgebra::Vector3;

use super::limits::{ConstraintInfo, Limits};
use super::objectives::ObjectiveSettings;
use super::options::TaskOptions;
use super::spaces::{InstallationShape, Shape, SpaceError, Spaces};
use super::trajectory::{Trajectory, TrajectoryError, TrajectoryLimits};
use crate::dynamics::{InertialModel, Payload};
use crate::kinematics::motion::MIN_COS_PHI2;
use crate::memory::bytes_of;
use crate::robot::Mounting;
use crate::robot::params::{BaseCoordinate, EeSetting, ParameterSettings, RadiusLimits};

/// Largest number of IK points of a task: reference points plus distinct trajectory key poses
/// (docs/model.md §2.3, §4.5). Every particle solves the IK and the per-point reference checks at every
/// point, and each evaluation thread keeps about 56 kB of workspace per point
/// (`evaluation::Workspace::bytes_for`), so this bounds one particle's reference stage
/// (about 1.4 GB per thread at the limit); it admits the largest task-file cylinder
/// (2 × 10 001 points) together with the key poses of a trajectory. The memory budget of the
/// caller ([`crate::memory::MemoryBudget`]) may refuse a task below this limit.
pub const MAX_IK_POINTS: usize = 25_000;

/// Key poses and their visiting order (docs/model.md §4.1), world frame, m and rad.
#[derive(Clone, Debug, PartialEq)]
pub struct TrajectoryDefinition {
    /// Motion limits and sampling.
    pub limits: TrajectoryLimits,
    /// Named key poses `[x, y, z, φ1, φ2, φ3]` (m; XYZ Euler rad); names are unique.
    pub poses: Vec<(String, [f64; 6])>,
    /// Pose names in visiting order; every pose is used.
    pub sequence: Vec<String>,
}

/// Everything a task consists of, before checking (docs/model.md §4). World frame, SI units, rad.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskDefinition {
    /// Floor or ceiling mounting of the base.
    pub mounting: Mounting,
    /// Gravity in the world (m/s²).
    pub gravity: Vector3<f64>,
    /// Payload sphere at the end effector.
    pub payload: Payload,
    /// Magnitude `|f|` of the HRC contact force of f1 (N).
    pub hrc_force: f64,
    /// Reference points `[x, y, z, φ1, φ2, φ3]` (m; rad), IK at rest.
    pub reference_points: Vec<[f64; 6]>,
    /// Trajectory, `None` = points-only task.
    pub trajectory: Option<TrajectoryDefinition>,
    /// Installation shapes (empty = none).
    pub installation_space: Vec<InstallationShape>,
    /// Interaction space.
    pub interaction_space: Option<Shape>,
    /// Obstacles.
    pub obstacles: Vec<Shape>,
    /// Parameter choices; `reference_length`, `task_center` and `mounting` are derived by
    /// [`Task::new`] and need not be set.
    pub parameters: ParameterSettings,
    /// Limits.
    pub limits: Limits,
    /// Objectives.
    pub objectives: ObjectiveSettings,
    /// Options.
    pub options: TaskOptions,
}

/// Why a task definition is inconsistent: the task-file key path and the reason.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct TaskError {
    /// Task-file key path (`trajectory.sequence[3]`, `limits.condition.max`).
    pub key: String,
    /// What is wrong.
    pub reason: String,
}

impl TaskError {
    fn new(key: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { key: key.into(), reason: reason.into() }
    }
}

/// Reference points of a vertical cylinder (docs/model.md §4.5 `cylinder`): per end circle (bottom
/// at `bottom_center`, top `height` above it) the centre if `centers`, then `n_circle`
/// points at θ = 0°, 360°/n, … on the circle of `radius`; all φ = 0.
pub fn cylinder_points(
    bottom_center: Vector3<f64>,
    radius: f64,
    height: f64,
    n_circle: usize,
    centers: bool,
) -> Vec<[f64; 6]> {
    let mut out = Vec::with_capacity(2 * (n_circle + usize::from(centers)));
    for z in [bottom_center[2], bottom_center[2] + height] {
        if centers {
            out.push([bottom_center[0], bottom_center[1], z, 0.0, 0.0, 0.0]);
        }
        for i in 0..n_circle {
            let (s, c) = (360.0 * i as f64 / n_circle as f64).to_radians().sin_cos();
            out.push([bottom_center[0] + radius * c, bottom_center[1] + radius * s, z, 0.0, 0.0, 0.0]);
        }
    }
    out
}

/// A pose in task-file units `[x, y, z (m), φ1, φ2, φ3 (deg)]` → `[m; rad]`.
pub fn pose_from_deg(x: &[f64; 6]) -> [f64; 6] {
    [x[0], x[1], x[2], x[3].to_radians(), x[4].to_radians(), x[5].to_radians()]
}

/// The task (docs/model.md §4), immutable after [`Task::new`].
#[derive(Clone, Debug, PartialEq)]
pub struct Task {
    mounting: Mounting,
    gravity: Vector3<f64>,
    payload: Payload,
    hrc_force: f64,
    reference_points: Vec<[f64; 6]>,
    trajectory: Option<Trajectory>,
    key_pose_names: Vec<String>,
    ik_points: Vec<[f64; 6]>,
    spaces: Spaces,
    limits: Limits,
    objectives: ObjectiveSettings,
    options: TaskOptions,
    parameters: ParameterSettings,
    task_box: [Vector3<f64>; 2],
}

/// A pose with finite values and `|cos φ2| ≥ 1e-3` (docs/model.md §1.1).
fn check_pose(key: impl Fn() -> String, x: &[f64; 6]) -> Result<(), TaskError> {
    if !x.iter().all(|v| v.is_finite()) {
        return Err(TaskError::new(key(), format!("pose {x:?} must be finite")));
    }
    if x[4].cos().abs() < MIN_COS_PHI2 {
        return Err(TaskError::new(
            key(),
            format!(
                "the second Euler angle {:.4}° is within 0.06° of ±90° (|cos| < 1e-3)",
                x[4].to_degrees()
            ),
        ));
    }
    Ok(())
}

impl Task {
    /// Checks a definition and derives trajectory, IK point list and parameter settings.
    pub fn new(def: TaskDefinition) -> Result<Self, TaskError> {
        let TaskDefinition {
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
        } = def;

        if !gravity.iter().all(|g| g.is_finite()) {
            return Err(TaskError::new("task.gravity", "must be finite"));
        }
        if !(payload.mass.is_finite() && payload.mass >= 0.0) {
            return Err(TaskError::new(
                "task.payload.mass",
                format!("must be finite and ≥ 0, got {}", payload.mass),
            ));
        }
        if !(payload.sphere_radius.is_finite() && payload.sphere_radius >= 0.0) {
            return Err(TaskError::new(
                "task.payload.sphere_radius",
                format!("must be finite and ≥ 0, got {}", payload.sphere_radius),
            ));
        }
        if !(hrc_force.is_finite() && hrc_force > 0.0) {
            return Err(TaskError::new("task.hrc_force", format!("must be finite and > 0, got {hrc_force}")));
        }
        check_point_count("reference_points", "reference points", reference_points.len())?;
        for (i, x) in reference_points.iter().enumerate() {
            check_pose(|| format!("reference_points[{i}]"), x)?;
        }

        let (trajectory, key_pose_names) = match trajectory {
            Some(t) => {
                let (traj, names) = build_trajectory(&t)?;
                (Some(traj), names)
            }
            None => (None, Vec::new()),
        };

        let mut ik_points = reference_points.clone();
        if let Some(t) = &trajectory {
            ik_points.extend_from_slice(t.key_poses());
        }
        check_point_count(
            "reference_points",
            "IK points (reference points and distinct key poses)",
            ik_points.len(),
        )?;
        if ik_points.is_empty() {
            return Err(TaskError::new(
                "reference_points",
                "the task has no IK points: give reference points or a trajectory",
            ));
        }

        let spaces = Spaces::new(installation_space, interaction_space, obstacles).map_err(|e| match e {
            SpaceError::SphereNotAllowed { installation_index: Some(i) } => {
                TaskError::new(format!("installation_space[{i}].shape"), e.to_string())
            }
            SpaceError::SphereNotAllowed { installation_index: None } => {
                TaskError::new("interaction_space.shape", e.to_string())
            }
            SpaceError::NoBodies { index } => {
                TaskError::new(format!("installation_space[{index}].bodies"), "must not be empty")
            }
            SpaceError::BodyNotCovered { .. } => TaskError::new("installation_space", e.to_string()),
        })?;
        limits.validate().map_err(|e| TaskError::new(format!("limits.{}", e.key), e.reason))?;
        objectives.validate().map_err(|(k, r)| TaskError::new(format!("objectives.{k}"), r))?;
        options.validate().map_err(|(k, r)| TaskError::new(format!("options.{k}"), r))?;

        let mut min = Vector3::repeat(f64::INFINITY);
        let mut max = Vector3::repeat(f64::NEG_INFINITY);
        for x in &ik_points {
            let p = Vector3::new(x[0], x[1], x[2]);
            min = min.inf(&p);
            max = max.sup(&p);
        }
        check_parameters(&parameters)?;
        let parameters = ParameterSettings { mounting, ..parameters }.with_task_box(min, max);

        Ok(Self {
            mounting,
            gravity,
            payload,
            hrc_force,
            reference_points,
            trajectory,
            key_pose_names,
            ik_points,
            spaces,
            limits,
            objectives,
            options,
            parameters,
            task_box: [min, max],
        })
    }

    /// Floor or ceiling mounting.
    pub fn mounting(&self) -> Mounting {
        self.mounting
    }

    /// Gravity in the world (m/s²).
    pub fn gravity(&self) -> &Vector3<f64> {
        &self.gravity
    }

    /// Payload sphere at the end effector.
    pub fn payload(&self) -> Payload {
        self.payload
    }

    /// `|f|` of the f1 contact force (N).
    pub fn hrc_force(&self) -> f64 {
        self.hrc_force
    }

    /// Heap bytes the task holds (trajectory, points, shapes, names): the model part of
    /// [`crate::memory::MemoryNeed`].
    pub fn heap_bytes(&self) -> u64 {
        let names: usize = self.key_pose_names.iter().map(String::capacity).sum();
        self.trajectory.as_ref().map_or(0, Trajectory::heap_bytes)
            + bytes_of::<[f64; 6]>(self.reference_points.capacity() + self.ik_points.capacity())
            + self.spaces.heap_bytes()
            + bytes_of::<String>(self.key_pose_names.capacity())
            + names as u64
    }

    /// Reference points (world, m; rad).
    pub fn reference_points(&self) -> &[[f64; 6]] {
        &self.reference_points
    }

    /// The sampled trajectory (key poses, sequence, samples), `None` for a points-only task.
    pub fn trajectory(&self) -> Option<&Trajectory> {
        self.trajectory.as_ref()
    }

    /// Whether the task has no trajectory (docs/model.md §2.4 last paragraph).
    pub fn is_points_only(&self) -> bool {
        self.trajectory.is_none()
    }

    /// Names of the distinct trajectory key poses, aligned with `Trajectory::key_poses`
    /// (the first name of each pose in the sequence).
    pub fn key_pose_names(&self) -> &[String] {
        &self.key_pose_names
    }

    /// The IK point list (docs/model.md §2.3): reference points, then the distinct trajectory key
    /// poses in order of first appearance (world, m; rad).
    pub fn ik_points(&self) -> &[[f64; 6]] {
        &self.ik_points
    }

    /// Label of IK point `k` (0-based): `R1`, `R2`, … for reference points, else the key
    /// pose name.
    pub fn ik_point_label(&self, k: usize) -> String {
        let n = self.reference_points.len();
        if k < n {
            format!("R{}", k + 1)
        } else {
            self.key_pose_names.get(k - n).cloned().unwrap_or_else(|| format!("#{}", k + 1))
        }
    }

    /// Installation space, interaction space and obstacles (world).
    pub fn spaces(&self) -> &Spaces {
        &self.spaces
    }

    /// Limits.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Enabled objectives, weights and f1 options.
    pub fn objectives(&self) -> &ObjectiveSettings {
        &self.objectives
    }

    /// Options.
    pub fn options(&self) -> &TaskOptions {
        &self.options
    }

    /// Parameter settings with `L_ref` and `x_T,mean` of this task (docs/model.md §1.7).
    pub fn parameters(&self) -> &ParameterSettings {
        &self.parameters
    }

    /// Bounding box `[min, max]` of all task positions (m, world): IK points, which bound
    /// every trajectory sample (the path is linear between key poses).
    pub fn task_box(&self) -> &[Vector3<f64>; 2] {
        &self.task_box
    }

    /// The default inertial model (docs/model.md §3.4) with this task's payload and yield strength.
    pub fn inertial_model(&self) -> InertialModel {
        InertialModel {
            payload: self.payload,
            yield_strength: self.limits.yield_strength,
            ..Default::default()
        }
    }

    /// The constraint values this task reports (docs/model.md §5.4, `prfit layout`).
    pub fn constraints(&self) -> Vec<ConstraintInfo> {
        self.limits.constraints(
            self.options.self_collision,
            self.spaces.has_installation_space(),
            !self.spaces.obstacles().is_empty(),
        )
    }
}

/// Resolves the sequence, checks the poses and samples the trajectory.
fn build_trajectory(t: &TrajectoryDefinition) -> Result<(Trajectory, Vec<String>), TaskError> {
    // Before the pair-wise name checks below, which are quadratic in the pose count.
    check_point_count("trajectory.poses", "key poses", t.poses.len())?;
    for (i, (name, x)) in t.poses.iter().enumerate() {
        if name.is_empty() {
            return Err(TaskError::new("trajectory.poses", "pose names must not be empty"));
        }
        if t.poses[..i].iter().any(|(n, _)| n == name) {
            return Err(TaskError::new(format!("trajectory.poses.{name}"), "defined twice"));
        }
        check_pose(|| format!("trajectory.poses.{name}"), x)?;
    }
    if t.sequence.is_empty() {
        return Err(TaskError::new("trajectory.sequence", "the sequence is empty"));
    }
    let defined = || t.poses.iter().map(|(n, _)| format!("`{n}`")).collect::<Vec<_>>().join(", ");
    let mut xs = Vec::with_capacity(t.sequence.len());
    for (i, name) in t.sequence.iter().enumerate() {
        let Some((_, x)) = t.poses.iter().find(|(n, _)| n == name) else {
            return Err(TaskError::new(
                format!("trajectory.sequence[{i}]"),
                format!("unknown pose `{name}` (defined: {})", defined()),
            ));
        };
        xs.push(*x);
    }
    if let Some((name, _)) = t.poses.iter().find(|(n, _)| !t.sequence.contains(n)) {
        return Err(TaskError::new(format!("trajectory.poses.{name}"), "defined but not used in `sequence`"));
    }
    let traj = Trajectory::new(&xs, &t.limits).map_err(|e| {
        let key = match e {
            TrajectoryError::InvalidLimit { name, .. } => format!("trajectory.{name}"),
            _ => "trajectory.sequence".to_string(),
        };
        TaskError::new(key, e.to_string())
    })?;
    if let Some(s) = traj.samples().iter().find(|s| s.x[4].cos().abs() < MIN_COS_PHI2) {
        return Err(TaskError::new(
            "trajectory.sequence",
            format!("the path passes the second Euler angle ±90° (|cos| < 1e-3) at t = {:.3} s", s.t),
        ));
    }
    // Names of the distinct key poses: the first sequence name of each.
    let names = traj
        .key_poses()
        .iter()
        .map(|k| t.sequence[xs.iter().position(|x| x == k).unwrap_or(0)].clone())
        .collect();
    Ok((traj, names))
}

/// `n` of `what` within [`MAX_IK_POINTS`].
fn check_point_count(key: &str, what: &str, n: usize) -> Result<(), TaskError> {
    if n > MAX_IK_POINTS {
        return Err(TaskError::new(
            key,
            format!("{n} {what}, limit {MAX_IK_POINTS} (every particle solves the IK at every point)"),
        ));
    }
    Ok(())
}

/// Interval and finiteness checks of the parameter choices (docs/model.md §1.7).
fn check_parameters(p: &ParameterSettings) -> Result<(), TaskError> {
    let interval = |key: &str, [lo, hi]: [f64; 2], positive: bool| {
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(TaskError::new(
                key,
                format!("limits [{lo}, {hi}] must be finite with lower < upper"),
            ));
        }
        if positive && lo <= 0.0 {
            return Err(TaskError::new(key, format!("lower limit {lo} must be > 0")));
        }
        Ok(())
    };
    if let Some(s) = p.scale_limits {
        interval("parameters.scale", s, true)?;
    }
    for (k, c) in p.base_position.iter().enumerate() {
        if let BaseCoordinate::Optimized(Some([lo, hi])) = *c {
            interval("parameters.base_position", [lo, hi], false).map_err(|e| TaskError {
                reason: format!("coordinate {}: {}", ["x", "y", "z"][k], e.reason),
                ..e
            })?;
        }
    }
    if let RadiusLimits::Absolute(l) = p.base_radius {
        interval("parameters.base_radius", l, true)?;
    }
    if let RadiusLimits::Absolute(l) = p.platform_radius {
        interval("parameters.platform_radius", l, true)?;
    }
    for (key, ee) in [("parameters.ee_position", p.ee_position), ("parameters.ee_rotation", p.ee_rotation)] {
        if let EeSetting::Fixed(v) = ee
            && !v.iter().all(|x| x.is_finite())
        {
            return Err(TaskError::new(key, "must be finite"));
        }
    }
    Ok(())
}
