//! Group 5 of the pipeline (SPEC.md §5.1): post-trajectory checks in descending band order —
//! condition (10), position error (9), clamping distance (8), clamping angle (7), detection
//! torque (6) (the HRC limits only if hard), dynamics with the link-strength design optimization
//! (§7: codes 5, 4, 2) or the material stress (3), actuator torque (1, if hard) — and the
//! objectives f1..f6 plus the enabled reference objectives (§5.3).
//!
//! One pass over the stored samples recomputes the kinematics from the stored joint angles and
//! evaluates the geometric objectives (f2, f3, `colldist`), f1 and the dynamics with the default
//! section. The design search (§7.2) works on a per-sample affine section decomposition (§7.3):
//! a second pass evaluates the dynamics for the three inertial parts, after which every candidate
//! section is a 3-term combination. Values are reported only for the checks reached in order.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

use super::clamping::{ClampingJoints, F2_NO_POINT};
use super::design::{
    DesignOutcome, DesignSearch, SectionAffine, UNIT_MASS_PER_LENGTH, UNIT_RADIAL_PER_LENGTH,
};
use super::detection::{
    contact_jacobian, contact_matrix_in_world, leg_contact_matrix, platform_contact_matrix,
    segment_contact_points,
};
use super::objectives::normalize;
use super::pipeline::{ModeValues, Particle, max_reached};
use super::reference::nan_max;
use super::selection::MAX_OBJECTIVES;
use super::stage::{NumericErrorGroup, Penalty};
use super::trajectory::{sample_geometry, sample_motion};
use super::workspace::Workspace;
use crate::collision::{CollisionMeasure, CollisionPoints, DistanceRange, min_dropping_constant};
use crate::dynamics::{
    LegState, RobotInertia, TubeCoefficients, TubeSection, Wrench, coupling_wrench, effective_mass,
    leg_cut_wrenches, leg_stress_ratio, pkm_inverse_dynamics, pkm_mass_matrix,
};
use crate::kinematics::assembly::AssemblyMode;
use crate::kinematics::{FrameMotion, LegFrames, PkmJacobians, leg_fk, platform_motion};
use crate::task::{F1Segments, Objective, Shape};

/// The numeric error of this group (penalty 1e7).
fn numeric() -> Penalty {
    Penalty::numeric_error(NumericErrorGroup::PostTrajectory)
}

