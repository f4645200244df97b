//! Group 3 of the pipeline (docs/model.md §5.1): the particle context with the IK points in frame 0,
//! the reference-point pre-checks of a particle
//! (`ref_leg_too_short`, `ref_coupling_unreachable`), the assembly modes at the IK points
//! (§2.3), and the per-mode checks, codes 33 … 23 in descending band order.
//!
//! Per-leg quantities depend only on the leg's track, so they are computed once per track
//! ([`TrackData`]) and composed per mode: `cond(Φ_q,i)`, the leg's row of `J_qa_x`, and the
//! circular joint spans.

use std::f64::consts::TAU;

use nalgebra::{Matrix6, Vector3};

use super::geometry::{
    GeometryChecks, NOT_A_LEG, bodies_depth, body_leg, geometry_verdict, installation_base_excess,
    installation_leg_excess,
};
use super::model::Model;
use super::particle::{ModeValues, Particle};
use super::stage::{NumericErrorGroup, Penalty};
use super::workspace::{GroupDistance, RefGeometry, TrackData, Workspace};
use crate::collision::{
    AxisSphere, CollisionConfig, CollisionMeasure, CollisionPoints, MAX_BODIES, distance_segment_segment,
};
use crate::dynamics::RobotInertia;
use crate::kinematics::assembly::{
    AssemblyError, AssemblyMode, AssemblyOptions, AssemblyWorkspace, MAX_BRANCHES, MAX_TRACKS, Track,
};
use crate::kinematics::{ACTUATOR_RESOLUTION, TrajIkLimits, particle_seed, track_id};
use crate::kinematics::{ee_coupling_point, phi_q, phi_x, position_error};
use crate::math::fold::max_propagating_nan;
use crate::math::linalg::cond6;
use crate::math::{Pose, euler_xyz_matrix};
use crate::robot::{Robot, RobotDescription};
use crate::task::WorldToBase;

/// The numeric error of this group (penalty 1e13).
fn numeric() -> Penalty {
    Penalty::numeric_error(NumericErrorGroup::ReferencePoints)
}

/// The particle context of `desc` (docs/model.md §5.1 group 3): its robot (gravity of the task), its frame change, the IK points, spaces and
/// collision model in frame 0 (written into `ws`). An IK point that is invalid in frame 0 is a
/// numeric error of the reference-point group.
pub(super) fn particle<'a>(
    model: &'a Model,
    mut desc: RobotDescription,
    p: &[f64],
    ws: &mut Workspace,
) -> Result<Particle<'a>, Penalty> {
    let task = model.task();
    desc.gravity = *task.gravity();
    let robot = Robot::new(&desc);
    let world_to_base = WorldToBase::new(&robot.t_w_0);
    let numeric = numeric();
    for (k, x_w) in task.ik_points().iter().enumerate() {
        let x = world_to_base.pose(x_w, None).ok_or(numeric)?;
        ws.ik_x[k] = x;
        ws.ik_poses[k] = Pose::from_xyz_euler(&x);
    }
    task.spaces().to_base_into(&world_to_base, &mut ws.spaces);
    let collision_config = CollisionConfig::with_collision_diameter(task.options().collision_diameter);
    ws.collision.rebuild(&robot, &collision_config);
    let inertial = task.inertial_model();
    let inertia = RobotInertia::new(&robot, &inertial);
    let rot_w_0 = robot.t_w_0.rot;
    let rot_w_a = std::array::from_fn(|i| rot_w_0 * robot.base_frames[i].rot);
    let leg_reach = robot.legs[0].reach();
    if !leg_reach.is_finite() || !robot.t_w_0.pos.iter().all(|v| v.is_finite()) {
        return Err(numeric);
    }
    Ok(Particle {
        task,
        kinds: robot.structure.chain.joint_kinds(),
        robot,
        world_to_base,
        rot_w_0,
        rot_w_a,
        seed: particle_seed(&ws.structure_name, p),
        leg_reach,
        inertial,
        inertia,
        encoder_scale: task.limits().encoder_resolution / ACTUATOR_RESOLUTION,
        traj_limits: TrajIkLimits::from_limits(task.limits()),
        collision_config,
    })
}

