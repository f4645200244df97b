//! Group 4 of the pipeline (docs/model.md §5.1): the trajectory of one surviving mode.
//!
//! 1. Trajectory IK with per-sample monitoring of codes 22, 21, 20, 19, 14: the first sample with
//!    an event decides, on the same sample the most severe event (§2.4).
//! 2. From the stored joint arrays: codes 18 (inactive joint), 17 (joint range max − min), 16
//!    (joint velocity), 15 (joint acceleration).
//! 3. Collision work over all samples: codes 13 (self-collision), 12 (installation space),
//!    11 (obstacles).
//!
//! Points-only tasks have no trajectory IK: the "trajectory" is the IK point list at rest
//! (§2.4 last paragraph), so step 1 and the inactive-joint check do not apply.

use nalgebra::Vector6;

use super::geometry::{GeometryChecks, geometry_verdict, installation_excess, obstacle_depth};
use super::particle::{ModeValues, Particle};
use super::samples::sample_geometry;
use super::stage::{NumericErrorGroup, Penalty};
use super::workspace::{TrajectoryFrame, Workspace};
use crate::collision::{CollisionMeasure, CollisionPoints};
use crate::kinematics::assembly::AssemblyMode;
use crate::kinematics::{
    FrameMotion, LegFrames, PkmJacobians, TrajEvent, TrajEvents, leg_fk, max_actuation_cond,
};
use crate::math::fold::{max_ignoring_nan, max_propagating_nan};
use crate::task::limits::INACTIVE_JOINT_TOLERANCE;

/// The numeric error of this group (penalty 1e9).
fn numeric() -> Penalty {
    Penalty::numeric_error(NumericErrorGroup::Trajectory)
}

/// Group 4 for `mode`: fills `ws.samples` and the values reached in `v`.
pub(super) fn mode_trajectory(
    pt: &Particle<'_>,
    ws: &mut Workspace,
    mode: &AssemblyMode,
    v: &mut ModeValues,
) -> Result<(), Penalty> {
    if pt.task.is_points_only() {
        store_points(pt, ws, mode)?;
        v.sample_cond_max = v.cond_max;
        v.sample_position_error_max = v.position_error_max;
    } else {
        let (cond, pe) = follow(pt, ws, mode)?;
        v.sample_cond_max = cond;
        v.sample_position_error_max = pe;
    }
    joint_checks(pt, ws, v)?;
    geometry_checks(pt, ws, v)
}

/// Transforms the task trajectory into frame 0 once per particle (docs/model.md §4.1 last bullet);
/// the Euler angles of each sample are unwrapped next to the previous sample's.
fn prepare_frame(pt: &Particle<'_>, ws: &mut Workspace) -> Result<(), Penalty> {
    match ws.trajectory_frame {
        TrajectoryFrame::Ready => return Ok(()),
        TrajectoryFrame::Failed => return Err(numeric()),
        TrajectoryFrame::Pending => {}
    }
    let Some(traj) = pt.task.trajectory() else { return Err(numeric()) };
    ws.trajectory_frame = TrajectoryFrame::Failed;
    for (k, s) in traj.samples().iter().enumerate() {
        let world = FrameMotion { x: s.x, xd: s.xd, xdd: s.xdd };
        let near = if k == 0 { None } else { Some(ws.trajectory[k - 1].x) };
        ws.trajectory[k] = pt.world_to_base.motion(&world, near.as_ref()).ok_or_else(numeric)?;
    }
    ws.trajectory_frame = TrajectoryFrame::Ready;
    Ok(())
}

