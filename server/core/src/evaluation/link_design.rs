//! The link-strength design optimization of docs/model.md §7 over the stored samples of a mode: the
//! affine section decomposition of the dynamics (§7.3), the stress ratio and enlarged-capsule
//! collision measure of a candidate section for [`DesignSearch`] (§7.2), and the dynamics totals
//! of the chosen section.

use nalgebra::{Matrix3, Matrix6};

use super::design::{
    DesignOutcome, DesignSearch, SectionAffine, UNIT_MASS_PER_LENGTH, UNIT_RADIAL_PER_LENGTH,
};
use super::particle::Particle;
use super::samples::{DynamicsTotals, SampleDynamics, dynamics_with, sample_motion};
use super::workspace::Workspace;
use crate::collision::{CollisionMeasure, CollisionPoints};
use crate::dynamics::{
    RobotInertia, TubeCoefficients, TubeSection, Wrench, leg_stress_ratio, pkm_leg_kinematics,
};
use crate::kinematics::assembly::AssemblyMode;
use crate::kinematics::platform_motion;
use crate::math::Pose;
use crate::math::fold::max_propagating_nan;

/// The link-strength design search of docs/model.md §7 for the stored samples of `mode`: fills the
/// affine section decomposition (§7.3) of the cut wrenches, actuator torques and the translational
/// block of `M_x` per sample, then runs [`DesignSearch`] with the stress ratio `f_ms/f_lim` and the
/// enlarged-capsule collision measure over the IK points and the samples. `None` on a numeric
/// failure of the samples' kinematics.
pub(super) fn design_search(
    pt: &Particle<'_>,
    ws: &mut Workspace,
    mode: &AssemblyMode,
) -> Option<DesignOutcome> {
    let robot = &pt.robot;
    let parts = [TubeCoefficients::ZERO, UNIT_MASS_PER_LENGTH, UNIT_RADIAL_PER_LENGTH]
        .map(|c| RobotInertia::with_tube(robot, &pt.inertial, &c));
    for k in 0..ws.samples.len {
        let ee = sample_motion(pt, ws, k);
        let jac = ws.samples.jac[k].as_ref()?;
        let platform = platform_motion(robot, &ee)?;
        let j_p = jac.platform_blocks(robot, &platform.x);
        let kin = pkm_leg_kinematics(robot, &ws.samples.states(k));
        let mut out: [Option<SampleDynamics>; 3] = [None, None, None];
        for (o, inertia) in out.iter_mut().zip(&parts) {
            *o = dynamics_with(pt, inertia, jac, &platform, &j_p, &kin);
        }
        let [Some(d0), Some(dl), Some(dk)] = out else { return Some(DesignOutcome::Error) };
        for i in 0..6 {
            for c in 0..6 {
                ws.design.cuts[k][i][c] = affine(d0.cuts[i][c], dl.cuts[i][c], dk.cuts[i][c]);
            }
        }
        ws.design.tau[k] = affine(d0.tau_a, dl.tau_a, dk.tau_a);
        let block = |m: &Matrix6<f64>| -> Matrix3<f64> { m.fixed_view::<3, 3>(0, 0).into_owned() };
        ws.design.mass[k] = affine(block(&d0.m_x), block(&dl.m_x), block(&dk.m_x));
    }
    let limits = pt.task.limits();
    let f_lim = limits.material_stress.value;
    let (density, yield_strength) = (pt.inertial.density, pt.inertial.yield_strength);
    let n = ws.samples.len;
    let design = &ws.design;
    let stress_ratio = |section: &TubeSection| {
        let tube = section.coefficients(density);
        let mut f_ms = 0.0_f64;
        for k in 0..n {
            for i in 0..6 {
                let cuts: [Wrench; 6] = std::array::from_fn(|c| design.cuts[k][i][c].at(&tube));
                f_ms = max_propagating_nan(
                    f_ms,
                    leg_stress_ratio(&robot.legs[i], &cuts, section, yield_strength),
                );
            }
        }
        f_ms / f_lim
    };
    let self_collision = pt.task.options().self_collision;
    let (assembly, samples, model) = (&ws.assembly, &ws.samples, &mut ws.design_collision);
    let (ik_poses, trajectory, ik_x) = (&ws.ik_poses, &ws.trajectory, &ws.ik_x);
    let points_only = pt.task.is_points_only();
    let collision_measure = |section: &TubeSection| {
        if !self_collision {
            return 0.0;
        }
        model.rebuild(robot, &pt.collision_config.enlarged(section.outer_diameter));
        let mut measure = CollisionMeasure::new();
        let mut points = CollisionPoints::default();
        for (k, pose) in ik_poses.iter().enumerate() {
            for (i, t) in mode.tracks().into_iter().enumerate() {
                match assembly.track(t).and_then(|tr| tr.frames(k)) {
                    Some(f) => points.set_leg(robot, i, f),
                    None => return f64::NAN,
                }
            }
            points.set_platform(robot, &robot.platform_pose(pose));
            measure.add(&model.self_collision(&points));
        }
        for k in 0..samples.len {
            let x = if points_only { ik_x[k] } else { trajectory[k].x };
            points.set(robot, &samples.frames[k], &robot.platform_pose(&Pose::from_xyz_euler(&x)));
            measure.add(&model.self_collision(&points));
        }
        if measure.finite { measure.value(model.n_pairs()) } else { f64::NAN }
    };
    Some(DesignSearch::new(pt.inertial.section).run(stress_ratio, collision_measure))
}