/// Particle-level checks of group 3: codes 35 and 34 on all IK points, then the assembly-mode
/// search (docs/model.md §2.3), whose discovery failure is `ref_ik_all_singular` or `ref_ik_failed` at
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

/// Per-mode checks of group 3 at the IK points, codes 33 … 23 (docs/model.md §5.2); fills the values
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
    let ratio = tracks.iter().map(|&t| ws.tracks[t].span_ratio).fold(f64::NEG_INFINITY, max_propagating_nan);
    v.joint_range_ratio = ratio;
    if !(ratio <= 1.0) {
        return Err(Penalty::ref_joint_range(ratio));
    }
    // 26: assembly-mode filter.
    if mode.n_mismatch > 0 {
        return Err(Penalty::ref_assembly_mode(mode.n_mismatch));
    }
    // 25, 24, 23: self-collision, installation space, obstacles at the points, each table filled
    // when the first mode reaches its check.
    let GeometryChecks { collide, install, obstacles } = GeometryChecks::of(pt.task.options(), &ws.spaces);
    let n_pairs = ws.collision.n_pairs();
    let penalties = [Penalty::ref_self_collision, Penalty::ref_installation_space, Penalty::ref_obstacle];
    if collide {
        prepare_collision(pt, ws);
        let measure = mode_collision(ws, mode);
        geometry_verdict(v, Some(&measure), n_pairs, None, None, penalties, numeric())?;
    }
    if install {
        prepare_installation(pt, ws);
        let excess = mode_excess(ws, mode);
        geometry_verdict(v, None, n_pairs, Some(excess), None, penalties, numeric())?;
    }
    if obstacles {
        prepare_obstacles(pt, ws);
        let depth = mode_depth(ws, mode);
        geometry_verdict(v, None, n_pairs, None, Some(depth), penalties, numeric())?;
    }
    Ok(())
}

/// `cond(J_qa_x)` and the position error of `tracks` at the IK points (docs/model.md §2.5): the number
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
        pe_max = max_propagating_nan(pe_max, pe);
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
        cond_max = max_propagating_nan(cond_max, cond);
    }
    (n_act, n_cond, cond_max, pe_max)
}

/// Self-collision measure of `mode` over the IK points, composed from the per-slot tables of
/// [`RefGeometry`]: per point the smallest distance over the mode's slots and, if it is negative,
/// the penetration terms of the mode's colliding pairs in pair order (the same measure as
/// evaluating each configuration with [`crate::collision::CollisionModel::self_collision`]).
fn mode_collision(ws: &Workspace, mode: &AssemblyMode) -> CollisionMeasure {
    let cache = &ws.ref_geometry;
    let slots = RefGeometry::mode_slots(&mode.branches);
    let mut active = [false; RefGeometry::SLOTS];
    for &s in &slots {
        active[s] = true;
    }
    let mut measure = CollisionMeasure::new();
    for k in 0..ws.assembly.n_points() {
        let groups = &cache.group_distance[k * RefGeometry::SLOTS..(k + 1) * RefGeometry::SLOTS];
        let (mut min_distance, mut finite) = (f64::INFINITY, true);
        for &s in &slots {
            let g = groups[s];
            if g.min < min_distance {
                min_distance = g.min;
            }
            finite &= g.finite;
        }
        let mut penetration = 0.0;
        if min_distance < 0.0 {
            let colliding = &cache.colliding[cache.colliding_start[k]..cache.colliding_start[k + 1]];
            for &(slot, term) in colliding {
                if active[usize::from(slot)] {
                    penetration += term;
                }
            }
        }
        measure.add_parts(penetration, min_distance < 0.0, min_distance, finite);
    }
    measure
}

/// Installation excess of `mode` over the IK points from the per-track tables (the value of
/// [`super::geometry::installation_excess`] over the mode's configurations).
fn mode_excess(ws: &Workspace, mode: &AssemblyMode) -> f64 {
    mode_max(ws, mode, &ws.ref_geometry.base_excess, &ws.ref_geometry.leg_excess)
}

