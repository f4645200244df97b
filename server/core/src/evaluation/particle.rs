//! The per-particle types of the fitness pipeline (docs/model.md §5.1): the [`Particle`] context that
//! does not change between its assembly modes, the raw [`ModeValues`] of one mode as far as its
//! evaluation got, and the [`ModeRecord`] outcome of a mode. Types only: the stage groups fill
//! them, the pipeline composes them.

use nalgebra::Matrix3;

use super::selection::{MAX_OBJECTIVES, ModeSummary};
use super::stage::Penalty;
use crate::collision::CollisionConfig;
use crate::dynamics::{InertialModel, RobotInertia, TubeSection};
use crate::kinematics::TrajIkLimits;
use crate::robot::{JointKind, Robot};
use crate::task::{Objective, Task, WorldToBase};

/// Everything a particle needs that does not change between its modes.
pub(super) struct Particle<'a> {
    /// The task.
    pub task: &'a Task,
    /// The robot of the particle, with the task's gravity.
    pub robot: Robot,
    /// World → base frame change (docs/model.md §4.1).
    pub world_to_base: WorldToBase,
    /// `R_W_0`.
    pub rot_w_0: Matrix3<f64>,
    /// `R_W_0 R_0_Ai` per leg: forces given in the world frame act on leg-base coordinates (f1).
    pub rot_w_a: [Matrix3<f64>; 6],
    /// Particle seed of every random stream (docs/model.md §2.2).
    pub seed: u64,
    /// Leg reach `L_leg` (m).
    pub leg_reach: f64,
    /// Inertial model of the task (default section).
    pub inertial: InertialModel,
    /// Inertial parameters with the default section.
    pub inertia: RobotInertia,
    /// Encoder resolution of the task relative to the 7″ of
    /// [`crate::kinematics::ACTUATOR_RESOLUTION`].
    pub encoder_scale: f64,
    /// Joint kinds j = 1..6 of the leg chain.
    pub kinds: [JointKind; 6],
    /// Trajectory IK limits (docs/model.md §2.4, §4.3).
    pub traj_limits: TrajIkLimits,
    /// Collision bodies (docs/model.md §6.1).
    pub collision_config: CollisionConfig,
}

impl Particle<'_> {
    /// Number of evaluated samples of a mode: trajectory samples, or the IK points of a
    /// points-only task (docs/model.md §2.4 last paragraph).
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
    /// normalized 0, G = −1 (docs/model.md §5.3).
    pub no_point: [bool; 3],
    /// Link section chosen by the design optimization (docs/model.md §7), if it ran and succeeded.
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

    /// The normalized values of the objectives in `list` (the task's enabled list), in its order,
    /// and how many of the leading entries are filled (`min(list.len(), MAX_OBJECTIVES)`).
    pub(super) fn enabled_normalized(&self, list: &[Objective]) -> ([f64; MAX_OBJECTIVES], usize) {
        let mut enabled = [0.0; MAX_OBJECTIVES];
        for (e, o) in enabled.iter_mut().zip(list) {
            *e = self.normalized[*o as usize];
        }
        (enabled, list.len().min(MAX_OBJECTIVES))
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
    /// What the mode selection needs (docs/model.md §5.5): the normalized values in the order of the
    /// enabled objective list.
    pub(super) fn summary(&self, task: &Task) -> ModeSummary {
        if !self.penalty.stage().is_valid() {
            return ModeSummary::invalid(self.penalty.value());
        }
        let (enabled, n) = self.values.enabled_normalized(&task.objectives().list);
        ModeSummary::valid(&enabled[..n], self.values.sample_cond_max, self.values.moved_mass)
    }
}
