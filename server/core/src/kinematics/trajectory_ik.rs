//! Trajectory inverse kinematics with per-sample monitoring (docs/model.md §2.4, §5.1 group 4).
//!
//! The caller owns a [`TrajIkState`] holding the latest sample and advances it one sample at a
//! time with [`TrajIkState::step`], feeding the end-effector motion of the sample in frame 0.
//! Each leg is solved by Newton from the second-order prediction
//! `q_pre = q_{k−1} + q̇_{k−1}Ts + ½q̈_{k−1}Ts²` (≤ 20 iterations), once more from `q_{k−1}`
//! (≤ 60 iterations) if that fails, without random restarts; then the Jacobians, joint rates and
//! accelerations of the sample are formed and the events of §2.4 steps 4–5 are detected. No
//! allocation; results are bitwise reproducible.
//!
//! Condition numbers are only needed against their limits: they are bounded by the Frobenius
//! condition number `κ_F = ‖A‖_F‖A⁻¹‖_F` (`cond₂ ≤ κ_F ≤ 6·cond₂`), and the SVD runs only when
//! `κ_F` exceeds the limit, so the decision is exactly `cond₂ > limit`. This holds for the leg
//! blocks and for `J_qa_x`, whose exact maximum over a trajectory needs the SVD only where the
//! bound exceeds the largest exact value ([`max_actuation_cond`]).

use nalgebra::{Matrix6, Vector6};

use super::jacobian::{JacobianError, PkmJacobians};
use super::leg_fk::{LegFrames, leg_fk};
use super::leg_ik::{LEG_IK_MAX_ITER, LegIkFailure, TRAJ_IK_MAX_ITER, leg_ik};
use super::motion::{FrameMotion, LegMotion, pkm_joint_motion};
use crate::math::fold::max_propagating_nan;
use crate::math::linalg::cond6;
use crate::math::{Pose, skew};
use crate::robot::Robot;

/// Iteration limit of the fallback start from `q_{k−1}` (docs/model.md §2.4 step 1).
pub const TRAJ_IK_FALLBACK_MAX_ITER: usize = LEG_IK_MAX_ITER;

/// Event limits of the trajectory IK (docs/model.md §2.4 steps 4–5, §4.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrajIkLimits {
    /// Largest `|q_k,j − q_pre,j|` (rad; default 5°) before `traj_configuration_jump`.
    pub max_jump: f64,
    /// Largest `cond(Φ_q,i)` (default 1e5) before `traj_ik_singularity`.
    pub ik_singularity: f64,
    /// Largest `cond(J_q,x leg rows)` (default 1e4) before `traj_leg_singularity`.
    pub leg_singularity: f64,
    /// Largest `cond(J_qa_x)` (default 1e12) before `traj_actuation_singularity`.
    pub actuation_singularity: f64,
}

impl TrajIkLimits {
    /// The defaults of docs/model.md §4.3 (custom and HRC tasks alike).
    pub const DEFAULT: Self = Self {
        max_jump: 5.0 * std::f64::consts::PI / 180.0,
        ik_singularity: 1e5,
        leg_singularity: 1e4,
        actuation_singularity: 1e12,
    };
}

impl Default for TrajIkLimits {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// A per-sample event of the trajectory IK, ordered by severity (docs/model.md §5.1 group 4, §5.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum TrajEvent {
    /// `max_j |q_k,j − q_pre,j|` above the jump limit (`traj_configuration_jump`, code 14).
    ConfigurationJump,
    /// `cond(J_q,x leg rows)` above its limit (`traj_leg_singularity`, code 19).
    LegSingularity,
    /// `cond(Φ_q,i)` above its limit or `Φ_q,i` exactly singular (`traj_ik_singularity`, code 20).
    IkSingularity,
    /// `cond(J_qa_x)` above its limit (`traj_actuation_singularity`, code 21).
    ActuationSingularity,
    /// A leg IK failed from `q_pre` and from `q_{k−1}` (`traj_ik_failed`, code 22).
    IkFailed,
    /// Non-finite input or result (`numeric_error` at the top of group 4, code 46).
    NumericError,
}

impl TrajEvent {
    /// All events, most severe first.
    pub const BY_SEVERITY: [TrajEvent; 6] = [
        TrajEvent::NumericError,
        TrajEvent::IkFailed,
        TrajEvent::ActuationSingularity,
        TrajEvent::IkSingularity,
        TrajEvent::LegSingularity,
        TrajEvent::ConfigurationJump,
    ];