/// Group 5 for a mode whose trajectory passed group 4: the checks 10 … 1 and, for a valid mode,
/// its normalized objectives; returns the aggregate (band 0 value).
pub(super) fn post_trajectory(
    pt: &Particle<'_>,
    ws: &mut Workspace,
    mode: &AssemblyMode,
    v: &mut ModeValues,
) -> Result<f64, Penalty> {
    let limits = pt.task.limits();
    v.cond_max = max_reached(v.cond_max, v.sample_cond_max);
    v.position_error_max = max_reached(v.position_error_max, v.sample_position_error_max);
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
        match design_search(pt, ws, mode)? {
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
    // Objectives.
    for f in 0..3 {
        reveal_geometric(v, &totals, f)?;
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
    let mut enabled = [0.0; MAX_OBJECTIVES];
    for (e, o) in enabled.iter_mut().zip(&settings.list) {
        *e = v.normalized[*o as usize];
        if e.is_nan() {
            return Err(numeric());
        }
    }
    let aggregate = settings.aggregate(&enabled[..settings.list.len().min(MAX_OBJECTIVES)]);
    if aggregate.is_nan() {
        return Err(numeric());
    }
    Ok(aggregate)
}

/// Publishes f1 (`f = 0`), f2 (1) or f3 (2) into `v` and returns its physical value; NaN is a
/// numeric error.
fn reveal_geometric(v: &mut ModeValues, totals: &SampleTotals, f: usize) -> Result<f64, Penalty> {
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

/// Dynamics results of a mode over its samples for one link section.
#[derive(Clone, Copy, Debug)]
struct DynamicsTotals {
    /// `max_k max_j |τ_a,j|` (Nm, f5).
    tau_max: f64,
    /// `max_k` effective mass (kg, f4).
    effective_mass: f64,
    /// `f_ms` (dimensionless).
    f_ms: f64,
    /// `Σ_k max(0, τ_aᵀq̇_a)·Ts` (J).
    energy: f64,
    /// Moved mass (kg).
    moved_mass: f64,
}

impl DynamicsTotals {
    fn new(moved_mass: f64) -> Self {
        Self { tau_max: 0.0, effective_mass: 0.0, f_ms: 0.0, energy: 0.0, moved_mass }
    }

    fn is_finite(&self) -> bool {
        [self.tau_max, self.effective_mass, self.f_ms, self.energy, self.moved_mass]
            .iter()
            .all(|x| x.is_finite())
    }

    /// Adds one sample with actuator torques `tau`, actuator rates `qd_a` and Cartesian mass
    /// matrix `m_x`.
    fn add(&mut self, tau: &Vector6<f64>, qd_a: &Vector6<f64>, m_x: &Matrix6<f64>, ts: f64) {
        self.tau_max = nan_max(self.tau_max, tau.iter().fold(0.0, |m: f64, t| nan_max(m, t.abs())));
        self.effective_mass = nan_max(self.effective_mass, effective_mass(m_x));
        self.energy += tau.dot(qd_a).max(0.0) * ts;
    }
}

/// Results of the sample pass with the default section.
struct SampleTotals {
    /// f1 (Nm): `None` without a qualifying contact point or interaction space.
    f1: Option<f64>,
    /// f2 (rad): `None` without an interaction space.
    f2: Option<f64>,
    /// f3 (m): `None` without an interaction space.
    f3: Option<f64>,
    /// `colldist` (m), NaN if not enabled or without pairs.
    colldist: f64,
    /// `max_k max_i |q̇_a,i|` (rad/s, f6).
    qd_a_max: f64,
    /// Dynamics with the default section; `None` on a numeric failure.
    dynamics: Option<DynamicsTotals>,
}

/// One pass over the stored samples: geometry objectives, f1 and the dynamics with the default
/// section (SPEC.md §5.3, §3).
fn sample_pass(pt: &Particle<'_>, ws: &mut Workspace) -> SampleTotals {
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
    for k in 0..ws.samples.len {
        let motion = sample_geometry(pt, ws, k, &mut frames, &mut points);
        let (q, qd, qdd) = (ws.samples.q[k], ws.samples.qd[k], ws.samples.qdd[k]);
        let qd_a = Vector6::from_fn(|i, _| qd[i][0]);
        qd_a_max = nan_max(qd_a_max, qd_a.amax());
        for p in &points.pos[..42] {
            bb_lo = bb_lo.inf(p);
            bb_hi = bb_hi.sup(p);
        }
        if interaction.is_some() {
            for (i, c) in clamping.iter().enumerate() {
                let leg: [Vector3<f64>; 7] = std::array::from_fn(|j| points.pos[CollisionPoints::leg(i, j)]);
                if let Some(theta) = c.min_angle(&leg, inside) {
                    f2 = nan_min(f2, theta);
                    f2_points += 1;
                }
            }
            let n = ws.collision.f3_distances(&points, &mut ws.f3_distances);
            for j in 0..n {
                let d = &ws.f3_distances[j];
                ws.f3_ranges[j].update(d.distance);
                if inside(&d.c1) && inside(&d.c2) {
                    ws.f3_values[j] = nan_min(ws.f3_values[j], d.distance);
                }
            }
        }
        if colldist {
            let n = ws.collision.pair_distances(&points, &mut ws.pair_distances);
            DistanceRange::update_all(&mut ws.pair_ranges[..n], &ws.pair_distances[..n]);
        }
        let Ok(jac) = PkmJacobians::new(robot, &motion.x, &frames) else {
            f1 = f64::NAN;
            dynamics = None;
            continue;
        };
        if interaction.is_some() {
            let (value, n) = detection_torque(pt, ws, &jac, &frames, &points, inside);
            f1 = nan_min(f1, value);
            f1_points += n;
        }
        if let Some(d) = dynamics.as_mut() {
            let states = leg_states(&q, &qd, &qdd);
            match sample_dynamics(pt, &pt.inertia, &jac, &motion, &states) {
                Some(s) => {
                    d.add(&s.tau_a, &qd_a, &s.m_x, ts);
                    for i in 0..6 {
                        let r = leg_stress_ratio(&robot.legs[i], &s.cuts[i], &section, yield_strength);
                        d.f_ms = nan_max(d.f_ms, r);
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

/// `min` that propagates NaN.
#[inline]
fn nan_min(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() { f64::NAN } else { a.min(b) }
}

/// f1 of one sample (SPEC.md §5.3, paper Alg. 1): `min` over the qualifying contact points of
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
        value = nan_min(value, kernel.platform(&b));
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
                value =
                    nan_min(value, kernel.segment(&contact_matrix_in_world(&b, &pt.rot_w_a[i]), &segment));
                n += 1;
            }
        }
    }
    (value, n)
}

/// Leg states from stored joint arrays.
#[inline]
fn leg_states(q: &[[f64; 6]; 6], qd: &[[f64; 6]; 6], qdd: &[[f64; 6]; 6]) -> [LegState; 6] {
    std::array::from_fn(|i| LegState { q: q[i], qd: qd[i], qdd: qdd[i] })
}

/// Dynamics of one sample (SPEC.md §3.1–§3.5).
pub(super) struct SampleDynamics {
    /// Actuator torques `τ_a` (Nm).
    pub tau_a: Vector6<f64>,
    /// Cartesian mass matrix `M_x` (SPEC.md §3.1).
    pub m_x: Matrix6<f64>,
    /// Cut wrenches per leg (`[k − 1]` at `O_k`, frame k, SPEC.md §3.5).
    pub cuts: [[Wrench; 6]; 6],
}

/// Inverse dynamics, `M_x` and cut wrenches of one sample with the inertial parameters `inertia`,
/// from the Jacobians of the end-effector pose of `ee` and the leg states; `None` on a singular
/// or non-finite result.
pub(super) fn sample_dynamics(
    pt: &Particle<'_>,
    inertia: &RobotInertia,
    jac: &PkmJacobians,
    ee: &FrameMotion,
    states: &[LegState; 6],
) -> Option<SampleDynamics> {
    let robot = &pt.robot;
    let platform = platform_motion(robot, ee)?;
    let j_p = jac.platform_blocks(robot, &platform.x);
    let q: [[f64; 6]; 6] = std::array::from_fn(|i| states[i].q);
    dynamics_with(pt, inertia, jac, &platform, &j_p, states, &q)
}

/// [`sample_dynamics`] with the platform motion and `J_P` given.
fn dynamics_with(
    pt: &Particle<'_>,
    inertia: &RobotInertia,
    jac: &PkmJacobians,
    platform: &FrameMotion,
    j_p: &[Matrix6<f64>; 6],
    states: &[LegState; 6],
    q: &[[f64; 6]; 6],
) -> Option<SampleDynamics> {
    let robot = &pt.robot;
    let d = pkm_inverse_dynamics(robot, inertia, j_p, states, platform).ok()?;
    let m_x = pkm_mass_matrix(robot, inertia, j_p, q, &platform.x).ok()?;
    let mut cuts = [[Wrench::ZERO; 6]; 6];
    for i in 0..6 {
        let w = coupling_wrench(&jac.phi_q[i], &d.tau_leg[i], d.tau_a[i]).ok()?;
        leg_cut_wrenches(
            &robot.legs[i],
            &inertia.legs[i],
            &states[i],
            &robot.gravity_legs[i],
            &robot.base_frames[i].rot,
            &w,
            &mut cuts[i],
        );
    }
    Some(SampleDynamics { tau_a: d.tau_a, m_x, cuts })
}

/// The link-strength design search of SPEC.md §7 for the stored samples of `mode`: fills the
/// affine section decomposition (§7.3) of the cut wrenches, actuator torques and the translational
/// block of `M_x` per sample, then runs [`DesignSearch`] with the stress ratio `f_ms/f_lim` and the
/// enlarged-capsule collision measure over the IK points and the samples.
fn design_search(
    pt: &Particle<'_>,
    ws: &mut Workspace,
    mode: &AssemblyMode,
) -> Result<DesignOutcome, Penalty> {
    let robot = &pt.robot;
    let parts = [TubeCoefficients::ZERO, UNIT_MASS_PER_LENGTH, UNIT_RADIAL_PER_LENGTH]
        .map(|c| RobotInertia::with_tube(robot, &pt.inertial, &c));
    let mut frames = [LegFrames::default(); 6];
    for k in 0..ws.samples.len {
        let ee = sample_motion(pt, ws, k);
        let (q, qd, qdd) = (ws.samples.q[k], ws.samples.qd[k], ws.samples.qdd[k]);
        for i in 0..6 {
            leg_fk(&robot.legs[i], &q[i], &mut frames[i]);
        }
        let jac = PkmJacobians::new(robot, &ee.x, &frames).map_err(|_| numeric())?;
        let platform = platform_motion(robot, &ee).ok_or_else(numeric)?;
        let j_p = jac.platform_blocks(robot, &platform.x);
        let states = leg_states(&q, &qd, &qdd);
        let mut out: [Option<SampleDynamics>; 3] = [None, None, None];
        for (o, inertia) in out.iter_mut().zip(&parts) {
            *o = dynamics_with(pt, inertia, &jac, &platform, &j_p, &states, &q);
        }
        let [Some(d0), Some(dl), Some(dk)] = out else { return Ok(DesignOutcome::Error) };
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
                f_ms = nan_max(f_ms, leg_stress_ratio(&robot.legs[i], &cuts, section, yield_strength));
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
        let mut frames = [LegFrames::default(); 6];
        for k in 0..samples.len {
            for i in 0..6 {
                leg_fk(&robot.legs[i], &samples.q[k][i], &mut frames[i]);
            }
            let x = if points_only { ik_x[k] } else { trajectory[k].x };
            points.set(robot, &frames, &robot.platform_pose(&crate::math::Pose::from_xyz_euler(&x)));
            measure.add(&model.self_collision(&points));
        }
        if measure.finite { measure.value(model.n_pairs()) } else { f64::NAN }
    };
    Ok(DesignSearch::new(pt.inertial.section).run(stress_ratio, collision_measure))
}

/// The affine decomposition from evaluations at `λ = κ = 0`, unit `λ` and unit `κ`.
#[inline]
fn affine<T: Copy + std::ops::Sub<Output = T>>(x0: T, xl: T, xk: T) -> SectionAffine<T> {
    SectionAffine { fixed: x0, per_mass: xl - x0, per_radial: xk - x0 }
}

/// Dynamics totals for the chosen section from the stored affine decomposition (SPEC.md §7.3);
/// `f_ms` is the search's exact value.
fn section_dynamics(pt: &Particle<'_>, ws: &Workspace, section: &TubeSection, f_ms: f64) -> DynamicsTotals {
    let tube = section.coefficients(pt.inertial.density);
    let moved = RobotInertia::with_tube(&pt.robot, &pt.inertial, &tube).moved_mass();
    let mut totals = DynamicsTotals::new(moved);
    let ts = pt.ts();
    for k in 0..ws.samples.len {
        let qd_a = Vector6::from_fn(|i, _| ws.samples.qd[k][i][0]);
        let mut m_x = Matrix6::zeros();
        m_x.fixed_view_mut::<3, 3>(0, 0).copy_from(&ws.design.mass[k].at(&tube));
        totals.add(&ws.design.tau[k].at(&tube), &qd_a, &m_x, ts);
    }
    totals.f_ms = f_ms;
    totals
}
