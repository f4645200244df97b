//! Per-sample detail of the chosen assembly mode (docs/model.md §5.7; docs/interfaces.md §3 `--detail`),
//! recomputed on request by [`super::evaluate_detail`] instead of being stored for every mode.

use super::particle::{ModeRecord, Particle};
use super::samples::{sample_dynamics, sample_motion};
use super::stage::Stage;
use super::trajectory::{follow, store_points};
use super::workspace::Workspace;
use crate::dynamics::RobotInertia;
use crate::kinematics::assembly::AssemblyMode;

/// One sample of the chosen mode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetailSample {
    /// Time `t = k·Ts` of the trajectory sample (s); NaN for a points-only task, whose samples
    /// are the IK points at rest.
    pub t: f64,
    /// End-effector pose vector `x = [r_0_E; φ]` of docs/model.md §0.2: E position in frame 0 (m) and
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
    let mut samples = Vec::with_capacity(ws.samples.len);
    for k in 0..ws.samples.len {
        let ee = sample_motion(pt, ws, k);
        let states = ws.samples.states(k);
        let tau = ws.samples.jac[k]
            .as_ref()
            .and_then(|jac| sample_dynamics(pt, &inertia, jac, &ee, &states))
            .map_or([f64::NAN; 6], |d| std::array::from_fn(|j| d.tau_a[j]));
        let t = times.map_or(f64::NAN, |s| s[k].t);
        samples.push(DetailSample { t, x: ee.x, q: ws.samples.q[k], tau });
    }
    Detail { samples }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluation::stage::{NumericErrorGroup, Penalty};
    use crate::evaluation::testing::{VALID, chosen_mode, hrc_model, mode_after_trajectory};

    fn record(penalty: Penalty) -> ModeRecord {
        ModeRecord { index: 0, penalty, values: crate::evaluation::particle::ModeValues::new() }
    }

    #[test]
    fn only_modes_past_the_reference_points_have_samples() {
        let past = [
            Penalty::valid(1.0),
            Penalty::traj_ik_failed(3, 10),
            Penalty::numeric_error(NumericErrorGroup::Trajectory),
            Penalty::numeric_error(NumericErrorGroup::PostTrajectory),
        ];
        for p in past {
            assert!(reached_trajectory(&record(p)), "{}", p.stage());
        }
        let before = [
            Penalty::ref_condition(1, 4),
            Penalty::ref_ik_all_singular(),
            Penalty::numeric_error(NumericErrorGroup::ReferencePoints),
        ];
        for p in before {
            assert!(!reached_trajectory(&record(p)), "{}", p.stage());
        }
    }

    /// One detail row per trajectory sample, at `t = k·Ts`, with the stored joint angles and
    /// finite torques; a mode that stopped before the trajectory has none.
    #[test]
    fn detail_rows_follow_the_samples() {
        let model = hrc_model();
        let index = chosen_mode(&model, &VALID[0]);
        let mut m = mode_after_trajectory(&model, &VALID[0], index).expect("mode passes groups 3-4");
        let q = m.ws.samples.q.clone();
        let valid = record(Penalty::valid(1.0));
        let detail = mode_detail(&m.pt, &mut m.ws, &m.mode, &valid);
        let n = model.task().trajectory().unwrap().len();
        assert_eq!(detail.samples.len(), n);
        let ts = m.pt.ts();
        for (k, s) in detail.samples.iter().enumerate() {
            assert!((s.t - k as f64 * ts).abs() < 1e-9, "{} at {k}", s.t);
            assert_eq!(s.q, q[k]);
            assert!(s.tau.iter().all(|t| t.is_finite()));
        }
        let stopped = record(Penalty::ref_condition(1, 4));
        assert!(mode_detail(&m.pt, &mut m.ws, &m.mode, &stopped).samples.is_empty());
    }
}