    #[inline]
    const fn bit(self) -> u8 {
        1 << self as u8
    }
}

/// The set of events of one sample.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct TrajEvents(u8);

impl TrajEvents {
    /// No event.
    pub const EMPTY: Self = Self(0);

    /// Whether no event occurred.
    #[inline]
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Whether `event` occurred.
    #[inline]
    pub fn contains(self, event: TrajEvent) -> bool {
        self.0 & event.bit() != 0
    }

    /// Adds `event`.
    #[inline]
    pub fn insert(&mut self, event: TrajEvent) {
        self.0 |= event.bit();
    }

    /// The most severe event, which decides the sample (docs/model.md §5.1: same sample → highest band).
    #[inline]
    pub fn most_severe(self) -> Option<TrajEvent> {
        TrajEvent::BY_SEVERITY.into_iter().find(|e| self.contains(*e))
    }

    /// The events, most severe first.
    pub fn iter(self) -> impl Iterator<Item = TrajEvent> {
        TrajEvent::BY_SEVERITY.into_iter().filter(move |e| self.contains(*e))
    }
}

/// First sample index of every event kind along a trajectory.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TrajEventLog {
    first: [Option<usize>; 6],
}

impl TrajEventLog {
    /// Records the events of sample `sample` (earlier records win).
    pub fn record(&mut self, sample: usize, events: TrajEvents) {
        for e in events.iter() {
            self.first[e as usize].get_or_insert(sample);
        }
    }

    /// First sample at which `event` occurred.
    #[inline]
    pub fn first_sample(&self, event: TrajEvent) -> Option<usize> {
        self.first[event as usize]
    }

    /// The deciding event: the earliest in time, on the same sample the most severe
    /// (docs/model.md §5.1 group 4).
    pub fn earliest(&self) -> Option<(usize, TrajEvent)> {
        TrajEvent::BY_SEVERITY
            .into_iter()
            .filter_map(|e| self.first_sample(e).map(|k| (k, e)))
            .min_by_key(|&(k, _)| k)
    }

    /// Forgets all records.
    pub fn clear(&mut self) {
        *self = Self::default();
    }
}

/// The latest trajectory sample of one assembly mode: joint state, Jacobians, condition numbers
/// and solver diagnostics (docs/model.md §2.4). Caller-owned and reused; advanced by [`Self::step`].
#[derive(Clone, Debug)]
pub struct TrajIkState {
    /// Sample index k (0 = first key pose).
    pub sample: usize,
    /// End-effector pose vector `x = [r_0_E; φ]` of the sample (m; rad, frame 0).
    pub x: [f64; 6],
    /// Joint angles per leg (rad, unwrapped).
    pub q: [[f64; 6]; 6],
    /// Prediction `q_pre` the sample started from (= `q` at sample 0).
    pub q_pre: [[f64; 6]; 6],
    /// `q̇_i`, `q̈_i` and `Φ̇_q,i` per leg ([`pkm_joint_motion`]).
    pub motion: [LegMotion; 6],
    /// Leg forward kinematics (leg base frames).
    pub frames: [LegFrames; 6],
    /// Jacobians of the sample; `None` if `Φ_q,i` of some leg is exactly singular (then the rates
    /// are zero and the condition numbers NaN, except ∞ for that leg's `Φ_q,i`) or the sample
    /// failed. `J_P` follows from [`PkmJacobians::platform_blocks`].
    pub jac: Option<PkmJacobians>,
    /// `cond(J_qa_x) = σ_max/σ_min` (SVD; ∞ if singular) if its bound `κ_F` exceeds the
    /// actuation limit, else the bound (≤ 6·cond₂); [`max_actuation_cond`] gives exact maxima.
    pub cond: f64,
    /// Per leg: `cond(Φ_q,i)` if it exceeds the limit, else its bound `κ_F` (≤ 6·cond₂).
    pub cond_phi_q: [f64; 6],
    /// Per leg: `cond(J_q,x,i)` if it exceeds the limit, else its bound `κ_F` (≤ 6·cond₂).
    pub cond_leg: [f64; 6],
    /// `max_{i,j} |q_k,ij − q_pre,ij|` (rad).
    pub jump: f64,
    /// Newton iterations per leg (both attempts if the fallback ran).
    pub iterations: [usize; 6],
    /// Per leg: the prediction start failed and the start from `q_{k−1}` converged.
    pub fallback: [bool; 6],
    /// 1-based leg whose IK failed (legs after it were not solved) and its last failure.
    pub failure: Option<(usize, LegIkFailure)>,
    valid: bool,
}

