//! Group 3 of the pipeline (SPEC.md §5.1): the reference-point pre-checks of a particle
//! (`ref_leg_too_short`, `ref_coupling_unreachable`), the assembly modes at the IK points
//! (§2.3), and the per-mode checks, codes 33 … 23 in descending band order.
//!
//! Per-leg quantities depend only on the leg's track, so they are computed once per track
//! ([`TrackData`]) and composed per mode: `cond(Φ_q,i)`, the leg's row of `J_qa_x`, and the
//! circular joint spans.

use std::f64::consts::TAU;

use nalgebra::{Matrix6, Vector3};

use super::pipeline::{ModeValues, Particle};
use super::stage::{NumericErrorGroup, Penalty};
use super::workspace::{TrackData, Workspace};
use crate::collision::pairs::MAX_PAIRS;
use crate::collision::{
    BodyKind, CollisionMeasure, CollisionModel, CollisionPoints, CollisionSample, distance_segment_segment,
};
use crate::kinematics::assembly::{AssemblyError, AssemblyMode, AssemblyOptions, MAX_TRACKS, Track};
use crate::kinematics::track_id;
use crate::kinematics::{ee_coupling_point, phi_q, phi_x, position_error};
use crate::math::euler_xyz_matrix;
use crate::math::linalg::cond6;
use crate::memory::{AllocError, bytes_of, try_vec, try_with_capacity};
use crate::robot::Robot;
use crate::robot::chain::MIN_SEGMENT_LENGTH;
use crate::task::spaces::segment_interior_points;
use crate::task::{Spaces, TaskOptions};

/// The numeric error of this group (penalty 1e13).
fn numeric() -> Penalty {
    Penalty::numeric_error(NumericErrorGroup::ReferencePoints)
}

/// Particle-level checks of group 3: codes 35 and 34 on all IK points, then the assembly-mode
/// search (SPEC.md §2.3), whose discovery failure is `ref_ik_all_singular` or `ref_ik_failed` at
/// all points. On success the modes are in `ws.assembly`.
pub(super) fn particle_checks(pt: &Particle<'_>, ws: &mut Workspace) -> Result<(), Penalty> {
    let robot = &pt.robot;
    let reach = pt.leg_reach;
    // 35: ρ = (|r_b − r_p| − L_leg)/L_leg (pair-centre radii as in the table).
    let rho = ((robot.base.radius - robot.platform.radius).abs() - reach) / reach;
    if !(rho <= 0.0) {
        return Err(Penalty::ref_leg_too_short(rho));
    }
    // 34: ρ = max_{i,k} (‖B_i(x_k) − A_i‖ − L_leg)/L_leg.
    let mut rho = f64::NEG_INFINITY;
    for pose in &ws.ik_poses {
        let t_0_p = robot.platform_pose(pose);
        for i in 0..6 {
            let b = t_0_p.transform_point(&robot.platform_frames[i].pos);
            let r = ((b - robot.base_frames[i].pos).norm() - reach) / reach;
            if r.is_nan() {
                return Err(numeric());
            }
            rho = rho.max(r);
        }
    }
    if rho > 0.0 {
        return Err(Penalty::ref_coupling_unreachable(rho));
    }
    let options = pt.task.options();
    let assembly = AssemblyOptions {
        random_starts: options.ik_random_starts,
        filter: options.assembly,
        ..AssemblyOptions::default()
    };
    match ws.assembly.solve(robot, &ws.ik_poses, pt.seed, &assembly) {
        Ok(_) => Ok(()),
        Err(AssemblyError::NoPoints) => Err(numeric()),
        Err(AssemblyError::Discovery(f)) if f.all_singular() => Err(Penalty::ref_ik_all_singular()),
        Err(AssemblyError::Discovery(f)) => Err(Penalty::ref_ik_failed(f.n_points, f.n_points)),
    }
}

