//! The objectives of a mode (docs/model.md §5.3) from its stored samples: one pass recomputes the
//! kinematics from the stored joint angles and evaluates the geometric objectives (f2, f3,
//! `colldist`), f1 (paper Alg. 1) and the dynamics with the default section; the fill publishes
//! the physical and normalized values and the aggregate of a mode that passed every check.

use nalgebra::{Matrix6, Vector3};

use super::clamping::{ClampingJoints, F2_NO_POINT};
use super::detection::{
    contact_jacobian, contact_matrix_in_world, leg_contact_matrix, platform_contact_matrix,
    segment_contact_points,
};
use super::objectives::normalize;
use super::particle::{ModeValues, Particle};
use super::samples::{DynamicsTotals, SampleKinematics, dynamics_with, sample_geometry};
use super::stage::{NumericErrorGroup, Penalty};
use super::workspace::Workspace;
use crate::collision::{CollisionPoints, DistanceRange, min_dropping_constant};
use crate::dynamics::leg_stress_ratio;
use crate::kinematics::{LegFrames, PkmJacobians};
use crate::math::fold::{max_propagating_nan, min_propagating_nan};
use crate::task::{F1Segments, Objective, Shape};

/// The numeric error of group 5 (penalty 1e7).
pub(super) fn numeric() -> Penalty {
    Penalty::numeric_error(NumericErrorGroup::PostTrajectory)
}

/// Publishes the objectives of a mode that passed the checks 10 … 1 (docs/model.md §5.3): the physical
/// values f1..f6 and the reference objectives from the sample pass `totals` and the final
/// `dynamics`, their normalized values, and returns the aggregate of the enabled ones (band 0).
/// A NaN among the enabled values is a numeric error.
pub(super) fn fill_objectives(
    pt: &Particle<'_>,
    v: &mut ModeValues,
    totals: &SampleTotals,
    dynamics: &DynamicsTotals,
) -> Result<f64, Penalty> {
    let f_lim = pt.task.limits().material_stress.value;
    for f in 0..3 {
        reveal_geometric(v, totals, f)?;
    }
    let qd_max = totals.qd_a_max;
    v.set_phys(Objective::F4, dynamics.effective_mass);
    v.set_phys(Objective::F5, dynamics.tau_max);
    v.set_phys(Objective::F6, qd_max);
    v.set_phys(Objective::Mass, dynamics.moved_mass);
    v.set_phys(Objective::CollDist, totals.colldist);
    v.set_phys(Objective::JointRange, v.traj_span_critical);
    v.set_phys(Objective::Energy, dynamics.energy);
    v.set_phys(Objective::Power, 6.0 * dynamics.tau_max * qd_max);
    let no_colldist = totals.colldist.is_nan();
    for o in Objective::ALL {
        v.normalized[o as usize] = match o {
            Objective::F1 | Objective::F2 | Objective::F3 if v.no_point[o as usize] => 0.0,
            Objective::CollDist if no_colldist => 0.0,
            Objective::JointRange => normalize(o, v.traj_span_ratio),
            Objective::MaterialStress => normalize(o, dynamics.f_ms / f_lim),
            _ => normalize(o, v.phys(o)),
        };
    }
    let settings = pt.task.objectives();
    let (enabled, n) = v.enabled_normalized(&settings.list);
    if enabled[..n].iter().any(|e| e.is_nan()) {
        return Err(numeric());
    }
    let aggregate = settings.aggregate(&enabled[..n]);
    if aggregate.is_nan() {
        return Err(numeric());
    }
    Ok(aggregate)
}

/// Publishes f1 (`f = 0`), f2 (1) or f3 (2) into `v` and returns its physical value; NaN is a
/// numeric error.
pub(super) fn reveal_geometric(v: &mut ModeValues, totals: &SampleTotals, f: usize) -> Result<f64, Penalty> {
    let (objective, value) = match f {
        0 => (Objective::F1, totals.f1),
        1 => (Objective::F2, totals.f2),
        _ => (Objective::F3, totals.f3),
    };
    match value {
        None => {
            v.no_point[f] = true;
            v.set_phys(objective, f64::NAN);
            Ok(f64::NAN)
        }
        Some(x) if x.is_nan() => Err(numeric()),
        Some(x) => {
            v.set_phys(objective, x);
            Ok(x)
        }
    }
}

/// Results of the sample pass with the default section.
pub(super) struct SampleTotals {
    /// f1 (Nm): `None` without a qualifying contact point or interaction space.
    pub f1: Option<f64>,
    /// f2 (rad): `None` without an interaction space.
    pub f2: Option<f64>,
    /// f3 (m): `None` without an interaction space.
    pub f3: Option<f64>,
    /// `colldist` (m), NaN if not enabled or without pairs.
    pub colldist: f64,
    /// `max_k max_i |q̇_a,i|` (rad/s, f6).
    pub qd_a_max: f64,
    /// Dynamics with the default section; `None` on a numeric failure.
    pub dynamics: Option<DynamicsTotals>,
}