impl Default for TrajIkState {
    fn default() -> Self {
        Self::new()
    }
}

/// A leg at rest.
fn zero_motion() -> LegMotion {
    LegMotion { qd: Vector6::zeros(), qdd: Vector6::zeros(), phi_q_dot: Matrix6::zeros() }
}

impl TrajIkState {
    /// An empty state; call [`Self::start`] before stepping.
    pub fn new() -> Self {
        Self {
            sample: 0,
            x: [0.0; 6],
            q: [[0.0; 6]; 6],
            q_pre: [[0.0; 6]; 6],
            motion: [zero_motion(); 6],
            frames: [LegFrames::default(); 6],
            jac: None,
            cond: f64::INFINITY,
            cond_phi_q: [f64::INFINITY; 6],
            cond_leg: [f64::INFINITY; 6],
            jump: 0.0,
            iterations: [0; 6],
            fallback: [false; 6],
            failure: None,
            valid: false,
        }
    }

    /// Whether the state can be stepped (false before [`Self::start`] and after an
    /// [`TrajEvent::IkFailed`] or [`TrajEvent::NumericError`] sample).
    #[inline]
    pub fn is_valid(&self) -> bool {
        self.valid
    }

    /// Sets sample 0 from the mode's solution `q0` at the first key pose (no IK) with the
    /// end-effector motion `ee` (frame 0), and returns its singularity events.
    pub fn start(
        &mut self,
        robot: &Robot,
        ee: &FrameMotion,
        q0: &[[f64; 6]; 6],
        limits: &TrajIkLimits,
    ) -> TrajEvents {
        self.sample = 0;
        self.q = *q0;
        self.q_pre = *q0;
        self.jump = 0.0;
        self.iterations = [0; 6];
        self.fallback = [false; 6];
        self.failure = None;
        self.valid = true;
        for i in 0..6 {
            leg_fk(&robot.legs[i], &q0[i], &mut self.frames[i]);
        }
        if !finite_motion(ee) {
            return self.invalidate(TrajEvents::EMPTY, TrajEvent::NumericError);
        }
        self.evaluate(robot, ee, limits, TrajEvents::EMPTY)
    }

    /// Advances to the next sample (period `ts`, s) with the end-effector motion `ee` (frame 0)
    /// and returns the sample's events (docs/model.md §2.4); the deciding one is
    /// [`TrajEvents::most_severe`]. On [`TrajEvent::IkFailed`] the failed leg and the legs after
    /// it keep their previous `q` (the failed leg's frames hold its last iterate) and the state
    /// becomes invalid; stepping an invalid state changes nothing and reports
    /// [`TrajEvent::IkFailed`].
    pub fn step(&mut self, robot: &Robot, ee: &FrameMotion, ts: f64, limits: &TrajIkLimits) -> TrajEvents {
        let mut events = TrajEvents::EMPTY;
        if !self.valid {
            events.insert(TrajEvent::IkFailed);
            return events;
        }
        self.sample += 1;
        if !(finite_motion(ee) && ts.is_finite() && ts > 0.0) {
            return self.invalidate(events, TrajEvent::NumericError);
        }
        let t_0_p = robot.platform_pose(&Pose::from_xyz_euler(&ee.x));
        let half_ts2 = 0.5 * ts * ts;
        let mut jump = 0.0_f64;
        for i in 0..6 {
            let prev = self.q[i];
            let m = &self.motion[i];
            let pre: [f64; 6] = std::array::from_fn(|j| prev[j] + m.qd[j] * ts + m.qdd[j] * half_ts2);
            self.q_pre[i] = pre;
            let target = robot.leg_target(i, &t_0_p);
            let dh = &robot.legs[i];
            let frames = &mut self.frames[i];
            let sol = match leg_ik(dh, &target, &pre, TRAJ_IK_MAX_ITER, frames) {
                Ok(s) => {
                    self.fallback[i] = false;
                    self.iterations[i] = s.iterations;
                    s
                }
                Err(first) => match leg_ik(dh, &target, &prev, TRAJ_IK_FALLBACK_MAX_ITER, frames) {
                    Ok(s) => {
                        self.fallback[i] = true;
                        self.iterations[i] = first.iterations + s.iterations;
                        s
                    }
                    Err(f) => {
                        self.iterations[i] = first.iterations + f.iterations;
                        self.failure = Some((i + 1, f));
                        self.jump = jump;
                        return self.invalidate(events, TrajEvent::IkFailed);
                    }
                },
            };
            self.q[i] = sol.q;
            for j in 0..6 {
                jump = jump.max((sol.q[j] - pre[j]).abs());
            }
        }
        self.jump = jump;
        if exceeds(jump, limits.max_jump) {
            events.insert(TrajEvent::ConfigurationJump);
        }
        self.evaluate(robot, ee, limits, events)
    }