/// Per-mode checks of group 3 at the IK points, codes 33 … 23 (SPEC.md §5.2); fills the values
/// it reaches into `v`.
pub(super) fn mode_checks(
    pt: &Particle<'_>,
    ws: &mut Workspace,
    mode: &AssemblyMode,
    v: &mut ModeValues,
) -> Result<(), Penalty> {
    let n = ws.assembly.n_points();
    // 33, 32: IK failed at some points of this mode.
    if mode.first_failed_point.is_some() {
        return Err(if mode.all_singular() {
            Penalty::ref_ik_all_singular()
        } else {
            Penalty::ref_ik_failed(mode.n_failed, n)
        });
    }
    let tracks = mode.tracks();
    for (leg, &t) in tracks.iter().enumerate() {
        prepare_track(pt, ws, leg, t)?;
    }
    let limits = pt.task.limits();
    // 31: cond(Φ_q,i) > 1e5 at n of N points.
    let n_leg = (0..n).filter(|&k| tracks.iter().any(|&t| ws.tracks[t].leg_singular[k])).count();
    if n_leg > 0 {
        return Err(Penalty::ref_leg_singularity(n_leg, n));
    }
    // 30, 29, 28: cond(J_qa_x) and the position error per point.
    let condition = limits.condition.filter(|l| l.hard).map(|l| l.value);
    let (n_act, n_cond, cond_max, pe_max) = conditioning(pt, ws, &tracks, condition);
    v.cond_max = cond_max;
    v.position_error_max = pe_max;
    if n_act > 0 {
        return Err(Penalty::ref_actuation_singularity(n_act, n));
    }
    if n_cond > 0 {
        return Err(Penalty::ref_condition(n_cond, n));
    }
    if let Some(l) = limits.position_error.filter(|l| l.hard)
        && !(pe_max <= l.value)
    {
        return Err(Penalty::ref_position_error(pe_max));
    }
    // 27: circular joint spans at the points.
    let ratio = tracks.iter().map(|&t| ws.tracks[t].span_ratio).fold(f64::NEG_INFINITY, nan_max);
    v.joint_range_ratio = ratio;
    if !(ratio <= 1.0) {
        return Err(Penalty::ref_joint_range(ratio));
    }
    // 26: assembly-mode filter.
    if mode.n_mismatch > 0 {
        return Err(Penalty::ref_assembly_mode(mode.n_mismatch));
    }
    // 25, 24, 23: self-collision, installation space, obstacles at the points.
    let options = pt.task.options();
    let (collide, install, obstacles) =
        (options.self_collision, ws.spaces.has_installation_space(), !ws.spaces.obstacles().is_empty());
    if !(collide || install || obstacles) {
        return Ok(());
    }
    prepare_geometry(pt, ws)?;
    let (measure, excess, depth) = mode_geometry(pt, ws, mode);
    let n_pairs = ws.collision.n_pairs();
    geometry_verdict(
        v,
        collide.then_some(&measure),
        n_pairs,
        install.then_some(excess),
        obstacles.then_some(depth),
        [Penalty::ref_self_collision, Penalty::ref_installation_space, Penalty::ref_obstacle],
        numeric(),
    )
}

