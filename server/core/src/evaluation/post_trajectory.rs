//! Group 5 of the pipeline (docs/model.md §5.1): the post-trajectory checks in descending band order —
//! condition (10), position error (9), clamping distance (8), clamping angle (7), detection
//! torque (6) (the HRC limits only if hard), dynamics with the link-strength design optimization
//! (§7: codes 5, 4, 2) or the material stress (3), actuator torque (1, if hard) — and then the
//! objectives f1..f6 plus the enabled reference objectives (§5.3).
//!
//! The values come from one pass over the stored samples (`objective_values`); the design search
//! (§7.2) works on a per-sample affine section decomposition (§7.3, `link_design`). Values are
//! reported only for the checks reached in order.

use super::design::DesignOutcome;
use super::group_clock::{GroupClock, StageGroup};
use super::link_design::{design_search, section_dynamics};
use super::objective_values::{fill_objectives, numeric, reveal_geometric, sample_pass};
use super::particle::{ModeValues, Particle};
use super::stage::Penalty;
use super::workspace::Workspace;
use crate::kinematics::assembly::AssemblyMode;
use crate::math::fold::max_ignoring_nan;
use crate::task::Objective;

/// Group 5 for a mode whose trajectory passed group 4: the checks 10 … 1 and, for a valid mode,
/// its normalized objectives; returns the aggregate (band 0 value). `clock` sees the design search.
pub(super) fn post_trajectory(
    pt: &Particle<'_>,
    ws: &mut Workspace,
    mode: &AssemblyMode,
    v: &mut ModeValues,
    clock: &mut impl GroupClock,
) -> Result<f64, Penalty> {
    let limits = pt.task.limits();
    v.cond_max = max_ignoring_nan(v.cond_max, v.sample_cond_max);
    v.position_error_max = max_ignoring_nan(v.position_error_max, v.sample_position_error_max);
    v.set_phys(Objective::Condition, v.sample_cond_max);
    v.set_phys(Objective::PositionError, v.sample_position_error_max);
    // 10, 9.
    if let Some(l) = limits.condition.filter(|l| l.hard)
        && !(v.sample_cond_max <= l.value)
    {
        return Err(Penalty::condition(v.sample_cond_max));
    }
    if let Some(l) = limits.position_error.filter(|l| l.hard)
        && !(v.sample_position_error_max <= l.value)
    {
        return Err(Penalty::position_error(v.sample_position_error_max));
    }
    let totals = sample_pass(pt, ws);
    // 8, 7, 6 (hard HRC limits only).
    let lower = [
        (2, limits.clamping_distance, Penalty::clamping_distance as fn(f64) -> Penalty),
        (1, limits.clamping_angle, Penalty::clamping_angle),
        (0, limits.detection_torque, Penalty::detection_torque),
    ];
    for (f, limit, penalty) in lower {
        if let Some(l) = limit.filter(|l| l.hard) {
            let value = reveal_geometric(v, &totals, f)?;
            if !v.no_point[f] && value < l.value {
                return Err(penalty(value));
            }
        }
    }
    // 5, 4, 3, 2: dynamics with the design optimization or the material stress.
    let mut dynamics = totals.dynamics.ok_or_else(numeric)?;
    let f_lim = limits.material_stress.value;
    v.material_stress = dynamics.f_ms;
    if !(dynamics.f_ms <= f_lim) {
        if !pt.task.options().design_optimization {
            return Err(Penalty::material_stress(dynamics.f_ms, f_lim));
        }
        clock.begin(StageGroup::DesignSearch);
        let outcome = design_search(pt, ws, mode);
        clock.begin(StageGroup::Post);
        match outcome.ok_or_else(numeric)? {
            DesignOutcome::Feasible { section, stress_ratio, .. } => {
                dynamics = section_dynamics(pt, ws, &section, stress_ratio * f_lim);
                v.material_stress = dynamics.f_ms;
                v.section = Some(section);
            }
            DesignOutcome::YieldStrength { r_min } => {
                v.material_stress = r_min * f_lim;
                return Err(Penalty::design_yield_strength(r_min));
            }
            DesignOutcome::SelfCollision { c } => return Err(Penalty::design_self_collision(c)),
            DesignOutcome::Error => return Err(Penalty::design_error()),
        }
    }
    if !dynamics.is_finite() {
        return Err(numeric());
    }
    v.set_phys(Objective::MaterialStress, dynamics.f_ms);
    v.moved_mass = dynamics.moved_mass;
    // 1.
    if let Some(l) = limits.actuator_torque.filter(|l| l.hard) {
        v.set_phys(Objective::F5, dynamics.tau_max);
        if dynamics.tau_max > l.value {
            return Err(Penalty::actuator_torque(dynamics.tau_max));
        }
    }
    fill_objectives(pt, v, &totals, &dynamics)
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::*;
    use crate::evaluation::group_clock::NoClock;
    use crate::evaluation::stage::Stage;
    use crate::evaluation::testing::{VALID, chosen_mode, custom_model, hrc_model, mode_after_trajectory};
    use crate::task::{Limit, Limits};

    /// Group 5 of the chosen mode of `VALID[0]` on `model`.
    fn post(model: &crate::evaluation::Model) -> (Result<f64, Penalty>, ModeValues) {
        let index = chosen_mode(&hrc_model(), &VALID[0]);
        let mut m = mode_after_trajectory(model, &VALID[0], index).expect("the mode passes groups 3-4");
        (post_trajectory(&m.pt, &mut m.ws, &m.mode, &mut m.values, &mut NoClock), m.values)
    }

    /// The HRC hard limits of condition (500) and position error (500 µm): a sample maximum just
    /// past one ends the mode with its stage, at the limit the mode goes on.
    #[test]
    fn hard_hrc_limits_reject_just_past_the_limit() {
        let model = hrc_model();
        let index = chosen_mode(&model, &VALID[0]);
        let limits = *model.task().limits();
        let (cond, pe) = (limits.condition.unwrap(), limits.position_error.unwrap());
        assert!(cond.hard && pe.hard);
        type SetValue = fn(&mut ModeValues, f64);
        let cases: [(Stage, f64, SetValue); 2] = [
            (Stage::Condition, cond.value, |v, x| v.sample_cond_max = x),
            (Stage::PositionError, pe.value, |v, x| v.sample_position_error_max = x),
        ];
        for (stage, limit, set) in cases {
            let mut m = mode_after_trajectory(&model, &VALID[0], index).expect("the mode passes groups 3-4");
            set(&mut m.values, limit * (1.0 + 1e-12));
            let e = post_trajectory(&m.pt, &mut m.ws, &m.mode, &mut m.values, &mut NoClock).unwrap_err();
            assert_eq!(e.stage(), stage);
            set(&mut m.values, limit);
            let at = post_trajectory(&m.pt, &mut m.ws, &m.mode, &mut m.values, &mut NoClock);
            assert!(at.is_ok(), "{stage} at its limit: {at:?}");
        }
    }

    /// The checks of the sample-pass values (clamping distance, detection torque when hard,
    /// actuator torque): a limit just past the mode's value ends it with the check's
    /// stage, a limit at the value passes.
    #[test]
    fn hard_checks_reject_just_past_the_limit() {
        let (base, v) = post(&hrc_model());
        assert!(base.is_ok(), "{base:?}");
        // No clamping point of the valid particles qualifies: f2 = π, which no limit exceeds.
        assert_eq!(v.phys(Objective::F2), PI);
        type SetLimit = fn(&mut Limits, Option<Limit>);
        // (stage, value, upper limit?, set the limit).
        let cases: [(Stage, f64, bool, SetLimit); 3] = [
            (Stage::ClampingDistance, v.phys(Objective::F3), false, |l, x| l.clamping_distance = x),
            (Stage::DetectionTorque, v.phys(Objective::F1), false, |l, x| l.detection_torque = x),
            (Stage::ActuatorTorque, v.phys(Objective::F5), true, |l, x| l.actuator_torque = x),
        ];
        for (stage, value, upper, set) in cases {
            assert!(value.is_finite() && value > 0.0, "{stage}: {value}");
            let past = if upper { value * (1.0 - 1e-9) } else { value * (1.0 + 1e-9) };
            let (result, _) = post(&custom_model(|d| set(&mut d.limits, Some(Limit::hard(past)))));
            assert_eq!(result.expect_err("rejected").stage(), stage);
            let (at_limit, _) = post(&custom_model(|d| set(&mut d.limits, Some(Limit::hard(value)))));
            assert!(at_limit.is_ok(), "{stage} at its limit: {at_limit:?}");
        }
    }

    /// A stress limit below the default section's stress: with the design optimization the
    /// chosen section meets it, without it the mode ends with `material_stress` and its value.
    #[test]
    fn material_stress_with_and_without_design() {
        let (_, v) = post(&hrc_model());
        let f_ms = v.phys(Objective::MaterialStress);
        let limit = 0.05;
        assert!(f_ms > limit, "{f_ms}");
        let (result, v) = post(&custom_model(|d| d.limits.material_stress = Limit::hard(limit)));
        assert!(result.is_ok(), "{result:?}");
        assert!(v.section.is_some() && v.material_stress <= limit, "{:?} {}", v.section, v.material_stress);
        let (result, v) = post(&custom_model(|d| {
            d.limits.material_stress = Limit::hard(limit);
            d.options.design_optimization = false;
        }));
        assert_eq!(result.unwrap_err(), Penalty::material_stress(f_ms, limit));
        assert_eq!((v.material_stress, v.section), (f_ms, None));
    }
}