    fn invalidate(&mut self, mut events: TrajEvents, event: TrajEvent) -> TrajEvents {
        self.valid = false;
        self.jac = None;
        events.insert(event);
        events
    }

    /// Jacobians, joint motion, condition numbers and singularity events of the current joint
    /// configuration (frames set) at the end-effector motion `ee`.
    fn evaluate(
        &mut self,
        robot: &Robot,
        ee: &FrameMotion,
        limits: &TrajIkLimits,
        mut events: TrajEvents,
    ) -> TrajEvents {
        self.x = ee.x;
        let jac = match PkmJacobians::new(robot, &ee.x, &self.frames) {
            Ok(j) => j,
            Err(JacobianError::NonFinite) => return self.invalidate(events, TrajEvent::NumericError),
            Err(JacobianError::LegSingular { leg }) => {
                // No rates without Φ_q,i⁻¹: the next prediction falls back to q_{k−1}.
                self.jac = None;
                self.motion = [zero_motion(); 6];
                self.cond = f64::NAN;
                self.cond_phi_q = [f64::NAN; 6];
                self.cond_leg = [f64::NAN; 6];
                self.cond_phi_q[leg - 1] = f64::INFINITY;
                events.insert(TrajEvent::IkSingularity);
                return events;
            }
        };
        self.motion = pkm_joint_motion(robot, &jac, &self.frames, &ee.xd, &ee.xdd);
        let finite = self.motion.iter().all(|m| m.qd.iter().chain(m.qdd.iter()).all(|v| v.is_finite()));
        if !finite {
            return self.invalidate(events, TrajEvent::NumericError);
        }
        let (c, hit) = actuation_cond_above(&jac, limits.actuation_singularity);
        self.cond = c;
        if hit {
            events.insert(TrajEvent::ActuationSingularity);
        }
        // Inverse of the leg rows of J_q,x: −Φ_x,i⁻¹Φ_q,i = [[I, [r]×], [0, T⁻¹]]·Φ_q,i; and
        // Φ_q,i⁻¹ = −J_q,x,i·Φ_x,i⁻¹ = J_q,x,i·[[I, [r]×], [0, T⁻¹]] without another solve.
        let t_inv = jac.t.try_inverse();
        for i in 0..6 {
            let phi_q = &jac.phi_q[i];
            let phi_q_inv = match t_inv {
                Some(t_inv) => {
                    let j = &jac.j_qx[i];
                    let mut inv = *j;
                    let right =
                        j.fixed_view::<6, 3>(0, 0) * skew(&jac.r[i]) + j.fixed_view::<6, 3>(0, 3) * t_inv;
                    inv.fixed_view_mut::<6, 3>(0, 3).copy_from(&right);
                    inv
                }
                None => jac.solve_phi_q_mat(i, &Matrix6::identity()),
            };
            let (c, hit) = cond_above(phi_q, &phi_q_inv, limits.ik_singularity);
            self.cond_phi_q[i] = c;
            if hit {
                events.insert(TrajEvent::IkSingularity);
            }
            let (c, hit) = match t_inv {
                Some(t_inv) => {
                    let mut inv = Matrix6::zeros();
                    let top =
                        phi_q.fixed_view::<3, 6>(0, 0) + skew(&jac.r[i]) * phi_q.fixed_view::<3, 6>(3, 0);
                    inv.fixed_view_mut::<3, 6>(0, 0).copy_from(&top);
                    inv.fixed_view_mut::<3, 6>(3, 0).copy_from(&(t_inv * phi_q.fixed_view::<3, 6>(3, 0)));
                    cond_above(&jac.j_qx[i], &inv, limits.leg_singularity)
                }
                None => {
                    let c = cond6(&jac.j_qx[i]);
                    (c, exceeds(c, limits.leg_singularity))
                }
            };
            self.cond_leg[i] = c;
            if hit {
                events.insert(TrajEvent::LegSingularity);
            }
        }
        self.jac = Some(jac);
        events
    }
}