/// Trajectory IK of `mode` from its solution at the first key pose (docs/model.md §2.4), storing the
/// joint states of every sample before the first event. Returns `max_k cond(J_qa_x)` and the
/// largest position error over the samples; the first event is its penalty (codes 22, 21, 20,
/// 19, 14, or `numeric_error`).
pub(super) fn follow(
    pt: &Particle<'_>,
    ws: &mut Workspace,
    mode: &AssemblyMode,
) -> Result<(f64, f64), Penalty> {
    prepare_frame(pt, ws)?;
    ws.samples.len = 0;
    let n = ws.trajectory.len();
    let first_key = pt.task.reference_points().len();
    let q0 = ws.assembly.mode_q(mode, first_key).ok_or_else(numeric)?;
    let ts = pt.ts();
    let mut pe_max = f64::NEG_INFINITY;
    for k in 0..n {
        let state = &mut ws.ik_state;
        let events = if k == 0 {
            state.start(&pt.robot, &ws.trajectory[0], &q0, &pt.traj_limits)
        } else {
            state.step(&pt.robot, &ws.trajectory[k], ts, &pt.traj_limits)
        };
        if let Some(penalty) = event_penalty(events, k, n) {
            return Err(penalty);
        }
        let Some(jac) = state.jac.as_ref() else { return Err(numeric()) };
        pe_max = max_propagating_nan(pe_max, jac.position_error() * pt.encoder_scale);
        let s = &mut ws.samples;
        s.q[k] = state.q;
        for i in 0..6 {
            s.qd[k][i] = vector_array(&state.motion[i].qd);
            s.qdd[k][i] = vector_array(&state.motion[i].qdd);
        }
        s.frames[k] = state.frames;
        // Moved, not copied: the next step forms its own Jacobians and needs only q, q̇, q̈.
        s.jac[k] = state.jac.take();
        s.cond_bound[k] = state.cond;
        s.len = k + 1;
    }
    let s = &ws.samples;
    let cond_max = max_actuation_cond(
        n,
        |k| s.cond_bound[k],
        |k| s.jac[k].as_ref().map_or(f64::NAN, PkmJacobians::cond),
    );
    if cond_max.is_nan() || pe_max.is_nan() {
        return Err(numeric());
    }
    Ok((cond_max, pe_max))
}

/// The penalty of the most severe event of sample `k` of `n` (docs/model.md §5.2 codes 22, 21, 20, 19,
/// 14), `None` without events.
fn event_penalty(events: TrajEvents, k: usize, n: usize) -> Option<Penalty> {
    Some(match events.most_severe()? {
        TrajEvent::NumericError => numeric(),
        TrajEvent::IkFailed => Penalty::traj_ik_failed(k, n),
        TrajEvent::ActuationSingularity => Penalty::traj_actuation_singularity(k, n),
        TrajEvent::IkSingularity => Penalty::traj_ik_singularity(),
        TrajEvent::LegSingularity => Penalty::traj_leg_singularity(k, n),
        TrajEvent::ConfigurationJump => Penalty::traj_configuration_jump(k, n),
    })
}

#[inline]
fn vector_array(v: &Vector6<f64>) -> [f64; 6] {
    std::array::from_fn(|j| v[j])
}

/// Points-only task: the mode's solutions at the IK points, at rest, with their frames and
/// Jacobians.
pub(super) fn store_points(
    pt: &Particle<'_>,
    ws: &mut Workspace,
    mode: &AssemblyMode,
) -> Result<(), Penalty> {
    let n = pt.n_samples();
    let s = &mut ws.samples;
    for k in 0..n {
        s.q[k] = ws.assembly.mode_q(mode, k).ok_or_else(numeric)?;
        s.qd[k] = [[0.0; 6]; 6];
        s.qdd[k] = [[0.0; 6]; 6];
        for i in 0..6 {
            leg_fk(&pt.robot.legs[i], &s.q[k][i], &mut s.frames[k][i]);
        }
        s.jac[k] = PkmJacobians::new(&pt.robot, &ws.ik_x[k], &s.frames[k]).ok();
    }
    ws.samples.len = n;
    Ok(())
}