/// Obstacle depth of `mode` over the IK points from the per-track tables (the value of
/// [`super::geometry::obstacle_depth`] over the mode's configurations).
fn mode_depth(ws: &Workspace, mode: &AssemblyMode) -> f64 {
    mode_max(ws, mode, &ws.ref_geometry.other_depth, &ws.ref_geometry.leg_depth)
}

/// Maximum (NaN propagating, from 0) over the IK points `k` of `shared[k]` and of
/// `per_track[k · MAX_TRACKS + t]` for the tracks `t` of `mode`.
fn mode_max(ws: &Workspace, mode: &AssemblyMode, shared: &[f64], per_track: &[f64]) -> f64 {
    let tracks = mode.tracks();
    let mut value = 0.0_f64;
    for k in 0..ws.assembly.n_points() {
        value = max_propagating_nan(value, shared[k]);
        for &t in &tracks {
            value = max_propagating_nan(value, per_track[k * MAX_TRACKS + t]);
        }
    }
    value
}

/// Fills [`TrackData`] of track `t` (leg `leg`, 0-based) once per particle: per IK point the
/// leg-singularity flag (`cond(Φ_q,i)` above the limit, exact: the Frobenius bound
/// `‖Φ‖_F‖Φ⁻¹‖_F ≥ cond₂` decides when it is within the limit, else the SVD) and the leg's row of
/// `J_qa_x` (row 1 of `−Φ_q,i⁻¹Φ_x,i`, docs/model.md §2.5); and the largest circular joint span over the
/// points relative to the allowed span of its kind (docs/model.md §4.3).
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
        worst = max_propagating_nan(worst, circular_span(&mut angles[..n]) / allowed);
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

/// Per leg and branch: whether a complete mode uses the track (only those reach the geometry
/// checks).
fn used_tracks(assembly: &AssemblyWorkspace) -> [[bool; MAX_BRANCHES]; 6] {
    let mut used = [[false; MAX_BRANCHES]; 6];
    for mode in assembly.modes().iter().filter(|m| m.is_complete()) {
        for (leg, &b) in mode.branches.iter().enumerate() {
            used[leg][usize::from(b)] = true;
        }
    }
    used
}

/// The configurations at IK point `k`: `points[b]` has every leg on branch b (on its only branch
/// if it has one; only `A_i` for a leg without frames there) and the platform at `pose`.
fn branch_points(
    robot: &Robot,
    assembly: &AssemblyWorkspace,
    pose: &Pose,
    k: usize,
    points: &mut [CollisionPoints; MAX_BRANCHES],
) {
    let t_0_p = robot.platform_pose(pose);
    for (b, pts) in points.iter_mut().enumerate() {
        for leg in 0..6 {
            let branches = (0..MAX_BRANCHES).filter(|&b| assembly.track(track_id(leg, b)).is_some()).count();
            let t = track_id(leg, b.min(branches.max(1) - 1));
            match assembly.track(t).and_then(|tr| tr.frames(k)) {
                Some(f) => pts.set_leg(robot, leg, f),
                None => pts.pos[CollisionPoints::leg(leg, 0)] = robot.base_frames[leg].pos,
            }
        }
        pts.set_platform(robot, &t_0_p);
    }
}