/// `cond(J_qa_x)` and the position error of `tracks` at the IK points (SPEC.md §2.5): the number
/// of points above the actuation-singularity limit and above `condition`, the exact largest
/// `cond(J_qa_x)` and the largest position error (m).
///
/// `cond₂ ≤ κ_F = ‖J‖_F‖J⁻¹‖_F`: the SVD runs only where κ_F exceeds a limit, and for the exact
/// maximum at the points in descending κ_F until κ_F falls below the largest exact value.
fn conditioning(
    pt: &Particle<'_>,
    ws: &mut Workspace,
    tracks: &[usize; 6],
    condition: Option<f64>,
) -> (usize, usize, f64, f64) {
    let limits = pt.task.limits();
    let n = ws.assembly.n_points();
    let j_qa_x = |k: usize| Matrix6::from_fn(|r, c| ws.tracks[tracks[r]].actuation_row[k][c]);
    let (mut n_act, mut n_cond) = (0, 0);
    let mut pe_max = f64::NEG_INFINITY;
    for k in 0..n {
        let j = j_qa_x(k);
        let (kappa, pe, mut cond) = match j.try_inverse().filter(|inv| inv.iter().all(|x| x.is_finite())) {
            Some(inv) => (j.norm() * inv.norm(), position_error(&inv) * pt.encoder_scale, f64::NAN),
            None => (f64::INFINITY, f64::INFINITY, cond6(&j)),
        };
        let above = |limit: f64| !(kappa <= limit);
        if cond.is_nan() && (above(limits.actuation_singularity) || condition.is_some_and(above)) {
            cond = cond6(&j);
        }
        if !cond.is_nan() {
            if !(cond <= limits.actuation_singularity) {
                n_act += 1;
            }
            if condition.is_some_and(|l| !(cond <= l)) {
                n_cond += 1;
            }
        }
        pe_max = nan_max(pe_max, pe);
        ws.ref_cond[k] = (kappa, cond);
    }
    let mut cond_max =
        ws.ref_cond[..n].iter().filter(|c| !c.1.is_nan()).fold(f64::NEG_INFINITY, |m, c| m.max(c.1));
    loop {
        let next = (0..n)
            .filter(|&k| ws.ref_cond[k].1.is_nan())
            .max_by(|&a, &b| ws.ref_cond[a].0.total_cmp(&ws.ref_cond[b].0).then(b.cmp(&a)));
        let Some(k) = next else { break };
        if ws.ref_cond[k].0 <= cond_max {
            break;
        }
        let cond = cond6(&j_qa_x(k));
        ws.ref_cond[k].1 = cond;
        cond_max = nan_max(cond_max, cond);
    }
    (n_act, n_cond, cond_max, pe_max)
}

/// Self-collision measure, installation excess and obstacle depth of `mode` over the IK points,
/// composed from the per-track tables of [`RefGeometry`] (the same values as evaluating each
/// configuration with [`CollisionModel::self_collision`], [`installation_excess`] and
/// [`obstacle_depth`]).
fn mode_geometry(pt: &Particle<'_>, ws: &Workspace, mode: &AssemblyMode) -> (CollisionMeasure, f64, f64) {
    let options = pt.task.options();
    let (collide, install, obstacles) =
        (options.self_collision, ws.spaces.has_installation_space(), !ws.spaces.obstacles().is_empty());
    let n = ws.assembly.n_points();
    let tracks = mode.tracks();
    let cache = &ws.ref_geometry;
    let pairs = ws.collision.pairs();
    let n_pairs = pairs.len();
    let combo = |legs: &[u8; 2]| -> usize {
        let branch = |l: u8| if l == NOT_A_LEG { 0 } else { usize::from(mode.branches[usize::from(l)]) };
        branch(legs[0]) + 2 * branch(legs[1])
    };
    let mut measure = CollisionMeasure::new();
    let (mut excess, mut depth) = (0.0_f64, 0.0_f64);
    for k in 0..n {
        if collide {
            // The §6.3 sample of this mode from the cached pair distances, in pair order.
            let mut sample = CollisionSample {
                penetration: 0.0,
                colliding: 0,
                min_distance: f64::INFINITY,
                min_pair: None,
                finite: true,
            };
            for (j, pair) in pairs.iter().enumerate() {
                let d = cache.pair_distance[(k * n_pairs + j) * 4 + combo(&cache.pair_legs[j])];
                if d < 0.0 {
                    sample.penetration += d / -pair.radius_sum;
                    sample.colliding += 1;
                }
                if d < sample.min_distance {
                    sample.min_distance = d;
                    sample.min_pair = Some(j);
                }
                sample.finite &= !d.is_nan();
            }
            measure.add(&sample);
        }
        if install {
            excess = nan_max(excess, cache.base_excess[k]);
            for &t in &tracks {
                excess = nan_max(excess, cache.leg_excess[k * MAX_TRACKS + t]);
            }
        }
        if obstacles {
            depth = nan_max(depth, cache.other_depth[k]);
            for &t in &tracks {
                depth = nan_max(depth, cache.leg_depth[k * MAX_TRACKS + t]);
            }
        }
    }
    (measure, excess, depth)
}