/// Codes 18 … 15 from the stored joint arrays (docs/model.md §4.3): a joint constant over the
/// trajectory (option, not for points-only tasks), joint spans max − min against the allowed span
/// of the joint kind, joint velocities and accelerations against their limits.
fn joint_checks(pt: &Particle<'_>, ws: &Workspace, v: &mut ModeValues) -> Result<(), Penalty> {
    let limits = pt.task.limits();
    let s = &ws.samples;
    let (mut lo, mut hi) = ([[f64::INFINITY; 6]; 6], [[f64::NEG_INFINITY; 6]; 6]);
    let (mut velocity, mut acceleration) = (0.0_f64, 0.0_f64);
    for k in 0..s.len {
        for i in 0..6 {
            for j in 0..6 {
                let q = s.q[k][i][j];
                lo[i][j] = lo[i][j].min(q);
                hi[i][j] = hi[i][j].max(q);
                let kind = pt.kinds[j];
                velocity =
                    max_propagating_nan(velocity, s.qd[k][i][j].abs() / limits.joint_velocity.for_kind(kind));
                acceleration = max_propagating_nan(
                    acceleration,
                    s.qdd[k][i][j].abs() / limits.joint_acceleration.for_kind(kind),
                );
            }
        }
    }
    if velocity.is_nan() || acceleration.is_nan() {
        return Err(numeric());
    }
    let span = |i: usize, j: usize| hi[i][j] - lo[i][j];
    if limits.inactive_joint
        && !pt.task.is_points_only()
        && (0..6).any(|i| (0..6).any(|j| !(span(i, j) >= INACTIVE_JOINT_TOLERANCE)))
    {
        return Err(Penalty::traj_inactive_joint());
    }
    let (mut ratio, mut critical) = (0.0_f64, 0.0_f64);
    for j in 0..6 {
        let allowed = limits.joint_span.for_kind(pt.kinds[j]);
        if !allowed.is_finite() {
            continue;
        }
        for i in 0..6 {
            let r = span(i, j) / allowed;
            if r > ratio {
                ratio = r;
                critical = span(i, j);
            }
        }
    }
    v.traj_span_ratio = ratio;
    v.traj_span_critical = critical;
    v.joint_range_ratio = max_ignoring_nan(v.joint_range_ratio, ratio);
    if ratio > 1.0 {
        return Err(Penalty::traj_joint_range(ratio));
    }
    v.velocity_ratio = velocity;
    if velocity > 1.0 {
        return Err(Penalty::traj_joint_velocity(velocity));
    }
    v.acceleration_ratio = acceleration;
    if acceleration > 1.0 {
        return Err(Penalty::traj_joint_acceleration(acceleration));
    }
    Ok(())
}

