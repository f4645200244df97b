//! The link-strength design optimization of docs/model.md §7 over the stored samples of a mode: the
//! affine section decomposition of the dynamics (§7.3), the stress ratio and enlarged-capsule
//! collision measure of a candidate section for [`DesignSearch`] (§7.2), and the dynamics totals
//! of the chosen section.

use nalgebra::{Matrix3, Matrix6};

use super::design::{
    DesignOutcome, DesignSearch, MAX_STRESS_RATIO, SectionAffine, StressPrecision, UNIT_MASS_PER_LENGTH,
    UNIT_RADIAL_PER_LENGTH,
};
use super::particle::Particle;
use super::samples::{DynamicsTotals, SampleDynamics, SampleKinematics, dynamics_with, sample_motion};
use super::workspace::{DesignStore, Workspace};
use crate::collision::{CollisionMeasure, CollisionPoints};
use crate::dynamics::{RobotInertia, TubeCoefficients, TubeSection, Wrench, leg_stress_ratio};
use crate::kinematics::assembly::AssemblyMode;
use crate::math::Pose;
use crate::math::fold::max_propagating_nan;
use crate::robot::LegDh;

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
    let mut sk = SampleKinematics::new(pt);
    for k in 0..ws.samples.len {
        let ee = sample_motion(pt, ws, k);
        let jac = ws.samples.jac[k].as_ref()?;
        if !sk.set(pt, jac, &ee, &ws.samples.states(k)) {
            return None;
        }
        let mut out: [Option<SampleDynamics>; 3] = [None, None, None];
        for (o, inertia) in out.iter_mut().zip(&parts) {
            *o = dynamics_with(pt, inertia, &sk);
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
    let n = ws.samples.len;
    let mut stress = StressScan::new(pt, &mut ws.design, n);
    let stress_ratio = |section: &TubeSection, precision| stress.ratio(section, precision);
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

/// Largest magnitude of a stored affine cut component, and of `λ`, `κ`, for which the fast
/// scan applies: no sum of three products can overflow to `±∞`, so no stress is NaN.
const CUT_BOUND: f64 = 1e100;

/// Bounds of the cut norms of one leg at one sample over its rated cuts `c`:
/// `force[0] = max_c ‖f₀‖`, `force[1] = max_c ‖f_λ‖`, `force[2] = max_c ‖f_κ‖` and the same for the
/// moments, so that `σ_c ≤ (force₀ + λ·force₁ + κ·force₂)/A + (moment₀ + …)/W` for every rated
/// cut and section (triangle inequality, docs/model.md §3.5, §7.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct LegCutBound {
    /// Bounds of the force parts (N).
    pub force: [f64; 3],
    /// Bounds of the moment parts (N·m).
    pub moment: [f64; 3],
}

impl LegCutBound {
    /// No cut.
    pub(super) const ZERO: Self = Self { force: [0.0; 3], moment: [0.0; 3] };

    /// The bound over the rated cuts of `cuts`.
    fn of(cuts: &[SectionAffine<Wrench>; 6], rated: &[bool; 6]) -> Self {
        let mut b = Self::ZERO;
        for (c, _) in cuts.iter().zip(rated).filter(|(_, r)| **r) {
            for (k, w) in [c.fixed, c.per_mass, c.per_radial].iter().enumerate() {
                b.force[k] = b.force[k].max(w.force.norm());
                b.moment[k] = b.moment[k].max(w.moment.norm());
            }
        }
        b
    }

    /// Upper bound of `σ` (Pa) of the rated cuts for the line densities `(λ, κ)` = `tube` and the
    /// inverse area and section modulus.
    #[inline]
    fn sigma(&self, tube: &TubeCoefficients, inv_a: f64, inv_w: f64) -> f64 {
        let (l, k) = (tube.mass_per_length.abs(), tube.radial_per_length.abs());
        let f = self.force[0] + l * self.force[1] + k * self.force[2];
        let n = self.moment[0] + l * self.moment[1] + k * self.moment[2];
        f * inv_a + n * inv_w
    }
}

/// Relative margin of a [`LegCutBound::sigma`] over the rounding of the exact stresses: a leg is
/// skipped only if its bound times `1 + BOUND_MARGIN` cannot raise the maximum.
const BOUND_MARGIN: f64 = 1e-9;

/// The stress ratio `f_ms/f_lim` of candidate sections over the stored affine cuts (docs/model.md
/// §3.5, §7.3), bit-identical to [`leg_stress_ratio`] over the composed cuts.
///
/// Without a possible NaN it rates only the cuts of segment ends, skips the legs whose
/// [`LegCutBound`] cannot raise the maximum so far (the maximum after every sample is unchanged),
/// starts an exact query at the sample of the last maximum and, for a
/// [`StressPrecision::Feasibility`] query, stops at the first sample that exceeds the limit,
/// starting at the sample that did so last.
struct StressScan<'a> {
    pt: &'a Particle<'a>,
    design: &'a DesignStore,
    n: usize,
    /// Per leg, the cuts that [`leg_stress_ratio`] rates.
    rated: [[bool; 6]; 6],
    /// Every stored component is at most [`CUT_BOUND`] in magnitude.
    bounded: bool,
    /// The sample that exceeded the limit in the last feasibility query.
    first: usize,
    /// The sample of the maximum in the last exact query.
    argmax: usize,
}