/// Decides self-collision, installation space and obstacles in this order from their measures
/// (IK points: codes 25, 24, 23; trajectory: 13, 12, 11), filling the values it reaches.
pub(super) fn geometry_verdict(
    v: &mut ModeValues,
    measure: Option<&CollisionMeasure>,
    n_pairs: usize,
    excess: Option<f64>,
    depth: Option<f64>,
    penalties: [fn(f64) -> Penalty; 3],
    numeric: Penalty,
) -> Result<(), Penalty> {
    if let Some(m) = measure {
        if !m.finite {
            return Err(numeric);
        }
        v.collision_distance = super::pipeline::min_reached(v.collision_distance, m.min_distance);
        if m.collides() {
            return Err(penalties[0](m.value(n_pairs)));
        }
    }
    if let Some(d) = excess {
        if d.is_nan() {
            return Err(numeric);
        }
        v.installation_excess = super::pipeline::max_reached(v.installation_excess, d);
        if d > 0.0 {
            return Err(penalties[1](d));
        }
    }
    if let Some(d) = depth {
        if d.is_nan() {
            return Err(numeric);
        }
        v.obstacle_depth = super::pipeline::max_reached(v.obstacle_depth, d);
        if d > 0.0 {
            return Err(penalties[2](d));
        }
    }
    Ok(())
}

/// `max` that propagates NaN.
#[inline]
pub(super) fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() { f64::NAN } else { a.max(b) }
}

/// Fills [`TrackData`] of track `t` (leg `leg`, 0-based) once per particle: per IK point the
/// leg-singularity flag (`cond(Φ_q,i)` above the limit, exact: the Frobenius bound
/// `‖Φ‖_F‖Φ⁻¹‖_F ≥ cond₂` decides when it is within the limit, else the SVD) and the leg's row of
/// `J_qa_x` (row 1 of `−Φ_q,i⁻¹Φ_x,i`, SPEC.md §2.5); and the largest circular joint span over the
/// points relative to the allowed span of its kind (SPEC.md §4.3).
fn prepare_track(pt: &Particle<'_>, ws: &mut Workspace, leg: usize, t: usize) -> Result<(), Penalty> {
    if ws.tracks[t].ready {
        return Ok(());
    }
    let Some(track) = ws.assembly.track(t) else { return Err(numeric()) };
    let n = ws.assembly.n_points();
    let robot = &pt.robot;
    let limit = pt.task.limits().leg_singularity;
    let r_e_b = ee_coupling_point(robot, leg);
    let data: &mut TrackData = &mut ws.tracks[t];
    for k in 0..n {
        let frames = track.frames(k).ok_or_else(numeric)?;
        let phi = phi_q(robot, leg, frames);
        match phi.try_inverse().filter(|inv| inv.iter().all(|x| x.is_finite())) {
            Some(inv) => {
                let bound = phi.norm() * inv.norm();
                data.leg_singular[k] = !(bound <= limit) && !(cond6(&phi) <= limit);
                let x = &ws.ik_x[k];
                let r = ws.ik_poses[k].rot * r_e_b;
                let t_phi = euler_xyz_matrix(&Vector3::new(x[3], x[4], x[5]));
                let row = -(inv.row(0) * phi_x(&r, &t_phi));
                data.actuation_row[k] = std::array::from_fn(|c| row[c]);
            }
            None => {
                data.leg_singular[k] = true;
                data.actuation_row[k] = [f64::NAN; 6];
            }
        }
    }
    data.span_ratio = span_ratio(pt, track, n, &mut ws.angles);
    data.ready = true;
    Ok(())
}

/// Largest `circular span/allowed span` over the joints of a track with a finite allowed span.
fn span_ratio(pt: &Particle<'_>, track: &Track, n: usize, angles: &mut [f64]) -> f64 {
    let spans = &pt.task.limits().joint_span;
    let mut worst = 0.0_f64;
    for j in 0..6 {
        let allowed = spans.for_kind(pt.kinds[j]);
        if !allowed.is_finite() {
            continue;
        }
        for (k, a) in angles[..n].iter_mut().enumerate() {
            *a = track.q(k).map_or(f64::NAN, |q| q[j]);
        }
        worst = nan_max(worst, circular_span(&mut angles[..n]) / allowed);
    }
    worst
}