/// `(value, value > limit)` for `cond₂(a)` given `a⁻¹`: the Frobenius bound
/// `κ_F = ‖a‖_F‖a⁻¹‖_F ≥ cond₂(a)` decides when it is within the limit, else the SVD does.
#[inline]
fn cond_above(a: &Matrix6<f64>, a_inv: &Matrix6<f64>, limit: f64) -> (f64, bool) {
    let bound = a.norm() * a_inv.norm();
    if bound <= limit {
        return (bound, false);
    }
    let c = cond6(a);
    (c, exceeds(c, limit))
}

/// `(value, value > limit)` for `cond(J_qa_x)` as [`cond_above`] does for a leg block, with
/// `J_x_qa`; a singular `J_qa_x` (no inverse) takes the SVD.
#[inline]
fn actuation_cond_above(jac: &PkmJacobians, limit: f64) -> (f64, bool) {
    match jac.j_x_qa.as_ref() {
        Some(inv) => cond_above(&jac.j_qa_x, inv, limit),
        None => {
            let c = jac.cond();
            (c, exceeds(c, limit))
        }
    }
}

/// Bounds below which [`max_actuation_cond`] trusts `κ_F` to decide against an exact value: with
/// `cond₂ < 1e4` the rounding of the SVD and of `J_x_qa` (≈ 1e-12 relative) stays far below the
/// slack of `1e-9`, which again is below the gap `κ_F ≥ √(cond₂² + 6)`.
const TRUSTED_BOUND: f64 = 1e4;
/// Relative slack of a bound against the maximum so far (see [`TRUSTED_BOUND`]).
const BOUND_SLACK: f64 = 1e-9;

/// `max_k cond(J_qa_x,k)` (NaN propagating) over samples given as their upper bounds
/// `bound(k) ≥ cond(J_qa_x,k)` (e.g. [`TrajIkState::cond`]) and their exact value
/// `exact(k)` (an SVD, [`PkmJacobians::cond`]): the SVD runs at the sample of the largest bound and
/// then only where a bound is not below the maximum so far, so the result is the maximum of an
/// SVD at every sample, bit for bit.
pub fn max_actuation_cond(n: usize, bound: impl Fn(usize) -> f64, exact: impl Fn(usize) -> f64) -> f64 {
    let Some(first) = (0..n).reduce(|a, b| if bound(b) > bound(a) || bound(b).is_nan() { b } else { a })
    else {
        return f64::NEG_INFINITY;
    };
    let mut max = exact(first);
    for k in (0..n).filter(|&k| k != first) {
        let b = bound(k);
        if !(b < TRUSTED_BOUND && b * (1.0 + BOUND_SLACK) <= max) {
            max = max_propagating_nan(max, exact(k));
        }
    }
    max
}

/// `value > limit`, with NaN counting as exceeded.
#[inline]
fn exceeds(value: f64, limit: f64) -> bool {
    value > limit || value.is_nan()
}

