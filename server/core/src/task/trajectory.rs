//! Jerk-limited rest-to-rest trajectory through key poses (docs/model.md §4.1).
//!
//! Consecutive key poses `X_k → X_{k+1}` (6 coordinates: m, and XYZ Euler angles in rad,
//! interpolated linearly) are joined by one segment each. All six coordinates share one
//! normalized profile `s(t)`, synchronized to the slowest coordinate, so the path of every
//! segment is the straight line `X = X_k + ΔX·s(t)` in pose coordinates.
//!
//! The profile is the triple convolution of boxes of widths `T_1′`, `T_2`, `T_v`: the
//! velocity is a trapezoid with jerk-limited corners. It is evaluated in closed form from
//! `G(t) = max(t, 0)³/6` and its derivatives.
//!
//! Bounds per coordinate: `|Ẋ_j| ≤ v_max`, `|Ẍ_j| ≤ a_max` and `|X⃛_j| ≤ a_max/T_v`. The jerk
//! bound doubles where the two jerk pulses ending the acceleration phase and starting the
//! deceleration phase overlap, i.e. on segments with `|T_1′ − T_2| < T_v` (no constant-
//! acceleration phase left between them); that is a property of the prescribed profile.
//!
//! The trajectory is built once per task (not per particle), so it owns its samples.

use std::fmt;

use crate::memory::{AllocError, bytes_of, try_with_capacity};

/// Motion limits and sampling of the trajectory (docs/model.md §4.1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrajectoryLimits {
    /// Maximum velocity of every coordinate `v_max` (m/s and rad/s).
    pub v_max: f64,
    /// Maximum acceleration of every coordinate `a_max` (m/s² and rad/s²).
    pub a_max: f64,
    /// Jerk time `T_v` (s): duration of each acceleration ramp.
    pub jerk_time: f64,
    /// Sampling period `Ts` (s).
    pub ts: f64,
}

impl TrajectoryLimits {
    /// The values of the built-in HRC task: `v_max = 1`, `a_max = 3`, `T_v = 0.01` s,
    /// `Ts = 0.01` s (docs/model.md §4.1, §4.4).
    pub const HRC: Self = Self { v_max: 1.0, a_max: 3.0, jerk_time: 0.01, ts: 0.01 };

    /// Checks that every limit is finite and positive.
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        for (name, value) in
            [("v_max", self.v_max), ("a_max", self.a_max), ("jerk_time", self.jerk_time), ("ts", self.ts)]
        {
            if !(value.is_finite() && value > 0.0) {
                return Err(TrajectoryError::InvalidLimit { name, value });
            }
        }
        Ok(())
    }
}

impl Default for TrajectoryLimits {
    fn default() -> Self {
        Self::HRC
    }
}

/// Upper bound on the number of samples of one trajectory (guards against absurd inputs before
/// any memory budget is known): the task's own samples stay below 1.7 GB, within
/// [`crate::memory::MemoryBudget::FALLBACK_BYTES`]. The evaluation workspaces need about 6.5 kB
/// per sample and thread, so the caller's [`crate::memory::MemoryBudget`] usually refuses a
/// trajectory long before this limit (docs/model.md §10.2).
pub const MAX_SAMPLES: usize = 10_000_000;

/// Why a trajectory cannot be built (docs/model.md §4.1).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// A limit is not a finite positive number.
    #[error("trajectory limit `{name}` must be finite and > 0, got {value}")]
    InvalidLimit {
        /// Which limit (`v_max`, `a_max`, `jerk_time`, `ts`).
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// Fewer than two key poses in the sequence.
    #[error("a trajectory needs at least 2 key poses in its sequence, got {0}")]
    TooFewPoses(usize),
    /// A key pose has a non-finite coordinate.
    #[error("key pose {index} of the sequence has a non-finite coordinate: {pose:?}")]
    NonFinitePose {
        /// Position in the sequence (0-based).
        index: usize,
        /// The pose (m; rad).
        pose: [f64; 6],
    },
    /// All key poses coincide: there is nothing to move.
    #[error("all key poses of the sequence coincide: the trajectory has no motion")]
    NoMotion,
    /// The sampling would exceed [`MAX_SAMPLES`].
    #[error("the trajectory would have about {0:.3e} samples (limit {MAX_SAMPLES}); increase `ts`")]
    TooManySamples(f64),
    /// The samples cannot be allocated.
    #[error(transparent)]
    OutOfMemory(#[from] AllocError),
}

/// Value and time derivatives of the normalized profile `s(t)` (1/sⁿ).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ProfilePoint {
    /// `s(t)` ∈ [0, 1].
    pub s: f64,
    /// `ṡ(t)` (1/s).
    pub sd: f64,
    /// `s̈(t)` (1/s²).
    pub sdd: f64,
    /// `s⃛(t)` (1/s³), piecewise constant.
    pub sddd: f64,
}