/// Length of the shortest arc containing all `angles` (rad; reorders the slice): `2π` minus the
/// largest gap between neighbours on the circle. 0 for fewer than two angles, NaN if one is not
/// finite.
pub(super) fn circular_span(angles: &mut [f64]) -> f64 {
    if angles.iter().any(|a| !a.is_finite()) {
        return f64::NAN;
    }
    if angles.len() < 2 {
        return 0.0;
    }
    for a in angles.iter_mut() {
        *a = a.rem_euclid(TAU);
    }
    angles.sort_unstable_by(f64::total_cmp);
    let n = angles.len();
    let mut gap = angles[0] + TAU - angles[n - 1];
    for w in angles.windows(2) {
        gap = gap.max(w[1] - w[0]);
    }
    (TAU - gap).max(0.0)
}

/// Installation-space excess `d_out` of one configuration (SPEC.md §4.2): the largest outside
/// distance of the base origin and all `A_i` (body 0) and, per leg body k = 1..6, of `O_k` and
/// `installspace_segment_points` interior points of its segment (m; 0 inside).
pub(super) fn installation_excess(
    spaces: &Spaces,
    robot: &Robot,
    points: &CollisionPoints,
    options: &TaskOptions,
) -> f64 {
    (0..6).fold(installation_base_excess(spaces, points), |d, leg| {
        nan_max(d, installation_leg_excess(spaces, robot, points, leg, options))
    })
}

/// The body-0 part of [`installation_excess`]: base origin and every `A_i`.
fn installation_base_excess(spaces: &Spaces, points: &CollisionPoints) -> f64 {
    let mut d = spaces.installation_outside_distance(&points.pos[CollisionPoints::BASE], 0);
    for i in 0..6 {
        d = nan_max(d, spaces.installation_outside_distance(&points.pos[CollisionPoints::leg(i, 0)], 0));
    }
    d
}

/// The part of [`installation_excess`] of leg `leg`'s bodies 1..6.
fn installation_leg_excess(
    spaces: &Spaces,
    robot: &Robot,
    points: &CollisionPoints,
    leg: usize,
    options: &TaskOptions,
) -> f64 {
    let dh = &robot.legs[leg];
    let mut d = 0.0_f64;
    for k in 1..=6 {
        let o = points.pos[CollisionPoints::leg(leg, k)];
        d = nan_max(d, spaces.installation_outside_distance(&o, k));
        if k <= 5 && dh.segment_length(k) >= MIN_SEGMENT_LENGTH {
            let next = points.pos[CollisionPoints::leg(leg, k + 1)];
            for p in segment_interior_points(o, next, options.installspace_segment_points) {
                d = nan_max(d, spaces.installation_outside_distance(&p, k));
            }
        }
    }
    d
}

/// Largest penetration depth of any collision body (§6.1) into the obstacles (SPEC.md §4.2; m,
/// 0 = free).
pub(super) fn obstacle_depth(spaces: &Spaces, model: &CollisionModel, points: &CollisionPoints) -> f64 {
    bodies_depth(spaces, model, points, |_| true)
}

/// [`obstacle_depth`] over the bodies selected by `select`.
fn bodies_depth(
    spaces: &Spaces,
    model: &CollisionModel,
    points: &CollisionPoints,
    select: impl Fn(&BodyKind) -> bool,
) -> f64 {
    model.bodies().iter().filter(|b| select(&b.kind)).fold(0.0, |d, body| {
        let (a, b) = body.axis(points);
        nan_max(d, spaces.obstacle_capsule_penetration(a, b, body.radius))
    })
}

/// Marker of a body that is not a leg link in [`RefGeometry::pair_legs`].
pub(super) const NOT_A_LEG: u8 = u8::MAX;