#[inline]
fn finite_motion(m: &FrameMotion) -> bool {
    m.x.iter().chain(&m.xd).chain(&m.xdd).all(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::robots::{assembled_robots, chain_robot, pose_path, pose_path_rates};
    use crate::kinematics::closure::closure_residual;
    use crate::kinematics::leg_ik::{IkRestarts, PURPOSE_LEG_IK_RESTART, RestartSeed};
    use crate::kinematics::pkm_ik::pkm_ik;

    /// The smooth test path through `x0` at time `t` with its analytic rates.
    fn path_motion(x0: &[f64; 6], t: f64) -> FrameMotion {
        let (xd, xdd) = pose_path_rates(t);
        FrameMotion { x: pose_path(x0, t), xd, xdd }
    }

    #[test]
    fn rates_match_finite_differences_along_a_smooth_path() {
        // Fourth-order differences (truncation ~ Ts⁴; the RUUR:G1P8 path passes a fast region
        // with q̇ ≈ 1.3 rad/s where it is ~1e-5 relative).
        let ts = 0.005;
        let limits = TrajIkLimits::DEFAULT;
        for (name, robot, x0, q0) in assembled_robots() {
            let mut state = TrajIkState::new();
            assert!(state.start(&robot, &path_motion(&x0, 0.0), &q0, &limits).is_empty(), "{name}");
            let mut q = vec![state.q];
            let mut rates = vec![(state.motion.map(|m| m.qd), state.motion.map(|m| m.qdd))];
            for k in 1..=40 {
                assert!(
                    state.step(&robot, &path_motion(&x0, k as f64 * ts), ts, &limits).is_empty(),
                    "{name}"
                );
                q.push(state.q);
                rates.push((state.motion.map(|m| m.qd), state.motion.map(|m| m.qdd)));
            }
            for k in 2..39 {
                for i in 0..6 {
                    for j in 0..6 {
                        let v = |o: usize| q[k + o - 2][i][j];
                        let fd_qd = (v(0) - 8.0 * v(1) + 8.0 * v(3) - v(4)) / (12.0 * ts);
                        let fd_qdd =
                            (-v(0) + 16.0 * v(1) - 30.0 * v(2) + 16.0 * v(3) - v(4)) / (12.0 * ts * ts);
                        let (qd, qdd) = (rates[k].0[i][j], rates[k].1[i][j]);
                        assert!((fd_qd - qd).abs() < 1e-4 * (1.0 + qd.abs()), "{name} q̇ {fd_qd} vs {qd}");
                        assert!(
                            (fd_qdd - qdd).abs() < 1e-3 * (1.0 + qdd.abs()),
                            "{name} q̈ {fd_qdd} vs {qdd}"
                        );
                    }
                }
            }
        }
    }

    /// Sample 0 at rest at the robot's test pose.
    fn at_rest(x: &[f64; 6]) -> FrameMotion {
        FrameMotion { x: *x, ..Default::default() }
    }

    #[test]
    fn predictor_far_off_gives_a_configuration_jump() {
        let (_, robot, x0, q0) = assembled_robots().swap_remove(0);
        let limits = TrajIkLimits::DEFAULT;
        let mut state = TrajIkState::new();
        assert!(state.start(&robot, &at_rest(&x0), &q0, &limits).is_empty());
        // A wrong joint rate of 50 rad/s puts q_pre 0.5 rad away from the solution at Ts = 0.01 s.
        state.motion[2].qd[1] = 50.0;
        let x1 = pose_path(&x0, 0.01);
        let ev = state.step(&robot, &at_rest(&x1), 0.01, &limits);
        assert_eq!(ev.most_severe(), Some(TrajEvent::ConfigurationJump), "{ev:?}");
        assert!(state.jump > 5f64.to_radians());
        assert!(state.is_valid() && state.jac.is_some());
        // The limit is a parameter: a tiny one flags the ordinary prediction error.
        let tight = TrajIkLimits { max_jump: 1e-12, ..limits };
        let mut state = TrajIkState::new();
        state.start(&robot, &path_motion(&x0, 0.0), &q0, &tight);
        let ev = state.step(&robot, &path_motion(&x0, 0.01), 0.01, &tight);
        assert_eq!(ev.iter().collect::<Vec<_>>(), [TrajEvent::ConfigurationJump]);
        assert!(state.jump > 1e-12 && state.jump < 1e-5, "{}", state.jump);
    }

    #[test]
    fn failed_prediction_falls_back_to_the_previous_solution() {
        let (_, robot, x0, q0) = assembled_robots().swap_remove(3);
        let limits = TrajIkLimits::DEFAULT;
        let mut state = TrajIkState::new();
        state.start(&robot, &at_rest(&x0), &q0, &limits);
        // A non-finite rate makes the predictor start fail at once; q_{k−1} still converges.
        state.motion[4].qdd[0] = f64::NAN;
        let x1 = pose_path(&x0, 0.01);
        let ev = state.step(&robot, &at_rest(&x1), 0.01, &limits);
        assert_eq!(state.fallback, [false, false, false, false, true, false]);
        assert!(!ev.contains(TrajEvent::IkFailed) && state.is_valid());
        assert!(closure_residual(&robot, &Pose::from_xyz_euler(&x1), &state.frames) < 1e-10);
    }

    #[test]
    fn unreachable_sample_fails_and_invalidates_the_state() {
        let (_, robot, x0, q0) = assembled_robots().swap_remove(0);
        let limits = TrajIkLimits::DEFAULT;
        let mut state = TrajIkState::new();
        let mut log = TrajEventLog::default();
        assert!(!state.is_valid());
        log.record(0, state.start(&robot, &at_rest(&x0), &q0, &limits));
        let x1 = pose_path(&x0, 0.01);
        log.record(1, state.step(&robot, &at_rest(&x1), 0.01, &limits));
        let far = [0.0, 0.0, 3.0, 0.0, 0.0, 0.0];
        let ev = state.step(&robot, &at_rest(&far), 0.01, &limits);
        log.record(2, ev);
        assert_eq!(ev.most_severe(), Some(TrajEvent::IkFailed));
        let (leg, failure) = state.failure.unwrap();
        assert_eq!(leg, 1);
        assert!(failure.err_pos > 0.1);
        assert!(!state.is_valid() && state.jac.is_none());
        // Stepping on does nothing.
        let q = state.q;
        assert_eq!(state.step(&robot, &at_rest(&x1), 0.01, &limits).most_severe(), Some(TrajEvent::IkFailed));
        assert_eq!((state.q, state.sample), (q, 2));
        assert_eq!(log.earliest(), Some((2, TrajEvent::IkFailed)));
        assert_eq!(log.first_sample(TrajEvent::ConfigurationJump), None);
        // Non-finite input is a numeric error.
        let mut state = TrajIkState::new();
        state.start(&robot, &at_rest(&x0), &q0, &limits);
        let mut bad = at_rest(&x1);
        bad.xd[3] = f64::INFINITY;
        assert_eq!(state.step(&robot, &bad, 0.01, &limits).most_severe(), Some(TrajEvent::NumericError));
        assert!(!state.is_valid());
        let mut state = TrajIkState::new();
        state.start(&robot, &at_rest(&x0), &q0, &limits);
        assert_eq!(
            state.step(&robot, &at_rest(&x1), 0.0, &limits).most_severe(),
            Some(TrajEvent::NumericError)
        );
    }

    #[test]
    fn singularity_limits_are_exact_on_the_condition_numbers() {
        let (name, robot, x0, q0) = assembled_robots().swap_remove(5);
        let mut state = TrajIkState::new();
        assert!(state.start(&robot, &at_rest(&x0), &q0, &TrajIkLimits::DEFAULT).is_empty());
        let jac = state.jac.clone().unwrap();
        let exact_phi: [f64; 6] = std::array::from_fn(|i| jac.cond_phi_q(i));
        let exact_leg: [f64; 6] = std::array::from_fn(|i| jac.cond_leg(i));
        // Limits just below / above the largest exact value of each check.
        let max = |v: &[f64; 6]| v.iter().copied().fold(0.0, f64::max);
        let (phi, leg, act) = (max(&exact_phi), max(&exact_leg), jac.cond());
        for (scale, expect) in [(0.999_999, true), (1.000_001, false)] {
            let limits = TrajIkLimits {
                max_jump: 1.0,
                ik_singularity: phi * scale,
                leg_singularity: leg * scale,
                actuation_singularity: act * scale,
            };
            let ev = state.start(&robot, &at_rest(&x0), &q0, &limits);
            for e in [TrajEvent::IkSingularity, TrajEvent::LegSingularity, TrajEvent::ActuationSingularity] {
                assert_eq!(ev.contains(e), expect, "{name}: {e:?} at scale {scale}");
            }
            if expect {
                assert_eq!(ev.most_severe(), Some(TrajEvent::ActuationSingularity));
                let i = (0..6).find(|&i| exact_phi[i] == phi).unwrap();
                assert_eq!(state.cond_phi_q[i], phi, "the exact value is reported when it decides");
            }
        }
    }

    /// A closed configuration of the rank-deficient `6-RURU:G1P1` (catalog rank_loss 1).
    fn rank_deficient_robot() -> (Robot, [f64; 6], [[f64; 6]; 6]) {
        let robot = chain_robot("6-RURU:G1P1");
        let mut frames = [LegFrames::default(); 6];
        for (k, z) in [0.3, 0.4, 0.2, 0.5].into_iter().enumerate() {
            let x = [0.02, -0.015, z, 0.05, -0.04, 0.1];
            let restarts = IkRestarts {
                count: 40,
                limits: None,
                seed: RestartSeed { seed: 7, purpose: PURPOSE_LEG_IK_RESTART, start: 0, point: k as u64 },
            };
            if let Ok(sol) =
                pkm_ik(&robot, &Pose::from_xyz_euler(&x), &[[0.3; 6]; 6], 60, &restarts, &mut frames)
            {
                return (robot, x, sol.q);
            }
        }
        panic!("no closed configuration of 6-RURU:G1P1");
    }

    #[test]
    fn rank_deficient_structure_is_an_actuation_singularity() {
        let (robot, x, q) = rank_deficient_robot();
        let mut state = TrajIkState::new();
        let ev = state.start(&robot, &at_rest(&x), &q, &TrajIkLimits::DEFAULT);
        assert_eq!(ev.most_severe(), Some(TrajEvent::ActuationSingularity), "{ev:?}, cond {:e}", state.cond);
        assert!(state.cond > 1e12);
    }

    #[test]
    fn event_sets_and_log_order_by_time_then_severity() {
        let mut ev = TrajEvents::EMPTY;
        assert!(ev.is_empty() && ev.most_severe().is_none());
        ev.insert(TrajEvent::ConfigurationJump);
        ev.insert(TrajEvent::IkSingularity);
        ev.insert(TrajEvent::LegSingularity);
        assert_eq!(ev.most_severe(), Some(TrajEvent::IkSingularity));
        assert_eq!(
            ev.iter().collect::<Vec<_>>(),
            [TrajEvent::IkSingularity, TrajEvent::LegSingularity, TrajEvent::ConfigurationJump]
        );
        assert!(TrajEvent::IkFailed > TrajEvent::ActuationSingularity);
        let mut log = TrajEventLog::default();
        let mut late = TrajEvents::EMPTY;
        late.insert(TrajEvent::IkFailed);
        log.record(7, ev);
        log.record(9, late);
        log.record(12, ev);
        assert_eq!(log.first_sample(TrajEvent::LegSingularity), Some(7));
        assert_eq!(log.first_sample(TrajEvent::IkFailed), Some(9));
        assert_eq!(log.earliest(), Some((7, TrajEvent::IkSingularity)));
        log.clear();
        assert_eq!(log.earliest(), None);
    }

    /// Along a path of every test robot the maximum of `cond(J_qa_x)` from the stored bounds is
    /// the maximum of an SVD at every sample, bit for bit, with fewer SVDs; each bound holds.
    #[test]
    fn actuation_cond_maximum_from_bounds_is_exact() {
        let (ts, limits) = (0.005, TrajIkLimits::DEFAULT);
        for (name, robot, x0, q0) in assembled_robots() {
            let mut state = TrajIkState::new();
            let (mut bounds, mut jacs) = (Vec::new(), Vec::new());
            for k in 0..60 {
                let ee = path_motion(&x0, k as f64 * ts);
                let ev = if k == 0 {
                    state.start(&robot, &ee, &q0, &limits)
                } else {
                    state.step(&robot, &ee, ts, &limits)
                };
                assert!(ev.is_empty(), "{name}");
                bounds.push(state.cond);
                jacs.push(state.jac.clone().unwrap());
            }
            let exact: Vec<f64> = jacs.iter().map(PkmJacobians::cond).collect();
            for (b, e) in bounds.iter().zip(&exact) {
                assert!(*b >= *e && *b <= 6.0 * e, "{name}: bound {b} vs {e}");
            }
            let naive = exact.iter().fold(f64::NEG_INFINITY, |m, &c| max_propagating_nan(m, c));
            let svds = std::cell::Cell::new(0);
            let max = max_actuation_cond(
                bounds.len(),
                |k| bounds[k],
                |k| {
                    svds.set(svds.get() + 1);
                    exact[k]
                },
            );
            assert_eq!(max.to_bits(), naive.to_bits(), "{name}");
            assert!(svds.get() >= 1 && svds.get() <= bounds.len(), "{name}");
        }
        // No samples; a NaN bound or exact value poisons the maximum.
        assert_eq!(max_actuation_cond(0, |_| 1.0, |_| 1.0), f64::NEG_INFINITY);
        assert!(max_actuation_cond(3, |k| [2.0, f64::NAN, 3.0][k], |k| [1.5, 1.0, 2.5][k]) == 2.5);
        assert!(max_actuation_cond(3, |k| [2.0, 5.0, 3.0][k], |k| [1.5, f64::NAN, 2.5][k]).is_nan());
        // A bound below the maximum skips the SVD; one above it does not.
        let calls = std::cell::Cell::new(0);
        let max = max_actuation_cond(
            3,
            |k| [10.0, 3.0, 9.0][k],
            |k| {
                calls.set(calls.get() + 1);
                [8.0, 2.0, 7.0][k]
            },
        );
        assert_eq!((max, calls.get()), (8.0, 2));
    }

    #[test]
    fn cond_bound_decides_exactly() {
        let mut a = Matrix6::<f64>::identity();
        a[(5, 5)] = 1e-3;
        a[(0, 1)] = 0.7;
        let inv = a.try_inverse().unwrap();
        let exact = cond6(&a);
        assert!(!cond_above(&a, &inv, exact * 1.000_001).1);
        assert_eq!(cond_above(&a, &inv, exact * 0.999_999), (exact, true));
        let (bound, hit) = cond_above(&a, &inv, 1e9);
        assert!(!hit && bound >= exact && bound <= 6.0 * exact);
    }
}
