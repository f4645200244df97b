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
use crate::collision::{CollisionMeasure, CollisionModel, CollisionPoints};
use crate::kinematics::assembly::{AssemblyError, AssemblyMode, AssemblyOptions, Track};
use crate::kinematics::{ee_coupling_point, phi_q, phi_x, position_error};
use crate::math::euler_xyz_matrix;
use crate::math::linalg::cond6;
use crate::robot::Robot;
use crate::robot::chain::MIN_SEGMENT_LENGTH;
use crate::task::Spaces;
use crate::task::spaces::segment_interior_points;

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
    let (mut n_act, mut n_cond) = (0, 0);
    let (mut cond_max, mut pe_max) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for k in 0..n {
        let j_qa_x = Matrix6::from_fn(|r, c| ws.tracks[tracks[r]].actuation_row[k][c]);
        let cond = cond6(&j_qa_x);
        let pe = match j_qa_x.try_inverse() {
            Some(j_x_qa) if j_x_qa.iter().all(|x| x.is_finite()) => {
                position_error(&j_x_qa) * pt.encoder_scale
            }
            _ => f64::INFINITY,
        };
        if !(cond <= limits.actuation_singularity) {
            n_act += 1;
        }
        if condition.is_some_and(|l| !(cond <= l)) {
            n_cond += 1;
        }
        cond_max = cond_max.max(cond);
        pe_max = pe_max.max(pe);
    }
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
    let mut measure = CollisionMeasure::new();
    let (mut excess, mut depth) = (0.0_f64, 0.0_f64);
    let mut points = CollisionPoints::default();
    for k in 0..n {
        for (leg, &t) in tracks.iter().enumerate() {
            let frames = ws.assembly.track(t).and_then(|tr| tr.frames(k)).ok_or_else(numeric)?;
            points.set_leg(&pt.robot, leg, frames);
        }
        points.set_platform(&pt.robot, &pt.robot.platform_pose(&ws.ik_poses[k]));
        if collide {
            measure.add(&ws.collision.self_collision(&points));
        }
        if install {
            excess = nan_max(excess, installation_excess(&ws.spaces, &pt.robot, &points, options));
        }
        if obstacles {
            depth = nan_max(depth, obstacle_depth(&ws.spaces, &ws.collision, &points));
        }
    }
    geometry_verdict(
        v,
        collide.then_some(&measure),
        ws.collision.n_pairs(),
        install.then_some(excess),
        obstacles.then_some(depth),
        [Penalty::ref_self_collision, Penalty::ref_installation_space, Penalty::ref_obstacle],
        numeric(),
    )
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
    options: &crate::task::TaskOptions,
) -> f64 {
    let outside = |p: &Vector3<f64>, body: usize| spaces.installation_outside_distance(p, body);
    let mut d = outside(&points.pos[CollisionPoints::BASE], 0);
    for (i, dh) in robot.legs.iter().enumerate() {
        d = nan_max(d, outside(&points.pos[CollisionPoints::leg(i, 0)], 0));
        for k in 1..=6 {
            let o = points.pos[CollisionPoints::leg(i, k)];
            d = nan_max(d, outside(&o, k));
            if k <= 5 && dh.segment_length(k) >= MIN_SEGMENT_LENGTH {
                let next = points.pos[CollisionPoints::leg(i, k + 1)];
                for p in segment_interior_points(o, next, options.installspace_segment_points) {
                    d = nan_max(d, outside(&p, k));
                }
            }
        }
    }
    d
}

/// Largest penetration depth of any collision body (§6.1) into the obstacles (SPEC.md §4.2; m,
/// 0 = free).
pub(super) fn obstacle_depth(spaces: &Spaces, model: &CollisionModel, points: &CollisionPoints) -> f64 {
    model.bodies().iter().fold(0.0, |d, body| {
        let (a, b) = body.axis(points);
        nan_max(d, spaces.obstacle_capsule_penetration(a, b, body.radius))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