/// Fills the self-collision tables of [`RefGeometry`] for the current particle (once, when the
/// first mode reaches code 25): per point and slot the smallest pair distance, and the colliding
/// pairs. Only branch combinations of complete modes are evaluated, and within a slot a pair is
/// skipped when its bounding spheres prove it neither collides nor lowers the slot's minimum
/// ([`AxisSphere::pair_beyond`]), which leaves both exact.
fn prepare_collision(pt: &Particle<'_>, ws: &mut Workspace) {
    if ws.ref_geometry.collision_ready {
        return;
    }
    let used = used_tracks(&ws.assembly);
    let serves = |l: u8, b: usize| if l == NOT_A_LEG { b == 0 } else { used[usize::from(l)][b] };
    let model = &ws.collision;
    let cache = &mut ws.ref_geometry;
    let (pairs, bodies) = (model.pairs(), model.bodies());
    cache.pair_legs.clear();
    cache.pair_legs.extend(pairs.iter().map(|p| {
        [body_leg(&bodies[usize::from(p.first)].kind), body_leg(&bodies[usize::from(p.second)].kind)]
    }));
    cache.colliding.clear();
    let mut points = [CollisionPoints::default(); MAX_BRANCHES];
    let mut spheres = [[AxisSphere::default(); MAX_BODIES]; MAX_BRANCHES];
    let n = ws.assembly.n_points();
    for k in 0..n {
        branch_points(&pt.robot, &ws.assembly, &ws.ik_poses[k], k, &mut points);
        for (s, pts) in spheres.iter_mut().zip(&points) {
            model.axis_spheres(pts, s);
        }
        let groups = &mut cache.group_distance[k * RefGeometry::SLOTS..(k + 1) * RefGeometry::SLOTS];
        groups.fill(GroupDistance::EMPTY);
        cache.colliding_start[k] = cache.colliding.len();
        for (j, pair) in pairs.iter().enumerate() {
            let legs = cache.pair_legs[j];
            let (i1, i2) = (usize::from(pair.first), usize::from(pair.second));
            for b1 in (0..MAX_BRANCHES).filter(|&b| serves(legs[0], b)) {
                for b2 in (0..MAX_BRANCHES).filter(|&b| serves(legs[1], b)) {
                    if legs[0] == legs[1] && b1 != b2 {
                        continue;
                    }
                    let slot = RefGeometry::slot(legs, [b1 as u8, b2 as u8]);
                    let group = &mut groups[slot];
                    if spheres[b1][i1].pair_beyond(&spheres[b2][i2], pair.radius_sum, group.min) {
                        continue;
                    }
                    let (p1, q1) = bodies[i1].axis(&points[b1]);
                    let (p2, q2) = bodies[i2].axis(&points[b2]);
                    let d = distance_segment_segment(p1, q1, p2, q2) - pair.radius_sum;
                    if d < 0.0 {
                        cache.colliding.push((slot as u8, d / -pair.radius_sum));
                    }
                    if d < group.min {
                        group.min = d;
                    }
                    group.finite &= !d.is_nan();
                }
            }
        }
    }
    cache.colliding_start[n] = cache.colliding.len();
    cache.collision_ready = true;
}

/// Fills the installation-space tables of [`RefGeometry`] (once, when the first mode reaches
/// code 24): per point the base excess and per used track the excess of its leg bodies.
fn prepare_installation(pt: &Particle<'_>, ws: &mut Workspace) {
    if ws.ref_geometry.installation_ready {
        return;
    }
    let used = used_tracks(&ws.assembly);
    let options = pt.task.options();
    let cache = &mut ws.ref_geometry;
    let mut points = [CollisionPoints::default(); MAX_BRANCHES];
    for k in 0..ws.assembly.n_points() {
        branch_points(&pt.robot, &ws.assembly, &ws.ik_poses[k], k, &mut points);
        cache.base_excess[k] = installation_base_excess(&ws.spaces, &points[0]);
        for (leg, used) in used.iter().enumerate() {
            for b in (0..MAX_BRANCHES).filter(|&b| used[b]) {
                cache.leg_excess[k * MAX_TRACKS + track_id(leg, b)] =
                    installation_leg_excess(&ws.spaces, &pt.robot, &points[b], leg, options);
            }
        }
    }
    cache.installation_ready = true;
}