/// Leg (0..5) of a leg-link body, else [`NOT_A_LEG`].
fn body_leg(kind: &BodyKind) -> u8 {
    match kind {
        BodyKind::LegLink { leg, .. } => *leg,
        _ => NOT_A_LEG,
    }
}

/// Geometry at the IK points that depends on at most two legs' tracks, computed once per particle
/// for every branch combination and composed per mode (SPEC.md §2.3, per-track checks):
/// every §6.2 pair distance, and the installation-space excess and obstacle depth per leg track.
#[derive(Clone, Debug)]
pub(super) struct RefGeometry {
    /// Whether the tables hold the current particle.
    pub ready: bool,
    /// Per pair the legs of its two bodies ([`NOT_A_LEG`] for base and platform bodies).
    pub pair_legs: Vec<[u8; 2]>,
    /// `d` of pair j at point k for the branches `(b₁, b₂)` of its bodies' legs:
    /// index `(k·n_pairs + j)·4 + b₁ + 2b₂` (m).
    pub pair_distance: Vec<f64>,
    /// Installation excess of the base points (body 0) at point k (m).
    pub base_excess: Vec<f64>,
    /// Installation excess of the bodies 1..6 of track t at point k: index `k·12 + t` (m).
    pub leg_excess: Vec<f64>,
    /// Obstacle depth of the base and platform bodies at point k (m).
    pub other_depth: Vec<f64>,
    /// Obstacle depth of the leg bodies of track t at point k: index `k·12 + t` (m).
    pub leg_depth: Vec<f64>,
}

impl RefGeometry {
    /// Tables for `n_points` IK points, or the [`AllocError`].
    pub(super) fn try_new(n_points: usize) -> Result<Self, AllocError> {
        let (per_pair, per_track) = Self::table_lens(n_points);
        Ok(Self {
            ready: false,
            pair_legs: try_with_capacity("pair legs", MAX_PAIRS)?,
            pair_distance: try_vec("reference pair distances", per_pair, f64::NAN)?,
            base_excess: try_vec("reference installation excess", n_points, 0.0)?,
            leg_excess: try_vec("reference installation excess", per_track, 0.0)?,
            other_depth: try_vec("reference obstacle depth", n_points, 0.0)?,
            leg_depth: try_vec("reference obstacle depth", per_track, 0.0)?,
        })
    }

    /// Heap bytes of the tables for `n_points` IK points.
    pub(super) fn heap_bytes(n_points: usize) -> u64 {
        let (per_pair, per_track) = Self::table_lens(n_points);
        bytes_of::<[u8; 2]>(MAX_PAIRS) + bytes_of::<f64>(per_pair + 2 * n_points + 2 * per_track)
    }

    /// Lengths of the per-pair table (`n_points · MAX_PAIRS · 4` branch combinations) and of the
    /// per-track tables (`n_points · MAX_TRACKS`).
    fn table_lens(n_points: usize) -> (usize, usize) {
        (n_points.saturating_mul(MAX_PAIRS * 4), n_points.saturating_mul(MAX_TRACKS))
    }
}