/// The affine decomposition from evaluations at `λ = κ = 0`, unit `λ` and unit `κ`.
#[inline]
fn affine<T: Copy + std::ops::Sub<Output = T>>(x0: T, xl: T, xk: T) -> SectionAffine<T> {
    SectionAffine { fixed: x0, per_mass: xl - x0, per_radial: xk - x0 }
}

/// Dynamics totals for the chosen section from the stored affine decomposition (docs/model.md §7.3);
/// `f_ms` is the search's exact value.
pub(super) fn section_dynamics(
    pt: &Particle<'_>,
    ws: &Workspace,
    section: &TubeSection,
    f_ms: f64,
) -> DynamicsTotals {
    let tube = section.coefficients(pt.inertial.density);
    let moved = RobotInertia::with_tube(&pt.robot, &pt.inertial, &tube).moved_mass();
    let mut totals = DynamicsTotals::new(moved);
    let ts = pt.ts();
    for k in 0..ws.samples.len {
        let qd_a = ws.samples.actuator_rates(k);
        let mut m_x = Matrix6::zeros();
        m_x.fixed_view_mut::<3, 3>(0, 0).copy_from(&ws.design.mass[k].at(&tube));
        totals.add(&ws.design.tau[k].at(&tube), &qd_a, &m_x, ts);
    }
    totals.f_ms = f_ms;
    totals
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluation::objective_values::sample_pass;
    use crate::evaluation::testing::{VALID, chosen_mode, hrc_model, mode_after_trajectory};

    /// The affine decomposition (docs/model.md §7.3) evaluated at the default section reproduces the
    /// direct dynamics of the sample pass, and the search finds a feasible section for a valid
    /// particle.
    #[test]
    fn affine_decomposition_matches_the_direct_dynamics() {
        let model = hrc_model();
        let index = chosen_mode(&model, &VALID[1]);
        let mut m = mode_after_trajectory(&model, &VALID[1], index).expect("mode passes groups 3-4");
        let direct = sample_pass(&m.pt, &mut m.ws).dynamics.expect("default-section dynamics");
        let outcome = design_search(&m.pt, &mut m.ws, &m.mode).expect("finite kinematics");
        assert!(matches!(outcome, DesignOutcome::Feasible { .. }), "{outcome:?}");
        let section = m.pt.inertial.section;
        let composed = section_dynamics(&m.pt, &m.ws, &section, direct.f_ms);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
        assert!(close(composed.tau_max, direct.tau_max), "{} vs {}", composed.tau_max, direct.tau_max);
        assert!(close(composed.effective_mass, direct.effective_mass));
        assert!(close(composed.energy, direct.energy), "{} vs {}", composed.energy, direct.energy);
        assert!(close(composed.moved_mass, direct.moved_mass));
        // A heavier section moves more mass.
        let thick = TubeSection { wall_thickness: 2.0 * section.wall_thickness, ..section };
        assert!(section_dynamics(&m.pt, &m.ws, &thick, 0.0).moved_mass > direct.moved_mass);
    }
}