impl<'a> StressScan<'a> {
    /// Over the first `n` samples of `design`, whose cut bounds it fills.
    fn new(pt: &'a Particle<'a>, design: &'a mut DesignStore, n: usize) -> Self {
        let bounded_wrench = |w: &Wrench| w.force.iter().chain(w.moment.iter()).all(|x| x.abs() <= CUT_BOUND);
        let bounded = design.cuts[..n]
            .iter()
            .flatten()
            .flatten()
            .all(|a| [a.fixed, a.per_mass, a.per_radial].iter().all(bounded_wrench));
        let rated: [[bool; 6]; 6] = std::array::from_fn(|i| rated_cuts(&pt.robot.legs[i]));
        for (bounds, cuts) in design.bounds[..n].iter_mut().zip(&design.cuts[..n]) {
            *bounds = std::array::from_fn(|i| LegCutBound::of(&cuts[i], &rated[i]));
        }
        Self { pt, design, n, rated, bounded, first: 0, argmax: 0 }
    }

    /// `f_ms/f_lim` of `section`; above [`MAX_STRESS_RATIO`] a lower bound for a feasibility
    /// query.
    fn ratio(&mut self, section: &TubeSection, precision: StressPrecision) -> f64 {
        let (density, yield_strength) = (self.pt.inertial.density, self.pt.inertial.yield_strength);
        let f_lim = self.pt.task.limits().material_stress.value;
        let tube = section.coefficients(density);
        let (inv_a, inv_w) = (1.0 / section.area(), 1.0 / section.section_modulus());
        let nan_free = self.bounded
            && [tube.mass_per_length, tube.radial_per_length].iter().all(|x| x.abs() <= CUT_BOUND)
            && [inv_a, inv_w, yield_strength, f_lim].iter().all(|x| x.is_finite() && *x > 0.0);
        if !nan_free {
            return self.composed_ratio(section) / f_lim;
        }
        // No stress is NaN: the maximum over the rated cuts is `leg_max_stress`'s, and it does
        // not depend on the order of the samples nor on legs that cannot raise it.
        let sigma = |c: &SectionAffine<Wrench>| {
            let w = c.at(&tube);
            w.force.norm() * inv_a + w.moment.norm() * inv_w
        };
        let early = precision == StressPrecision::Feasibility;
        let start = if early { self.first } else { self.argmax };
        let mut f_ms = 0.0_f64;
        for step in 0..self.n {
            let k = (start + step) % self.n;
            let legs = self.design.cuts[k].iter().zip(&self.rated).zip(&self.design.bounds[k]);
            for ((cuts, rated), bound) in legs {
                if bound.sigma(&tube, inv_a, inv_w) * (1.0 + BOUND_MARGIN) / yield_strength <= f_ms {
                    continue;
                }
                let sigma_max = (0..6).filter(|&c| rated[c]).fold(0.0_f64, |m, c| m.max(sigma(&cuts[c])));
                let r = sigma_max / yield_strength;
                if r > f_ms {
                    f_ms = r;
                    if !early {
                        self.argmax = k;
                    }
                }
            }
            if early && f_ms / f_lim > MAX_STRESS_RATIO {
                self.first = k;
                break;
            }
        }
        f_ms / f_lim
    }