/// One pass over the stored samples: geometry objectives, f1 and the dynamics with the default
/// section (docs/model.md §5.3, §3).
pub(super) fn sample_pass(pt: &Particle<'_>, ws: &mut Workspace) -> SampleTotals {
    let robot = &pt.robot;
    let interaction: Option<Shape> = ws.spaces.interaction().copied();
    let inside = |p: &Vector3<f64>| interaction.as_ref().is_some_and(|s| s.contains(p));
    let colldist = pt.task.objectives().list.contains(&Objective::CollDist);
    let n3 = ws.collision.inter_leg_pairs().len();
    let n_pairs = ws.collision.n_pairs();
    ws.f3_ranges[..n3].fill(DistanceRange::EMPTY);
    ws.f3_values[..n3].fill(f64::INFINITY);
    ws.pair_ranges[..n_pairs].fill(DistanceRange::EMPTY);
    let clamping: [ClampingJoints; 6] = std::array::from_fn(|i| ClampingJoints::new(&robot.legs[i]));
    let (mut bb_lo, mut bb_hi) = (Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY));
    let (mut f1, mut f1_points) = (f64::INFINITY, 0usize);
    let (mut f2, mut f2_points) = (f64::INFINITY, 0usize);
    let mut qd_a_max = 0.0_f64;
    let mut dynamics = Some(DynamicsTotals::new(pt.inertia.moved_mass()));
    let (section, yield_strength, ts) = (pt.inertial.section, pt.inertial.yield_strength, pt.ts());
    let mut frames = [LegFrames::default(); 6];
    let mut points = CollisionPoints::default();
    let mut sk = SampleKinematics::new(pt);
    for k in 0..ws.samples.len {
        let motion = sample_geometry(pt, ws, k, &mut frames, &mut points);
        let qd_a = ws.samples.actuator_rates(k);
        qd_a_max = max_propagating_nan(qd_a_max, qd_a.amax());
        for p in &points.pos[..42] {
            bb_lo = bb_lo.inf(p);
            bb_hi = bb_hi.sup(p);
        }
        if interaction.is_some() {
            for (i, c) in clamping.iter().enumerate() {
                let leg: [Vector3<f64>; 7] = std::array::from_fn(|j| points.pos[CollisionPoints::leg(i, j)]);
                if let Some(theta) = c.min_angle(&leg, inside) {
                    f2 = min_propagating_nan(f2, theta);
                    f2_points += 1;
                }
            }
            let n = ws.collision.f3_distances(&points, &mut ws.f3_distances);
            for j in 0..n {
                let d = &ws.f3_distances[j];
                ws.f3_ranges[j].update(d.distance);
                if inside(&d.c1) && inside(&d.c2) {
                    ws.f3_values[j] = min_propagating_nan(ws.f3_values[j], d.distance);
                }
            }
        }
        if colldist {
            let n = ws.collision.pair_distances(&points, &mut ws.pair_distances);
            DistanceRange::update_all(&mut ws.pair_ranges[..n], &ws.pair_distances[..n]);
        }
        let Some(jac) = ws.samples.jac[k].as_ref() else {
            f1 = f64::NAN;
            dynamics = None;
            continue;
        };
        if interaction.is_some() {
            let (value, n) = detection_torque(pt, ws, jac, &frames, &points, inside);
            f1 = min_propagating_nan(f1, value);
            f1_points += n;
        }
        if let Some(d) = dynamics.as_mut() {
            let states = ws.samples.states(k);
            let sample = sk.set(pt, jac, &motion, &states).then(|| dynamics_with(pt, &pt.inertia, &sk));
            match sample.flatten() {
                Some(s) => {
                    d.add(&s.tau_a, &qd_a, &s.m_x, ts);
                    for i in 0..6 {
                        let r = leg_stress_ratio(&robot.legs[i], &s.cuts[i], &section, yield_strength);
                        d.f_ms = max_propagating_nan(d.f_ms, r);
                    }
                }
                None => dynamics = None,
            }
        }
    }
    let f3 = interaction.map(|_| {
        let pairs = ws.f3_ranges[..n3].iter().copied().zip(ws.f3_values[..n3].iter().copied());
        min_dropping_constant(pairs).unwrap_or_else(|| (bb_hi - bb_lo).norm())
    });
    let colldist = if colldist {
        let pairs = ws.pair_ranges[..n_pairs].iter().map(|r| (*r, r.min));
        min_dropping_constant(pairs).unwrap_or(f64::NAN)
    } else {
        f64::NAN
    };
    SampleTotals {
        f1: (interaction.is_some() && (f1_points > 0 || f1.is_nan())).then_some(f1),
        f2: interaction.map(|_| if f2_points > 0 || f2.is_nan() { f2 } else { F2_NO_POINT }),
        f3,
        colldist,
        qd_a_max,
        dynamics,
    }
}