/// Fills [`RefGeometry`] for the current particle (once, when the first mode reaches code 25).
fn prepare_geometry(pt: &Particle<'_>, ws: &mut Workspace) -> Result<(), Penalty> {
    if ws.ref_geometry.ready {
        return Ok(());
    }
    let robot = &pt.robot;
    let options = pt.task.options();
    let n = ws.assembly.n_points();
    let model = &ws.collision;
    let cache = &mut ws.ref_geometry;
    let pairs = model.pairs();
    let bodies = model.bodies();
    cache.pair_legs.clear();
    cache.pair_legs.extend(pairs.iter().map(|p| {
        [body_leg(&bodies[usize::from(p.first)].kind), body_leg(&bodies[usize::from(p.second)].kind)]
    }));
    let n_pairs = pairs.len();
    let branches: [usize; 6] =
        std::array::from_fn(|leg| (0..2).filter(|&b| ws.assembly.track(track_id(leg, b)).is_some()).count());
    let branches_of = |l: u8| if l == NOT_A_LEG { 1 } else { branches[usize::from(l)] };
    let (collide, install, obstacles) =
        (options.self_collision, ws.spaces.has_installation_space(), !ws.spaces.obstacles().is_empty());
    // points[b]: every leg on branch b (on its only branch if it has one). Tracks that failed
    // before point k serve no complete mode there and are skipped (`solved[b][leg]`).
    let mut points = [CollisionPoints::default(); 2];
    let mut solved = [[false; 6]; 2];
    for k in 0..n {
        let t_0_p = robot.platform_pose(&ws.ik_poses[k]);
        for (b, pts) in points.iter_mut().enumerate() {
            for leg in 0..6 {
                let t = track_id(leg, b.min(branches[leg].max(1) - 1));
                let frames = ws.assembly.track(t).and_then(|tr| tr.frames(k));
                solved[b][leg] = frames.is_some();
                match frames {
                    Some(f) => pts.set_leg(robot, leg, f),
                    None => pts.pos[CollisionPoints::leg(leg, 0)] = robot.base_frames[leg].pos,
                }
            }
            pts.set_platform(robot, &t_0_p);
        }
        let usable = |b: usize, l: u8| l == NOT_A_LEG || solved[b][usize::from(l)];
        if collide {
            for (j, pair) in pairs.iter().enumerate() {
                let legs = cache.pair_legs[j];
                let (first, second) = (&bodies[usize::from(pair.first)], &bodies[usize::from(pair.second)]);
                for b1 in 0..branches_of(legs[0]) {
                    for b2 in 0..branches_of(legs[1]) {
                        if (legs[0] == legs[1] && b1 != b2) || !usable(b1, legs[0]) || !usable(b2, legs[1]) {
                            continue;
                        }
                        let (p1, q1) = first.axis(&points[b1]);
                        let (p2, q2) = second.axis(&points[b2]);
                        cache.pair_distance[(k * n_pairs + j) * 4 + b1 + 2 * b2] =
                            distance_segment_segment(p1, q1, p2, q2) - pair.radius_sum;
                    }
                }
            }
        }
        if install {
            cache.base_excess[k] = installation_base_excess(&ws.spaces, &points[0]);
        }
        if obstacles {
            cache.other_depth[k] = bodies_depth(&ws.spaces, model, &points[0], |b| body_leg(b) == NOT_A_LEG);
        }
        for leg in 0..6 {
            for b in (0..branches[leg]).filter(|&b| solved[b][leg]) {
                let t = track_id(leg, b);
                if install {
                    cache.leg_excess[k * MAX_TRACKS + t] =
                        installation_leg_excess(&ws.spaces, robot, &points[b], leg, options);
                }
                if obstacles {
                    cache.leg_depth[k * MAX_TRACKS + t] =
                        bodies_depth(&ws.spaces, model, &points[b], |kind| {
                            usize::from(body_leg(kind)) == leg
                        });
                }
            }
        }
    }
    cache.ready = true;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluation::Model;
    use crate::evaluation::pipeline::run;
    use crate::evaluation::pipeline::tests::{VALID, biased_particle};
    use crate::math::SplitMix64;
    use crate::task::hrc::hrc_definition;
    use crate::task::{Shape, Sphere, Task};

    /// The per-track tables give bitwise the same measures as evaluating every configuration of
    /// every mode, and the bounded SVD scheme the exact largest condition number.
    #[test]
    fn composed_mode_checks_equal_direct_evaluation() {
        let mut def = hrc_definition();
        // An obstacle among the legs exercises the obstacle tables.
        def.obstacles.push(Shape::Sphere(Sphere::new(Vector3::new(0.25, 0.0, 1.9), 0.25).unwrap()));
        let model = Model::compile("6-RUS:G6P4", Task::new(def).unwrap(), "test").unwrap();
        let mut ws = Workspace::new(&model);
        let mut rng = SplitMix64::new(11);
        let mut particles: Vec<Vec<f64>> = VALID.iter().map(|p| p.to_vec()).collect();
        particles.extend((0..40).map(|_| biased_particle(&mut rng)));
        let (mut checked_modes, mut colliding, mut penetrating) = (0, 0, 0);
        for p in &particles {
            let (_, particle) = run(&model, p, &mut ws);
            let Some(pt) = particle else { continue };
            prepare_geometry(&pt, &mut ws).unwrap();
            let options = pt.task.options();
            let n = ws.assembly.n_points();
            for m in 0..ws.assembly.modes().len() {
                let mode = ws.assembly.modes()[m];
                if !mode.is_complete() {
                    continue;
                }
                let tracks = mode.tracks();
                for (leg, &t) in tracks.iter().enumerate() {
                    prepare_track(&pt, &mut ws, leg, t).unwrap();
                }
                let (measure, excess, depth) = mode_geometry(&pt, &ws, &mode);
                let (mut direct, mut d_excess, mut d_depth) = (CollisionMeasure::new(), 0.0_f64, 0.0_f64);
                let mut points = CollisionPoints::default();
                let (mut conds, mut pes) = (Vec::new(), Vec::new());
                for k in 0..n {
                    for (leg, &t) in tracks.iter().enumerate() {
                        points.set_leg(&pt.robot, leg, ws.assembly.track(t).unwrap().frames(k).unwrap());
                    }
                    points.set_platform(&pt.robot, &pt.robot.platform_pose(&ws.ik_poses[k]));
                    direct.add(&ws.collision.self_collision(&points));
                    d_excess = d_excess.max(installation_excess(&ws.spaces, &pt.robot, &points, options));
                    d_depth = d_depth.max(obstacle_depth(&ws.spaces, &ws.collision, &points));
                    let j = Matrix6::from_fn(|r, c| ws.tracks[tracks[r]].actuation_row[k][c]);
                    conds.push(cond6(&j));
                    pes.push(position_error(&j.try_inverse().unwrap()) * pt.encoder_scale);
                }
                assert_eq!(measure, direct);
                assert_eq!((excess.to_bits(), depth.to_bits()), (d_excess.to_bits(), d_depth.to_bits()));
                let limit = 80.0;
                let (n_act, n_cond, cond_max, pe_max) = conditioning(&pt, &mut ws, &tracks, Some(limit));
                assert_eq!(cond_max, conds.iter().copied().fold(f64::NEG_INFINITY, f64::max));
                assert_eq!(pe_max, pes.iter().copied().fold(f64::NEG_INFINITY, f64::max));
                assert_eq!(n_act, conds.iter().filter(|&&c| c > 1e12).count());
                assert_eq!(n_cond, conds.iter().filter(|&&c| c > limit).count());
                checked_modes += 1;
                colliding += usize::from(direct.collides());
                penetrating += usize::from(depth > 0.0);
            }
        }
        assert!(checked_modes >= 64, "{checked_modes} modes");
        assert!(colliding > 0 && colliding < checked_modes, "{colliding} of {checked_modes} collide");
        assert!(penetrating > 0, "the obstacle is hit");
    }

    #[test]
    fn circular_spans() {
        let deg = f64::to_radians;
        let mut a = [deg(10.0), deg(350.0), deg(-20.0)];
        assert!((circular_span(&mut a) - deg(30.0)).abs() < 1e-12);
        let mut b = [deg(0.0), deg(90.0), deg(180.0), deg(270.0)];
        assert!((circular_span(&mut b) - deg(270.0)).abs() < 1e-12);
        let mut c = [1.0, 1.0 + TAU, 1.0 - 2.0 * TAU];
        assert!(circular_span(&mut c) < 1e-12);
        assert_eq!(circular_span(&mut [0.3]), 0.0);
        assert!(circular_span(&mut [0.3, f64::NAN]).is_nan());
        // Unwrapped angles spanning more than a turn still give the arc on the circle.
        let mut d = [0.0, 3.0, 6.0, 9.0];
        let s = circular_span(&mut d);
        assert!(s > 0.0 && s < TAU);
        assert!(nan_max(1.0, f64::NAN).is_nan() && nan_max(1.0, 2.0) == 2.0);
    }
}
