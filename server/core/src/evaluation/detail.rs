//! Per-sample detail of the chosen assembly mode (SPEC.md §5.7; INTERFACES.md §3 `--detail`),
//! recomputed on request by [`super::evaluate_detail`] instead of being stored for every mode.

use super::pipeline::{ModeRecord, Particle};
use super::post::sample_dynamics;
use super::stage::Stage;
use super::trajectory::{follow, sample_motion, store_points};
use super::workspace::Workspace;
use crate::dynamics::{LegState, RobotInertia};
use crate::kinematics::assembly::AssemblyMode;
use crate::kinematics::{LegFrames, PkmJacobians, leg_fk};

/// One sample of the chosen mode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetailSample {
    /// Time `t = k·Ts` of the trajectory sample (s); NaN for a points-only task, whose samples
    /// are the IK points at rest.
    pub t: f64,
    /// End-effector pose vector `x = [r_0_E; φ]` of SPEC.md §0.2: E position in frame 0 (m) and
    /// the XYZ Euler angles of `R_0_E` (rad).
    pub x: [f64; 6],
    /// Joint angles `[leg][joint]` (rad, unwrapped).
    pub q: [[f64; 6]; 6],
    /// Actuator torques (Nm) with the final link section; NaN where the dynamics failed.
    pub tau: [f64; 6],
}

/// The detail of one particle: the samples its chosen mode reached (empty if the mode stopped
/// before the trajectory).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Detail {
    /// Samples in time order.
    pub samples: Vec<DetailSample>,
}

/// Whether a mode that ended with `record.penalty` got past the reference-point group.
fn reached_trajectory(record: &ModeRecord) -> bool {
    let stage = record.penalty.stage();
    match stage {
        Stage::NumericError => record.penalty.value() <= 1e9,
        _ => stage.code() <= Stage::TrajIkFailed.code(),
    }
}

/// Recomputes the samples of `mode` (trajectory IK up to its first event, or the IK points of a
/// points-only task) and their actuator torques with the mode's final link section.
pub(super) fn mode_detail(
    pt: &Particle<'_>,
    ws: &mut Workspace,
    mode: &AssemblyMode,
    record: &ModeRecord,
) -> Detail {
    if !reached_trajectory(record) {
        return Detail::default();
    }
    // A trajectory event ends the samples early; the samples before it are kept.
    let _ =
        if pt.task.is_points_only() { store_points(pt, ws, mode) } else { follow(pt, ws, mode).map(|_| ()) };
    let inertia = match record.values.section {
        Some(s) => RobotInertia::with_tube(&pt.robot, &pt.inertial, &s.coefficients(pt.inertial.density)),
        None => pt.inertia,
    };
    let times = pt.task.trajectory().map(|t| t.samples());
    let mut frames = [LegFrames::default(); 6];
    let mut samples = Vec::with_capacity(ws.samples.len);
    for k in 0..ws.samples.len {
        let ee = sample_motion(pt, ws, k);
        let q = ws.samples.q[k];
        for i in 0..6 {
            leg_fk(&pt.robot.legs[i], &q[i], &mut frames[i]);
        }
        let states: [LegState; 6] =
            std::array::from_fn(|i| LegState { q: q[i], qd: ws.samples.qd[k][i], qdd: ws.samples.qdd[k][i] });
        let tau = PkmJacobians::new(&pt.robot, &ee.x, &frames)
            .ok()
            .and_then(|jac| sample_dynamics(pt, &inertia, &jac, &ee, &states))
            .map_or([f64::NAN; 6], |d| std::array::from_fn(|j| d.tau_a[j]));
        let t = times.map_or(f64::NAN, |s| s[k].t);
        samples.push(DetailSample { t, x: ee.x, q, tau });
    }
    Detail { samples }
}