/// Fills the obstacle tables of [`RefGeometry`] (once, when the first mode reaches code 23): per
/// point the depth of the base and platform bodies and per used track that of its leg bodies.
fn prepare_obstacles(pt: &Particle<'_>, ws: &mut Workspace) {
    if ws.ref_geometry.obstacles_ready {
        return;
    }
    let used = used_tracks(&ws.assembly);
    let model = &ws.collision;
    let cache = &mut ws.ref_geometry;
    let mut points = [CollisionPoints::default(); MAX_BRANCHES];
    for k in 0..ws.assembly.n_points() {
        branch_points(&pt.robot, &ws.assembly, &ws.ik_poses[k], k, &mut points);
        cache.other_depth[k] = bodies_depth(&ws.spaces, model, &points[0], |b| body_leg(b) == NOT_A_LEG);
        for (leg, used) in used.iter().enumerate() {
            for b in (0..MAX_BRANCHES).filter(|&b| used[b]) {
                cache.leg_depth[k * MAX_TRACKS + track_id(leg, b)] =
                    bodies_depth(&ws.spaces, model, &points[b], |kind| usize::from(body_leg(kind)) == leg);
            }
        }
    }
    cache.obstacles_ready = true;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluation::geometry::{installation_excess, obstacle_depth};
    use crate::evaluation::testing::{VALID, biased_particle, particle_with_modes};
    use crate::math::SplitMix64;
    use crate::task::hrc::hrc_definition;
    use crate::task::{Shape, Sphere, Task};

    /// The HRC task with an obstacle among the legs (exercises the obstacle tables).
    fn obstacle_model(structure: &str) -> Model {
        let mut def = hrc_definition();
        def.obstacles.push(Shape::Sphere(Sphere::new(Vector3::new(0.25, 0.0, 1.9), 0.25).unwrap()));
        Model::compile(structure, Task::new(def).unwrap(), "test").unwrap()
    }

    /// Composes every complete mode of `particles` from the tables and compares with the direct
    /// evaluation of each configuration; returns (modes checked, colliding, penetrating).
    fn check_composed_modes(model: &Model, particles: &[Vec<f64>]) -> (usize, usize, usize) {
        let mut ws = Workspace::new(model);
        let (mut checked_modes, mut colliding, mut penetrating) = (0, 0, 0);
        for p in particles {
            let Some(pt) = particle_with_modes(model, p, &mut ws) else { continue };
            prepare_collision(&pt, &mut ws);
            prepare_installation(&pt, &mut ws);
            prepare_obstacles(&pt, &mut ws);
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
                let (measure, excess, depth) =
                    (mode_collision(&ws, &mode), mode_excess(&ws, &mode), mode_depth(&ws, &mode));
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
                    pes.push(
                        j.try_inverse().map_or(f64::INFINITY, |inv| position_error(&inv)) * pt.encoder_scale,
                    );
                }
                assert_eq!(measure, direct, "{p:?} mode {}", mode.index);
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
        (checked_modes, colliding, penetrating)
    }

    /// The per-slot and per-track tables give bitwise the same measures as evaluating every
    /// configuration of every mode, and the bounded SVD scheme the exact largest condition number.
    #[test]
    fn composed_mode_checks_equal_direct_evaluation() {
        let model = obstacle_model("6-RUS:G6P4");
        let mut rng = SplitMix64::new(11);
        let mut particles: Vec<Vec<f64>> = VALID.iter().map(|p| p.to_vec()).collect();
        particles.extend((0..40).map(|_| biased_particle(&mut rng)));
        let (checked_modes, colliding, penetrating) = check_composed_modes(&model, &particles);
        assert!(checked_modes >= 64, "{checked_modes} modes");
        assert!(colliding > 0 && colliding < checked_modes, "{colliding} of {checked_modes} collide");
        assert!(penetrating > 0, "the obstacle is hit");
    }

    /// The same on chains with three capsules per leg (intra-leg pairs) and two branches on
    /// several legs, particles near the committed valid ones.
    #[test]
    fn composed_mode_checks_on_other_chains() {
        let mut rng = SplitMix64::new(5);
        for set in crate::fixtures::valid::VALID.iter().filter(|s| !s.structure.starts_with("6-RUS")) {
            let model = obstacle_model(set.structure);
            let params = model.layout().parameters();
            let particles: Vec<Vec<f64>> = (0..12)
                .map(|n| {
                    let base = set.particles[n % set.particles.len()];
                    let step = if n < set.particles.len() { 0.0 } else { 0.05 };
                    params
                        .iter()
                        .zip(base)
                        .map(|(i, &x)| {
                            let d = step * (i.upper - i.lower);
                            (x + rng.uniform(-d, d)).clamp(i.lower, i.upper)
                        })
                        .collect()
                })
                .collect();
            let (checked_modes, colliding, _) = check_composed_modes(&model, &particles);
            assert!(checked_modes >= 2, "{}: {checked_modes} modes", set.structure);
            assert!(colliding < checked_modes, "{}", set.structure);
        }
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
    }
}