/// The rest-to-rest profile of one segment: triple box convolution with widths
/// `T_1′`, `T_2`, `T_v` (docs/model.md §4.1). Duration `T_1′ + T_2 + T_v`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JerkProfile {
    /// Constant-velocity box width `T_1′` (s), stretched to fill the sampling grid.
    pub t1: f64,
    /// Acceleration box width `T_2 = v_max/a_max` (s).
    pub t2: f64,
    /// Jerk box width `T_v` (s).
    pub tv: f64,
}

impl JerkProfile {
    /// Total duration `T_1′ + T_2 + T_v` (s).
    pub fn duration(&self) -> f64 {
        self.t1 + self.t2 + self.tv
    }

    /// Evaluates `s(t)` and its first three derivatives at local time `t` (s) with
    /// `G(t) = max(t,0)³/6`, `G′ = max(t,0)²/2`, `G″ = max(t,0)`, `G‴ = [t > 0]`.
    /// Exactly at rest outside `(0, T)`: `s = 0` before, `s = 1` from the end on.
    pub fn eval(&self, t: f64) -> ProfilePoint {
        if t >= self.duration() {
            return ProfilePoint { s: 1.0, ..ProfilePoint::default() };
        }
        let mut acc = [0.0; 4];
        for e in 0..8u8 {
            let (e1, e2, e3) = (e & 1, (e >> 1) & 1, (e >> 2) & 1);
            let shift = f64::from(e1) * self.t1 + f64::from(e2) * self.t2 + f64::from(e3) * self.tv;
            let sign = if (e1 + e2 + e3) % 2 == 0 { 1.0 } else { -1.0 };
            let u = (t - shift).max(0.0);
            acc[0] += sign * u * u * u / 6.0;
            acc[1] += sign * u * u / 2.0;
            acc[2] += sign * u;
            acc[3] += if t - shift > 0.0 { sign } else { 0.0 };
        }
        let k = 1.0 / (self.t1 * self.t2 * self.tv);
        ProfilePoint { s: k * acc[0], sd: k * acc[1], sdd: k * acc[2], sddd: k * acc[3] }
    }
}

/// One rest-to-rest segment between two consecutive, different key poses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrajectorySegment {
    /// Index of the start pose in [`Trajectory::key_poses`].
    pub from: usize,
    /// Index of the end pose in [`Trajectory::key_poses`].
    pub to: usize,
    /// Index of the rest sample at the segment start; the segment's own samples are
    /// `first_sample + 1 ..= first_sample + samples`.
    pub first_sample: usize,
    /// Number of samples `M` of the segment (the last one rests at `to`).
    pub samples: usize,
    /// Pose difference `ΔX = X_{k+1} − X_k` (m; rad).
    pub delta: [f64; 6],
    /// Minimum constant-velocity time `T_1 = max_j |ΔX_j|/v_max` (s).
    pub t1_min: f64,
    /// The profile on the sampling grid (`T_1′ ≥ T_1`).
    pub profile: JerkProfile,
}

impl TrajectorySegment {
    /// Time of the segment start (s) on a grid of period `ts`.
    pub fn start_time(&self, ts: f64) -> f64 {
        self.first_sample as f64 * ts
    }
}