/// Codes 13, 12, 11 over all stored samples (docs/model.md §6.3, §4.2).
fn geometry_checks(pt: &Particle<'_>, ws: &Workspace, v: &mut ModeValues) -> Result<(), Penalty> {
    let options = pt.task.options();
    let GeometryChecks { collide, install, obstacles } = GeometryChecks::of(options, &ws.spaces);
    if !(collide || install || obstacles) {
        return Ok(());
    }
    let mut measure = CollisionMeasure::new();
    let (mut excess, mut depth) = (0.0_f64, 0.0_f64);
    let mut frames = [LegFrames::default(); 6];
    let mut points = CollisionPoints::default();
    for k in 0..ws.samples.len {
        sample_geometry(pt, ws, k, &mut frames, &mut points);
        if collide {
            measure.add(&ws.collision.self_collision(&points));
        }
        if install {
            excess =
                max_propagating_nan(excess, installation_excess(&ws.spaces, &pt.robot, &points, options));
        }
        if obstacles {
            depth = max_propagating_nan(depth, obstacle_depth(&ws.spaces, &ws.collision, &points));
        }
    }
    geometry_verdict(
        v,
        collide.then_some(&measure),
        ws.collision.n_pairs(),
        install.then_some(excess),
        obstacles.then_some(depth),
        [Penalty::traj_self_collision, Penalty::traj_installation_space, Penalty::traj_obstacle],
        numeric(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluation::stage::Stage;
    use crate::evaluation::testing::{
        VALID, chosen_mode, custom_model, hrc_model, mode_after_trajectory, particle_with_modes,
    };

    /// A valid particle's chosen mode: every trajectory sample stored with finite joint states,
    /// the sample values reached and within their limits.
    #[test]
    fn valid_mode_stores_every_sample() {
        let model = hrc_model();
        let n = model.task().trajectory().unwrap().len();
        let index = chosen_mode(&model, &VALID[0]);
        let m = mode_after_trajectory(&model, &VALID[0], index).expect("mode passes groups 3-4");
        let s = &m.ws.samples;
        assert_eq!(s.len, n);
        let joints = s.q[..n].iter().chain(&s.qd[..n]).chain(&s.qdd[..n]);
        assert!(joints.flatten().flatten().all(|x| x.is_finite()));
        let v = &m.values;
        assert!(v.sample_cond_max >= 1.0 && v.sample_cond_max.is_finite(), "{}", v.sample_cond_max);
        assert!(v.sample_position_error_max > 0.0 && v.sample_position_error_max.is_finite());
        assert!(v.traj_span_ratio > 0.0 && v.traj_span_ratio <= 1.0 && v.traj_span_critical > 0.0);
        assert!(v.velocity_ratio <= 1.0 && v.acceleration_ratio <= 1.0);
        assert!(v.joint_range_ratio >= v.traj_span_ratio);
    }

    /// The stored frames and Jacobians of every sample are bit for bit those of the stored joint
    /// angles at the sample's pose (what a later pass would recompute), and the condition maximum
    /// equals an SVD at every sample.
    #[test]
    fn stored_kinematics_equal_the_direct_computation() {
        let model = hrc_model();
        let index = chosen_mode(&model, &VALID[0]);
        let m = mode_after_trajectory(&model, &VALID[0], index).expect("mode passes groups 3-4");
        let s = &m.ws.samples;
        let mut cond_max = f64::NEG_INFINITY;
        for k in 0..s.len {
            let mut frames = [LegFrames::default(); 6];
            for i in 0..6 {
                leg_fk(&m.pt.robot.legs[i], &s.q[k][i], &mut frames[i]);
            }
            assert_eq!(frames, s.frames[k], "sample {k}");
            let direct = PkmJacobians::new(&m.pt.robot, &m.ws.trajectory[k].x, &frames).unwrap();
            let stored = s.jac[k].as_ref().unwrap();
            assert_eq!((direct.phi_q, direct.j_qx), (stored.phi_q, stored.j_qx), "sample {k}");
            assert_eq!((direct.j_qa_x, direct.j_x_qa), (stored.j_qa_x, stored.j_x_qa), "sample {k}");
            for i in 0..6 {
                assert_eq!(direct.lu[i].u(), stored.lu[i].u());
            }
            let cond = direct.cond();
            assert!(s.cond_bound[k] >= cond);
            cond_max = cond_max.max(cond);
        }
        assert_eq!(m.values.sample_cond_max.to_bits(), cond_max.to_bits());
    }

    /// A points-only task stores the IK points at rest with their frames and Jacobians.
    #[test]
    fn points_only_samples_have_frames_and_jacobians() {
        let model = custom_model(|d| d.trajectory = None);
        let mut ws = Workspace::new(&model);
        let pt = particle_with_modes(&model, &VALID[0], &mut ws).expect("modes");
        let mode = ws.assembly.modes()[0];
        store_points(&pt, &mut ws, &mode).unwrap();
        let s = &ws.samples;
        assert_eq!(s.len, pt.n_samples());
        for k in 0..s.len {
            let jac = s.jac[k].as_ref().expect("regular IK point");
            let direct = PkmJacobians::new(&pt.robot, &ws.ik_x[k], &s.frames[k]).unwrap();
            assert_eq!(jac.j_qx, direct.j_qx);
            assert_eq!(s.qd[k], [[0.0; 6]; 6]);
        }
    }

    /// A configuration-jump limit no step can meet ends the mode at sample 1 with the samples
    /// before the event stored.
    #[test]
    fn first_event_ends_the_mode_and_keeps_earlier_samples() {
        let model = custom_model(|d| d.limits.configuration_jump = 1e-12);
        let n = model.task().trajectory().unwrap().len();
        let mut ws = Workspace::new(&model);
        let pt = particle_with_modes(&model, &VALID[0], &mut ws).expect("modes");
        let index = chosen_mode(&hrc_model(), &VALID[0]);
        let mode = *ws.assembly.modes().iter().find(|m| m.index == usize::from(index)).unwrap();
        let mut v = ModeValues::new();
        crate::evaluation::reference::mode_checks(&pt, &mut ws, &mode, &mut v).unwrap();
        let e = mode_trajectory(&pt, &mut ws, &mode, &mut v).unwrap_err();
        assert_eq!(e, Penalty::traj_configuration_jump(1, n));
        assert_eq!(ws.samples.len, 1);
        assert!(v.sample_cond_max.is_nan() && v.traj_span_ratio.is_nan(), "nothing after the event");
    }

    #[test]
    fn most_severe_event_decides() {
        assert_eq!(event_penalty(TrajEvents::EMPTY, 3, 10), None);
        let mut events = TrajEvents::EMPTY;
        events.insert(TrajEvent::ConfigurationJump);
        assert_eq!(event_penalty(events, 3, 10), Some(Penalty::traj_configuration_jump(3, 10)));
        events.insert(TrajEvent::IkFailed);
        assert_eq!(event_penalty(events, 3, 10).map(|p| p.stage()), Some(Stage::TrajIkFailed));
        events.insert(TrajEvent::NumericError);
        assert_eq!(event_penalty(events, 3, 10), Some(numeric()));
    }
}