/// f1 of one sample (docs/model.md §5.3, paper Alg. 1): `min` over the qualifying contact points of
/// `min_u max_j |τ_j|`, and their number. Leg segment points at 1/6, 1/2, 5/6 of every segment
/// (`f1_segments = "all"`) or of the last one, the platform point E; only points inside the
/// interaction space (frame 0) count. Force directions are world directions: `B` is rotated by
/// `R_W_0` (`R_W_0 R_0_Ai` for leg coordinates).
fn detection_torque(
    pt: &Particle<'_>,
    ws: &Workspace,
    jac: &PkmJacobians,
    frames: &[LegFrames; 6],
    points: &CollisionPoints,
    inside: impl Fn(&Vector3<f64>) -> bool,
) -> (f64, usize) {
    let Some(j_x_qa) = jac.j_x_qa.as_ref() else { return (f64::NAN, 1) };
    let kernel = &ws.kernel;
    let (mut value, mut n) = (f64::INFINITY, 0usize);
    if inside(&points.pos[CollisionPoints::EE]) {
        let b = contact_matrix_in_world(&platform_contact_matrix(j_x_qa), &pt.rot_w_0);
        value = min_propagating_nan(value, kernel.platform(&b));
        n += 1;
    }
    let last_only = pt.task.objectives().f1_segments == F1Segments::Last;
    for i in 0..6 {
        let dh = &pt.robot.legs[i];
        let base = &pt.robot.base_frames[i];
        let last = dh.segment_bodies().last();
        let mut j_qi_qa: Option<Matrix6<f64>> = None;
        for body in dh.segment_bodies().filter(|&b| !last_only || Some(b) == last) {
            let f = &frames[i];
            let segment = pt.rot_w_a[i] * (f.pos[body + 1] - f.pos[body]);
            for c in segment_contact_points(f, body) {
                if !inside(&base.transform_point(&c)) {
                    continue;
                }
                let j = *j_qi_qa.get_or_insert_with(|| jac.j_qx[i] * j_x_qa);
                let b = leg_contact_matrix(&j, &contact_jacobian(f, body, &c));
                value = min_propagating_nan(
                    value,
                    kernel.segment(&contact_matrix_in_world(&b, &pt.rot_w_a[i]), &segment),
                );
                n += 1;
            }
        }
    }
    (value, n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluation::stage::Stage;
    use crate::evaluation::testing::{VALID, chosen_mode, hrc_model, mode_after_trajectory};

    fn totals(f1: Option<f64>, f2: Option<f64>, f3: Option<f64>) -> SampleTotals {
        SampleTotals { f1, f2, f3, colldist: f64::NAN, qd_a_max: 0.0, dynamics: None }
    }

    #[test]
    fn reveal_publishes_a_value_no_point_or_a_numeric_error() {
        let t = totals(None, Some(f64::NAN), Some(0.05));
        let mut v = ModeValues::new();
        assert!(reveal_geometric(&mut v, &t, 0).unwrap().is_nan());
        assert!(v.no_point[0] && v.phys(Objective::F1).is_nan());
        let e = reveal_geometric(&mut v, &t, 1).unwrap_err();
        assert_eq!((e.stage(), e.value()), (Stage::NumericError, 1e7));
        assert!(!v.no_point[1]);
        assert_eq!(reveal_geometric(&mut v, &t, 2), Ok(0.05));
        assert_eq!((v.no_point[2], v.phys(Objective::F3)), (false, 0.05));
    }

    /// The sample pass of a valid mode reaches every objective; the fill publishes them and the
    /// aggregate is the mean of the six enabled normalized values (equal HRC weights).
    #[test]
    fn sample_pass_and_fill_of_a_valid_mode() {
        let model = hrc_model();
        let index = chosen_mode(&model, &VALID[0]);
        let mut m = mode_after_trajectory(&model, &VALID[0], index).expect("mode passes groups 3-4");
        let totals = sample_pass(&m.pt, &mut m.ws);
        let dynamics = totals.dynamics.expect("default-section dynamics");
        assert!(dynamics.is_finite() && dynamics.tau_max > 0.0 && dynamics.effective_mass > 0.0);
        for f in [totals.f1, totals.f2, totals.f3] {
            assert!(f.is_some_and(|x| x.is_finite() && x > 0.0), "{f:?}");
        }
        assert!(totals.qd_a_max > 0.0 && totals.colldist.is_nan(), "colldist is not enabled");
        let v = &mut m.values;
        let aggregate = fill_objectives(&m.pt, v, &totals, &dynamics).unwrap();
        let normalized: Vec<f64> = Objective::PAPER.iter().map(|&o| v.normalized[o as usize]).collect();
        let mean = normalized.iter().sum::<f64>() / 6.0;
        assert!((aggregate - mean).abs() <= 1e-12 * mean, "{aggregate} vs {mean}");
        assert_eq!(v.phys(Objective::F5), dynamics.tau_max);
        assert_eq!(v.phys(Objective::F6), totals.qd_a_max);
        assert_eq!(v.phys(Objective::Power), 6.0 * dynamics.tau_max * totals.qd_a_max);
        assert_eq!(v.normalized[Objective::CollDist as usize], 0.0, "no colldist pairs: 0");
    }
}