/// One trajectory sample: time, pose and its Euler-rate derivatives (world frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrajectorySample {
    /// Time `t_n = n·Ts` (s).
    pub t: f64,
    /// Pose `X = [r; φ]` (m; rad).
    pub x: [f64; 6],
    /// `Ẋ` (m/s; rad/s Euler-angle rates).
    pub xd: [f64; 6],
    /// `Ẍ` (m/s²; rad/s²).
    pub xdd: [f64; 6],
    /// Index into [`Trajectory::key_poses`] if the sample rests at that key pose.
    pub key_pose: Option<usize>,
}

/// The sampled trajectory of a task (docs/model.md §4.1).
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    samples: Vec<TrajectorySample>,
    key_poses: Vec<[f64; 6]>,
    sequence: Vec<usize>,
    segments: Vec<TrajectorySegment>,
    limits: TrajectoryLimits,
}

/// `M = ⌈(T_1 + T_2 + T_v)/Ts − 1e-9⌉` and the stretched profile (docs/model.md §4.1).
///
/// For `T_1` below about `1e-5·Ts` the `−1e-9` tolerance could swallow the whole
/// constant-velocity phase (`T_1′ ≤ 0`); then one more sample is taken so that
/// `T_1′ ≥ T_1` still holds and the limits are kept.
fn segment_timing(t1: f64, limits: &TrajectoryLimits) -> (f64, JerkProfile) {
    let t2 = limits.v_max / limits.a_max;
    let tv = limits.jerk_time;
    let mut m = ((t1 + t2 + tv) / limits.ts - 1e-9).ceil();
    let mut t1p = m * limits.ts - t2 - tv;
    if t1p < t1 * (1.0 - 1e-6) {
        m += 1.0;
        t1p = m * limits.ts - t2 - tv;
    }
    (m, JerkProfile { t1: t1p, t2, tv })
}

impl Trajectory {
    /// Builds the sampled trajectory through `sequence` (key poses in visiting order,
    /// m and rad; repeated poses are the same key pose) (docs/model.md §4.1).
    ///
    /// Sample 0 rests at the first pose; each segment adds the samples `t_m = m·Ts`,
    /// `m = 1..M`, the last of which rests at the segment's end pose. Segments between
    /// identical poses (`T_1 = 0`) are skipped.
    pub fn new(sequence: &[[f64; 6]], limits: &TrajectoryLimits) -> Result<Self, TrajectoryError> {
        limits.validate()?;
        if sequence.len() < 2 {
            return Err(TrajectoryError::TooFewPoses(sequence.len()));
        }
        if let Some((index, pose)) =
            sequence.iter().enumerate().find(|(_, x)| x.iter().any(|v| !v.is_finite()))
        {
            return Err(TrajectoryError::NonFinitePose { index, pose: *pose });
        }

        let mut key_poses: Vec<[f64; 6]> = Vec::new();
        let order: Vec<usize> = sequence
            .iter()
            .map(|x| match key_poses.iter().position(|k| k == x) {
                Some(i) => i,
                None => {
                    key_poses.push(*x);
                    key_poses.len() - 1
                }
            })
            .collect();

        // Timing of every moving segment first, so the sample count is known and bounded.
        let mut planned = Vec::with_capacity(sequence.len() - 1);
        let mut total = 0.0;
        for (k, pair) in sequence.windows(2).enumerate() {
            let delta: [f64; 6] = std::array::from_fn(|j| pair[1][j] - pair[0][j]);
            let t1 = delta.iter().fold(0.0f64, |m, d| m.max(d.abs())) / limits.v_max;
            if t1 == 0.0 {
                continue;
            }
            let (m, profile) = segment_timing(t1, limits);
            total += m;
            planned.push((k, delta, t1, m, profile));
        }
        if planned.is_empty() {
            return Err(TrajectoryError::NoMotion);
        }
        if !total.is_finite() || total >= MAX_SAMPLES as f64 {
            return Err(TrajectoryError::TooManySamples(total));
        }

        let ts = limits.ts;
        let mut samples = try_with_capacity("trajectory samples", total as usize + 1)?;
        samples.push(TrajectorySample {
            t: 0.0,
            x: sequence[0],
            xd: [0.0; 6],
            xdd: [0.0; 6],
            key_pose: Some(order[0]),
        });
        let mut segments = Vec::with_capacity(planned.len());
        for (k, delta, t1_min, m, profile) in planned {
            let m = m as usize;
            let first_sample = samples.len() - 1;
            let start = sequence[k];
            for i in 1..m {
                let p = profile.eval(i as f64 * ts);
                samples.push(TrajectorySample {
                    t: (first_sample + i) as f64 * ts,
                    x: std::array::from_fn(|j| start[j] + delta[j] * p.s),
                    xd: std::array::from_fn(|j| delta[j] * p.sd),
                    xdd: std::array::from_fn(|j| delta[j] * p.sdd),
                    key_pose: None,
                });
            }
            // s(M·Ts) = 1 with rest, exactly.
            samples.push(TrajectorySample {
                t: (first_sample + m) as f64 * ts,
                x: sequence[k + 1],
                xd: [0.0; 6],
                xdd: [0.0; 6],
                key_pose: Some(order[k + 1]),
            });
            segments.push(TrajectorySegment {
                from: order[k],
                to: order[k + 1],
                first_sample,
                samples: m,
                delta,
                t1_min,
                profile,
            });
        }
        Ok(Self { samples, key_poses, sequence: order, segments, limits: *limits })
    }