    /// `f_ms` of `section` by [`leg_stress_ratio`] over the composed cuts (NaN as it gives it).
    fn composed_ratio(&self, section: &TubeSection) -> f64 {
        let tube = section.coefficients(self.pt.inertial.density);
        let mut f_ms = 0.0_f64;
        for k in 0..self.n {
            for (i, dh) in self.pt.robot.legs.iter().enumerate() {
                let cuts: [Wrench; 6] = std::array::from_fn(|c| self.design.cuts[k][i][c].at(&tube));
                f_ms = max_propagating_nan(
                    f_ms,
                    leg_stress_ratio(dh, &cuts, section, self.pt.inertial.yield_strength),
                );
            }
        }
        f_ms
    }
}

/// The cuts `(f_k, n_k)` the stress of a leg rates: both ends of every segment body k, i.e.
/// `cuts[k − 1]` and `cuts[k]` (docs/model.md §3.5, [`crate::dynamics::leg_max_stress`]).
fn rated_cuts(dh: &LegDh) -> [bool; 6] {
    let mut rated = [false; 6];
    for k in dh.segment_bodies() {
        rated[k - 1] = true;
        rated[k] = true;
    }
    rated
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
    use crate::dynamics::leg_max_stress;
    use crate::evaluation::objective_values::sample_pass;
    use crate::evaluation::testing::{VALID, chosen_mode, custom_model, hrc_model, mode_after_trajectory};
    use crate::task::Limit;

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
    /// The stress scan equals `leg_stress_ratio` over the composed cuts bit for bit; a
    /// feasibility query above the limit gives a value above it, below the exact one.
    #[test]
    fn stress_scan_is_exact() {
        let model = custom_model(|d| d.limits.material_stress = Limit::hard(0.05));
        let index = chosen_mode(&hrc_model(), &VALID[1]);
        let mut m = mode_after_trajectory(&model, &VALID[1], index).expect("mode passes groups 3-4");
        design_search(&m.pt, &mut m.ws, &m.mode).expect("finite kinematics");
        let f_lim = m.pt.task.limits().material_stress.value;
        let mut scan = StressScan::new(&m.pt, &mut m.ws.design, m.ws.samples.len);
        assert!(scan.bounded);
        let (mut feasible, mut infeasible) = (0, 0);
        for (d, e) in [(0.0266667, 0.0016667), (0.03, 0.002), (0.05, 0.01), (0.079, 0.0395), (0.027, 0.0001)]
        {
            let s = TubeSection { outer_diameter: d, wall_thickness: e };
            let exact = scan.composed_ratio(&s) / f_lim;
            // Every leg's cut bound holds at every sample.
            let tube = s.coefficients(m.pt.inertial.density);
            let (inv_a, inv_w) = (1.0 / s.area(), 1.0 / s.section_modulus());
            for k in 0..scan.n {
                for (i, dh) in m.pt.robot.legs.iter().enumerate() {
                    let cuts: [Wrench; 6] = std::array::from_fn(|c| scan.design.cuts[k][i][c].at(&tube));
                    let sigma = leg_max_stress(dh, &cuts, &s);
                    assert!(scan.design.bounds[k][i].sigma(&tube, inv_a, inv_w) >= sigma, "{s:?} {k} {i}");
                }
            }
            assert_eq!(scan.ratio(&s, StressPrecision::Exact), exact, "{s:?}");
            let bound = scan.ratio(&s, StressPrecision::Feasibility);
            if exact <= MAX_STRESS_RATIO {
                assert_eq!(bound, exact, "{s:?}");
                feasible += 1;
            } else {
                assert!(bound > MAX_STRESS_RATIO && bound <= exact, "{s:?}: {bound} vs {exact}");
                infeasible += 1;
            }
            assert_eq!(scan.ratio(&s, StressPrecision::Exact), exact, "{s:?} after a feasibility query");
        }
        assert!(feasible > 0 && infeasible > 0, "{feasible} feasible, {infeasible} infeasible");
    }
}
