//! Output mapping (docs/model.md §5.7): the reported [`Evaluation`] of a particle that ended before any
//! assembly mode existed, and of a mode from its [`ModeRecord`], with the raw constraint values
//! G (§5.4) of the quantities the mode reached.

use super::constraints::{
    ConstraintValues, hierarchy, installation_space, lower_limit, obstacle, self_collision, upper_limit,
};
use super::model::Model;
use super::particle::{ModeRecord, ModeValues};
use super::result::Evaluation;
use super::stage::Penalty;
use crate::task::{Constraint, Objective, Task};

/// An evaluation that ended before any assembly mode existed (groups 1–3): every objective equals
/// the penalty, only the hierarchy value is reported.
pub(super) fn particle_evaluation(model: &Model, penalty: Penalty) -> Evaluation {
    let record = model.record();
    let mut e = Evaluation::penalty(penalty.stage(), penalty.value(), record);
    if let Some(k) = record.constraint_index(Constraint::Hierarchy) {
        e.constraints[k] = hierarchy(&penalty);
    }
    e
}

/// The reported evaluation of a mode with the elbow signs of its legs (docs/model.md §2.3, §5.7).
pub(super) fn mode_evaluation(model: &Model, rec: &ModeRecord, elbow_signs: [i8; 6]) -> Evaluation {
    let record = model.record();
    let penalty = rec.penalty;
    let v = &rec.values;
    let mut e = Evaluation::penalty(penalty.stage(), penalty.value(), record);
    e.assembly_mode = Some(rec.index);
    e.elbow_signs = Some(elbow_signs);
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

/// Raw constraint values G of a mode (docs/model.md §5.4); NaN where not reached.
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