    /// Heap bytes of the samples, key poses, sequence and segments.
    pub fn heap_bytes(&self) -> u64 {
        bytes_of::<TrajectorySample>(self.samples.capacity())
            + bytes_of::<[f64; 6]>(self.key_poses.capacity())
            + bytes_of::<usize>(self.sequence.capacity())
            + bytes_of::<TrajectorySegment>(self.segments.capacity())
    }

    /// All samples in time order; sample n is at `t = n·Ts`.
    pub fn samples(&self) -> &[TrajectorySample] {
        &self.samples
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Always `false`: a trajectory has at least two samples.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The distinct key poses in order of first appearance (m; rad).
    pub fn key_poses(&self) -> &[[f64; 6]] {
        &self.key_poses
    }

    /// For every pose of the input sequence, its index in [`Trajectory::key_poses`].
    pub fn sequence(&self) -> &[usize] {
        &self.sequence
    }

    /// The moving segments in order (skipped zero-length segments are absent).
    pub fn segments(&self) -> &[TrajectorySegment] {
        &self.segments
    }

    /// The limits the trajectory was built with.
    pub fn limits(&self) -> &TrajectoryLimits {
        &self.limits
    }

    /// Duration (s): time of the last sample.
    pub fn duration(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.t)
    }
}

impl fmt::Display for Trajectory {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} samples, {} segments, {:.3} s, {} key poses",
            self.samples.len(),
            self.segments.len(),
            self.duration(),
            self.key_poses.len()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn sample_limit_keeps_the_task_below_1_7_gb() {
        let bytes = bytes_of::<TrajectorySample>(MAX_SAMPLES);
        assert!(bytes < 1_700_000_000, "{bytes}");
    }

    fn deg(v: [f64; 6]) -> [f64; 6] {
        [v[0], v[1], v[2], v[3].to_radians(), v[4].to_radians(), v[5].to_radians()]
    }

    /// The HRC sequence P1–A1–P2–A2–P1–A3–P2–A4–P1 (docs/model.md §4.4).
    fn hrc_sequence() -> Vec<[f64; 6]> {
        let p1 = deg([-0.15, 0.20, 0.90, 0.0, 0.0, 0.0]);
        let p2 = deg([0.15, 0.20, 0.90, 0.0, 0.0, 0.0]);
        let a1 = deg([0.10, 0.0, 1.00, 0.0, 15.0, 20.0]);
        let a2 = deg([0.0, -0.10, 1.00, 15.0, 0.0, -20.0]);
        let a3 = deg([-0.10, 0.0, 1.00, 0.0, -15.0, 20.0]);
        let a4 = deg([0.0, 0.10, 1.00, -15.0, 0.0, -20.0]);
        vec![p1, a1, p2, a2, p1, a3, p2, a4, p1]
    }

    /// Checks limits, rest, grid and key-pose bookkeeping of any trajectory.
    fn check_invariants(traj: &Trajectory, seq: &[[f64; 6]], lim: &TrajectoryLimits) {
        let s = traj.samples();
        let tol = 1e-9;
        for (n, smp) in s.iter().enumerate() {
            assert_eq!(smp.t, n as f64 * lim.ts, "grid at sample {n}");
            for j in 0..6 {
                assert!(smp.xd[j].abs() <= lim.v_max * (1.0 + tol), "v at {n}: {}", smp.xd[j]);
                assert!(smp.xdd[j].abs() <= lim.a_max * (1.0 + tol), "a at {n}: {}", smp.xdd[j]);
            }
        }
        assert_eq!(s[0].x, seq[0]);
        assert_eq!(s.last().unwrap().x, *seq.last().unwrap());
        let mut rests = 0;
        for seg in traj.segments() {
            let p = &seg.profile;
            assert!(p.t1 >= seg.t1_min * (1.0 - 1e-9));
            assert!(seg.samples as f64 * lim.ts >= seg.t1_min + p.t2 + p.tv - 1e-9 * lim.ts);
            assert!((p.duration() - seg.samples as f64 * lim.ts).abs() < 1e-12);
            // Rest at both ends, exactly at the key poses.
            for (idx, key) in [(seg.first_sample, seg.from), (seg.first_sample + seg.samples, seg.to)] {
                let smp = &s[idx];
                assert_eq!(smp.key_pose, Some(key));
                assert_eq!(smp.x, traj.key_poses()[key]);
                assert_eq!(smp.xd, [0.0; 6]);
                assert_eq!(smp.xdd, [0.0; 6]);
            }
            // Profile end values.
            assert_eq!(p.eval(0.0), ProfilePoint::default());
            // The closed form approaches rest continuously at the end (s = 1 exactly from T on).
            let end = p.eval(p.duration() * (1.0 - 1e-12));
            assert!((end.s - 1.0).abs() < 1e-11 && end.sd.abs() < 1e-8 && end.sdd.abs() < 1e-4, "{end:?}");
            assert_eq!(p.eval(p.duration()), ProfilePoint { s: 1.0, ..ProfilePoint::default() });
            // Jerk via the analytic G‴ on the segment's grid and at every switching time
            // (± a little): |ΔX_j·s⃛| ≤ a_max/T_v, doubled where two jerk pulses overlap
            // (|T_1′ − T_2| < T_v, see the module docs).
            let dmax = seg.delta.iter().fold(0.0f64, |m, d| m.max(d.abs()));
            let factor = if (p.t1 - p.t2).abs() < p.tv { 2.0 } else { 1.0 };
            let mut times: Vec<f64> = (0..=seg.samples).map(|m| m as f64 * lim.ts).collect();
            for e in 0..8u8 {
                let sh = f64::from(e & 1) * p.t1 + f64::from((e >> 1) & 1) * p.t2 + f64::from(e >> 2) * p.tv;
                times.extend([sh - 1e-7, sh + 1e-7]);
            }
            for t in times {
                let jerk = dmax * p.eval(t).sddd.abs();
                assert!(jerk <= factor * lim.a_max / lim.jerk_time * (1.0 + tol), "jerk {jerk} at {t}");
            }
            rests += 1;
        }
        // Rest samples: exactly the segment boundaries, no duplicates.
        let n_rest = s.iter().filter(|x| x.key_pose.is_some()).count();
        assert_eq!(n_rest, rests + 1);
        assert_eq!(s.len(), 1 + traj.segments().iter().map(|g| g.samples).sum::<usize>());
        for w in s.windows(2) {
            assert!(!(w[0].key_pose.is_some() && w[0].x == w[1].x && w[1].key_pose.is_some()));
        }
        // Key poses distinct, in order of first appearance, consistent with the sequence.
        assert_eq!(traj.sequence().len(), seq.len());
        for (i, x) in seq.iter().enumerate() {
            assert_eq!(traj.key_poses()[traj.sequence()[i]], *x);
        }
        let mut seen = 0;
        for &k in traj.sequence() {
            assert!(k <= seen);
            if k == seen {
                seen += 1;
            }
        }
        assert_eq!(seen, traj.key_poses().len());
    }

    #[test]
    fn hrc_sequence_has_561_samples() {
        let seq = hrc_sequence();
        let lim = TrajectoryLimits::HRC;
        let traj = Trajectory::new(&seq, &lim).unwrap();
        assert_eq!(traj.segments().len(), 8);
        for seg in traj.segments() {
            assert_eq!(seg.samples, 70);
            assert!((seg.t1_min - 20f64.to_radians()).abs() < 1e-12, "20° rotation dominates");
        }
        assert_eq!(traj.len(), 561);
        assert!((traj.duration() - 5.60).abs() < 1e-12);
        assert_eq!(traj.key_poses().len(), 6);
        assert_eq!(traj.sequence(), &[0, 1, 2, 3, 0, 4, 2, 5, 0]);
        let rests: Vec<usize> =
            traj.samples().iter().enumerate().filter(|(_, s)| s.key_pose.is_some()).map(|(i, _)| i).collect();
        assert_eq!(rests, (0..=8).map(|k| 70 * k).collect::<Vec<_>>());
        check_invariants(&traj, &seq, &lim);
        // The dominating coordinate reaches v_max on its plateau (T_1′ only slightly > T_1).
        let peak = traj.samples().iter().map(|s| s.xd[5].abs()).fold(0.0, f64::max);
        assert!(peak > 0.97 * lim.v_max, "peak {peak}");
    }

    #[test]
    fn profile_derivatives_match_finite_differences() {
        let p = JerkProfile { t1: 0.3567, t2: 1.0 / 3.0, tv: 0.01 };
        let h = 1e-6;
        for i in 0..400 {
            let t = -0.01 + i as f64 * 0.00183;
            let (m, c, pl) = (p.eval(t - h), p.eval(t), p.eval(t + h));
            assert!(((pl.s - m.s) / (2.0 * h) - c.sd).abs() < 1e-6, "s' at {t}");
            assert!(((pl.sd - m.sd) / (2.0 * h) - c.sdd).abs() < 1e-5, "s'' at {t}");
            // s⃛ jumps; compare with one-sided differences away from the switch times.
            let fd3 = (pl.sdd - m.sdd) / (2.0 * h);
            if (fd3 - c.sddd).abs() > 1e-3 {
                assert!(pl.sddd != m.sddd, "s''' at {t}: fd {fd3} vs {}", c.sddd);
            }
        }
        assert_eq!(p.eval(0.0).s, 0.0);
        assert!((p.eval(p.duration() - 1e-12).s - 1.0).abs() < 1e-12);
        assert_eq!(p.eval(2.0).s, 1.0);
        // Symmetry of a rest-to-rest profile: s(T − t) = 1 − s(t).
        for t in [0.005, 0.1, 0.3, 0.35] {
            assert!((p.eval(p.duration() - t).s - (1.0 - p.eval(t).s)).abs() < 1e-13);
        }
        // Plateau velocity 1/T_1′.
        assert!((p.eval(0.35).sd - 1.0 / p.t1).abs() < 1e-12);
    }

    #[test]
    fn samples_are_consistent_by_integration() {
        // Fine sampling: trapezoid integration of Ẋ and Ẍ reproduces X and Ẋ.
        let lim = TrajectoryLimits { ts: 1e-3, ..TrajectoryLimits::HRC };
        let seq = hrc_sequence();
        let traj = Trajectory::new(&seq[..3], &lim).unwrap();
        check_invariants(&traj, &seq[..3], &lim);
        let jmax = lim.a_max / lim.jerk_time;
        for w in traj.samples().windows(2) {
            for j in 0..6 {
                let dx = w[1].x[j] - w[0].x[j] - 0.5 * lim.ts * (w[0].xd[j] + w[1].xd[j]);
                let dv = w[1].xd[j] - w[0].xd[j] - 0.5 * lim.ts * (w[0].xdd[j] + w[1].xdd[j]);
                assert!(dx.abs() < lim.a_max * lim.ts.powi(2), "x/ẋ at {}: {dx}", w[0].t);
                assert!(dv.abs() < 2.0 * jmax * lim.ts.powi(2), "ẋ/ẍ at {}: {dv}", w[0].t);
            }
        }
    }

    #[test]
    fn repeated_poses_are_skipped_and_inputs_validated() {
        let a = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
        let b = [0.2, 0.0, 1.0, 0.0, 0.0, 0.1];
        let lim = TrajectoryLimits::HRC;
        let traj = Trajectory::new(&[a, a, b, b, a], &lim).unwrap();
        assert_eq!(traj.segments().len(), 2);
        assert_eq!(traj.key_poses(), &[a, b]);
        assert_eq!(traj.sequence(), &[0, 0, 1, 1, 0]);
        check_invariants(&traj, &[a, a, b, b, a], &lim);

        assert_eq!(Trajectory::new(&[a], &lim), Err(TrajectoryError::TooFewPoses(1)));
        assert_eq!(Trajectory::new(&[a, a], &lim), Err(TrajectoryError::NoMotion));
        let mut bad = b;
        bad[4] = f64::NAN;
        assert!(matches!(
            Trajectory::new(&[a, bad], &lim),
            Err(TrajectoryError::NonFinitePose { index: 1, .. })
        ));
        for (name, l) in [
            ("v_max", TrajectoryLimits { v_max: 0.0, ..lim }),
            ("a_max", TrajectoryLimits { a_max: f64::INFINITY, ..lim }),
            ("jerk_time", TrajectoryLimits { jerk_time: -1.0, ..lim }),
            ("ts", TrajectoryLimits { ts: f64::NAN, ..lim }),
        ] {
            match Trajectory::new(&[a, b], &l) {
                Err(TrajectoryError::InvalidLimit { name: n, .. }) => assert_eq!(n, name),
                other => panic!("{name}: {other:?}"),
            }
        }
        let far = [1e12, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert!(matches!(Trajectory::new(&[a, far], &lim), Err(TrajectoryError::TooManySamples(_))));
    }

    #[test]
    fn tiny_segment_keeps_limits() {
        // T_1 far below Ts: the timing guard keeps T_1′ ≥ T_1 > 0.
        let lim = TrajectoryLimits { v_max: 1.0, a_max: 2.0, jerk_time: 0.5, ts: 0.5 };
        let a = [0.0; 6];
        let b = [1e-12, 0.0, 0.0, 0.0, 0.0, 0.0];
        let traj = Trajectory::new(&[a, b], &lim).unwrap();
        let seg = traj.segments()[0];
        assert!(seg.profile.t1 >= seg.t1_min && seg.profile.t1 > 0.0);
        check_invariants(&traj, &[a, b], &lim);
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]
        #[test]
        fn random_sequences_respect_limits(
            poses in prop::collection::vec(prop::array::uniform6(-0.5f64..0.5), 2..6),
            repeat in 0usize..4,
            v_max in 0.2f64..2.0,
            a_max in 0.5f64..10.0,
            jerk_time in 0.002f64..0.05,
            ts in 0.002f64..0.02,
        ) {
            let mut seq = poses.clone();
            // Revisit an earlier pose to exercise the distinct-pose bookkeeping.
            seq.push(poses[repeat % poses.len()]);
            let lim = TrajectoryLimits { v_max, a_max, jerk_time, ts };
            let traj = Trajectory::new(&seq, &lim).unwrap();
            check_invariants(&traj, &seq, &lim);
            for seg in traj.segments() {
                let p = seg.profile;
                let m = (((seg.t1_min + p.t2 + p.tv) / ts) - 1e-9).ceil() as usize;
                prop_assert_eq!(seg.samples, m);
                // Every sample lies on the straight line X_k + ΔX·s, s ∈ [0, 1].
                let from = traj.key_poses()[seg.from];
                for i in 1..seg.samples {
                    let smp = &traj.samples()[seg.first_sample + i];
                    let s = p.eval(i as f64 * ts).s;
                    prop_assert!((-1e-12..=1.0 + 1e-12).contains(&s));
                    for j in 0..6 {
                        prop_assert!((smp.x[j] - (from[j] + seg.delta[j] * s)).abs() < 1e-12);
                    }
                }
            }
        }
    }
}
