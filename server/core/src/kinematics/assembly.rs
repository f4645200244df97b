//! Assembly modes at the IK points (docs/model.md §2.3): discovery of up to two IK branches per leg at
//! the first point, per-leg tracks of every branch through the remaining points, recombination of
//! the branches into deduplicated assembly modes with their index and elbow signs.
//!
//! Legs of a parallel robot close independently, so a mode is one track per leg: at most 2 × 6
//! tracks serve all ≤ 64 modes, and per-leg checks can run once per track and be composed per
//! mode ([`AssemblyMode::tracks`]). All storage lives in an [`AssemblyWorkspace`] that is
//! allocated once for the number of IK points and reused for every particle; a solve is a pure
//! function of (robot, points, seed, options).

use nalgebra::Vector3;

use super::leg_fk::LegFrames;
pub use super::leg_ik::IK_ALL_SINGULAR_COND;
use super::leg_ik::{
    IkRestarts, LEG_IK_MAX_ITER, LegIkFailureKind, PURPOSE_DISCOVERY_START, PURPOSE_LEG_IK_RESTART,
    PURPOSE_TRACK_RESTART, RestartSeed, leg_ik_restarts_until, random_start,
};
use super::reach::LegReach;
use crate::math::Pose;
use crate::memory::{AllocError, bytes_of, try_vec};
use crate::robot::{JointLimits, Robot};

/// Which assembly modes a task admits (docs/model.md §2.3, paper §3).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AssemblyFilter {
    /// Every mode (default).
    #[default]
    All,
    /// All elbow signs `s_i ∈ {+1, 0}`.
    ElbowOut,
    /// All elbow signs `s_i ∈ {−1, 0}`.
    ElbowIn,
    /// Signs `(+,−,+,−,+,−)` or the negation (0 matches both).
    Alternating,
}

/// Default number of random discovery starts `N_r` (`ik_random_starts`, docs/model.md §2.3).
pub const DEFAULT_IK_RANDOM_STARTS: usize = 30;
/// Random restarts per leg IK at the first IK point (docs/model.md §2.2).
pub const RESTARTS_FIRST_POINT: usize = 20;
/// Random restarts per leg IK at the later IK points (docs/model.md §2.2).
pub const RESTARTS_LATER_POINTS: usize = 15;
/// Two leg solutions are different branches if some joint point differs by more than this
/// fraction of `L_leg` (docs/model.md §2.3 step 2).
pub const BRANCH_DISTANCE_RATIO: f64 = 0.05;
/// Modes whose joint positions agree within this distance (m) at every point are duplicates
/// (docs/model.md §2.3 step 4).
pub const DUPLICATE_MODE_TOL: f64 = 1e-5;
/// Elbow offsets `|(Q − F)·u_r|` up to this fraction of `L_leg` give the elbow sign 0 (docs/model.md §2.3).
pub const ELBOW_SIGN_RATIO: f64 = 0.01;
/// Branches kept per leg.
pub const MAX_BRANCHES: usize = 2;
/// Tracks of one robot: [`MAX_BRANCHES`] per leg.
pub const MAX_TRACKS: usize = 6 * MAX_BRANCHES;
/// Upper bound on the number of assembly modes (`2⁶`).
pub const MAX_MODES: usize = 64;

/// Horizontal distances (m) below this count as "on the axis `z_0`" in the elbow-sign rule.
const AXIS_TOL: f64 = 1e-9;

/// Index of the track of branch `branch` (0, 1) of leg `leg` (0-based): `2·leg + branch`.
#[inline]
pub const fn track_id(leg: usize, branch: usize) -> usize {
    MAX_BRANCHES * leg + branch
}

/// Options of the assembly-mode search (docs/model.md §2.2, §2.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AssemblyOptions {
    /// Random discovery starts `N_r` after the zero start (`ik_random_starts`, default 30).
    pub random_starts: usize,
    /// Restarts per leg IK at the first point (default 20).
    pub restarts_first_point: usize,
    /// Restarts per leg IK at later points (default 15).
    pub restarts_later_points: usize,
    /// Task option `assembly`: which elbow-sign patterns match ([`AssemblyMode::n_mismatch`]).
    pub filter: AssemblyFilter,
    /// Joint limits for the restart draws and solutions (`None` in synthesis).
    pub limits: Option<JointLimits>,
    /// Use the reach conditions ([`LegReach::excludes`]) to cut short the restarts of leg IKs that
    /// cannot succeed (default). The modes and every stage are the same without; only the attempt
    /// counts and `min_cond` of proven failures differ.
    pub reach_proofs: bool,
}

impl Default for AssemblyOptions {
    fn default() -> Self {
        Self {
            random_starts: DEFAULT_IK_RANDOM_STARTS,
            restarts_first_point: RESTARTS_FIRST_POINT,
            restarts_later_points: RESTARTS_LATER_POINTS,
            filter: AssemblyFilter::All,
            limits: None,
            reach_proofs: true,
        }
    }
}

/// Why a track stopped: its leg IK failed at `point` from the previous solution and all
/// restarts; points `point..N` count as failed (docs/model.md §2.3 step 3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackFailure {
    /// 0-based IK point index of the failure (≥ 1).
    pub point: usize,
    /// Failure kind of the last attempt.
    pub kind: LegIkFailureKind,
    /// Attempts made at that point (1 + restarts; fewer when the leg was proven unreachable there
    /// ([`LegReach::excludes`]) and an attempt with `cond ≤ 1e10` settled `ref_ik_failed`).
    pub attempts: usize,
    /// Smallest `cond(Φ_q,i)` over the failed attempts (> [`IK_ALL_SINGULAR_COND`]: all singular;
    /// exact in that case).
    pub min_cond: f64,
}

/// The solutions of one leg branch at the IK points, from the first point up to its failure.
#[derive(Clone, Debug)]
pub struct Track {
    q: Vec<[f64; 6]>,
    frames: Vec<LegFrames>,
    solved: usize,
    failure: Option<TrackFailure>,
    elbow_sign: i8,
}

impl Track {
    /// A track without storage.
    const EMPTY: Self = Self { q: Vec::new(), frames: Vec::new(), solved: 0, failure: None, elbow_sign: 0 };

    fn try_with_capacity(n: usize) -> Result<Self, AllocError> {
        Ok(Self {
            q: try_vec("assembly-track joint angles", n, [0.0; 6])?,
            frames: try_vec("assembly-track leg frames", n, LegFrames::default())?,
            ..Self::EMPTY
        })
    }

    fn ensure(&mut self, n: usize) {
        if self.q.len() < n {
            self.q.resize(n, [0.0; 6]);
            self.frames.resize(n, LegFrames::default());
        }
    }

    /// Joint angles (rad, unwrapped) at IK point `point`; `None` at and after a failure.
    #[inline]
    pub fn q(&self, point: usize) -> Option<&[f64; 6]> {
        (point < self.solved).then(|| &self.q[point])
    }

    /// Leg forward kinematics (leg base frame) at IK point `point`; `None` at and after a failure.
    #[inline]
    pub fn frames(&self, point: usize) -> Option<&LegFrames> {
        (point < self.solved).then(|| &self.frames[point])
    }

    /// Number of points solved from the first one on (= the failed point, or N).
    #[inline]
    pub fn solved_points(&self) -> usize {
        self.solved
    }

    /// The failure that ended the track, `None` if it reached every point.
    #[inline]
    pub fn failure(&self) -> Option<&TrackFailure> {
        self.failure.as_ref()
    }

    /// Elbow sign `s_i ∈ {−1, 0, +1}` of the branch at the first point ([`elbow_sign`]).
    #[inline]
    pub fn elbow_sign(&self) -> i8 {
        self.elbow_sign
    }

    /// Whether both tracks reach the same points and all joint points agree within `tol` (m).
    fn same_as(&self, other: &Track, tol: f64) -> bool {
        self.solved == other.solved
            && (0..self.solved).all(|k| {
                let (a, b) = (&self.frames[k], &other.frames[k]);
                (0..7).all(|j| (a.pos[j] - b.pos[j]).norm() <= tol)
            })
    }
}

/// One deduplicated assembly mode: a branch per leg (docs/model.md §2.3 steps 4–5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AssemblyMode {
    /// `assembly_mode = Σ b_i 2^(i−1)` (0..63).
    pub index: usize,
    /// Branch `b_i` per leg (0 = elbow-out branch if the branches differ in elbow sign, else the
    /// first found).
    pub branches: [u8; 6],
    /// Elbow sign `s_i` per leg at the first point.
    pub elbow_signs: [i8; 6],
    /// Legs whose elbow sign does not match the task's `assembly` filter (0 for `all`;
    /// `ref_assembly_mode` uses `n_mismatch/6`, docs/model.md §5.2).
    pub n_mismatch: usize,
    /// First IK point (0-based) at which a leg of the mode failed; `None` if all points close.
    pub first_failed_point: Option<usize>,
    /// Failed IK points `n_fail` (the first failed one and all later ones; `ref_ik_failed`).
    pub n_failed: usize,
    /// Legs whose track failed at [`Self::first_failed_point`].
    pub failed_legs: [bool; 6],
    /// Smallest `cond(Φ_q,i)` over all failed attempts of those legs at that point (∞ if none).
    pub failure_min_cond: f64,
}

impl AssemblyMode {
    /// Track index ([`track_id`]) of leg `leg` (0-based).
    #[inline]
    pub fn track(&self, leg: usize) -> usize {
        track_id(leg, usize::from(self.branches[leg]))
    }

    /// Track indices of all legs, to compose per-track checks.
    #[inline]
    pub fn tracks(&self) -> [usize; 6] {
        std::array::from_fn(|i| self.track(i))
    }

    /// Whether the elbow signs match the `assembly` filter.
    #[inline]
    pub fn matches_filter(&self) -> bool {
        self.n_mismatch == 0
    }

    /// Whether every IK point closes.
    #[inline]
    pub fn is_complete(&self) -> bool {
        self.first_failed_point.is_none()
    }

    /// Whether the IK failed and every failed attempt at the failed point was singular
    /// (`cond(Φ_q,i) > 1e10`, `ref_ik_all_singular`, docs/model.md §5.2).
    #[inline]
    pub fn all_singular(&self) -> bool {
        self.first_failed_point.is_some() && self.failure_min_cond > IK_ALL_SINGULAR_COND
    }
}

/// Discovery found no solution for some leg at the first point: `ref_ik_failed` at all points
/// (docs/model.md §2.3 step 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiscoveryFailure {
    /// 1-based index of the first leg without any solution.
    pub leg: usize,
    /// All legs without a solution (after an early exit only leg 1 is known).
    pub failed_legs: [bool; 6],
    /// Leg 1 failed from the zero start and its restarts; no other start was tried.
    pub early_exit: bool,
    /// The failure of leg [`Self::leg`] was proven before any attempt ([`LegReach::excludes`]) and
    /// the search stopped at its first failed attempt with `cond ≤ 1e10`, which settles the stage
    /// (`ref_ik_failed`); `failed_legs` then lists the legs proven unreachable.
    pub proven: bool,
    /// Discovery starts tried (1 after an early exit, `1 + N_r` unless [`Self::proven`]).
    pub starts: usize,
    /// Smallest `cond(Φ_q,i)` over all failed attempts of the failed legs (over the attempts made
    /// if [`Self::proven`], then `≤ 1e10`; exact whenever [`Self::all_singular`]).
    pub min_cond: f64,
    /// Number of IK points N, all of which count as failed.
    pub n_points: usize,
}

impl DiscoveryFailure {
    /// Whether every failed attempt was singular (`cond(Φ_q,i) > 1e10`, `ref_ik_all_singular`).
    #[inline]
    pub fn all_singular(&self) -> bool {
        self.min_cond > IK_ALL_SINGULAR_COND
    }
}

/// Why no assembly modes exist.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum AssemblyError {
    /// The IK point list is empty.
    #[error("the IK point list is empty")]
    NoPoints,
    /// A leg has no solution at the first point.
    #[error("leg {} has no IK solution at the first point", .0.leg)]
    Discovery(DiscoveryFailure),
}

/// Per-leg discovery statistics of the last solve.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LegDiscovery {
    /// Converged solutions found over all starts.
    pub solutions: usize,
    /// Branches kept (0..2).
    pub branches: usize,
    /// Whether the two branches are the same track within [`DUPLICATE_MODE_TOL`] (then only
    /// modes with `b_i = 0` are kept).
    pub duplicate_branches: bool,
    /// Largest joint-point distance of the second branch from the first (m; 0 if one branch).
    pub branch_distance: f64,
}

/// Preallocated storage of the assembly-mode search, reused across particles (docs/model.md §10.2).
#[derive(Clone, Debug)]
pub struct AssemblyWorkspace {
    n_points: usize,
    tracks: [Track; MAX_TRACKS],
    legs: [LegDiscovery; 6],
    modes: [AssemblyMode; MAX_MODES],
    n_modes: usize,
}

const EMPTY_MODE: AssemblyMode = AssemblyMode {
    index: 0,
    branches: [0; 6],
    elbow_signs: [0; 6],
    n_mismatch: 0,
    first_failed_point: None,
    n_failed: 0,
    failed_legs: [false; 6],
    failure_min_cond: f64::INFINITY,
};

impl AssemblyWorkspace {
    /// Storage for up to `n_points` IK points (more are accepted, at the cost of one allocation).
    ///
    /// # Panics
    /// If the storage cannot be allocated; [`AssemblyWorkspace::try_new`] returns the error.
    pub fn new(n_points: usize) -> Self {
        Self::try_new(n_points).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Like [`AssemblyWorkspace::new`], or the [`AllocError`] when the
    /// [`AssemblyWorkspace::heap_bytes`] cannot be allocated.
    pub fn try_new(n_points: usize) -> Result<Self, AllocError> {
        let mut tracks = [Track::EMPTY; MAX_TRACKS];
        for track in &mut tracks {
            *track = Track::try_with_capacity(n_points)?;
        }
        Ok(Self {
            n_points: 0,
            tracks,
            legs: [LegDiscovery::default(); 6],
            modes: [EMPTY_MODE; MAX_MODES],
            n_modes: 0,
        })
    }

    /// Heap bytes of the storage for `n_points` IK points: per track and point the joint angles
    /// and leg frames.
    pub fn heap_bytes(n_points: usize) -> u64 {
        MAX_TRACKS as u64 * (bytes_of::<[f64; 6]>(n_points) + bytes_of::<LegFrames>(n_points))
    }

    /// Number of IK points of the last solve.
    #[inline]
    pub fn n_points(&self) -> usize {
        self.n_points
    }

    /// The deduplicated modes of the last successful solve, ascending by index.
    #[inline]
    pub fn modes(&self) -> &[AssemblyMode] {
        &self.modes[..self.n_modes]
    }

    /// The mode with `assembly_mode == index`, if it exists.
    pub fn mode(&self, index: usize) -> Option<&AssemblyMode> {
        self.modes().iter().find(|m| m.index == index)
    }

    /// Track `id` ([`track_id`]) if its branch exists.
    #[inline]
    pub fn track(&self, id: usize) -> Option<&Track> {
        let leg = id / MAX_BRANCHES;
        (leg < 6 && id % MAX_BRANCHES < self.legs[leg].branches).then(|| &self.tracks[id])
    }

    /// Discovery statistics of leg `leg` (0-based).
    #[inline]
    pub fn leg_discovery(&self, leg: usize) -> &LegDiscovery {
        &self.legs[leg]
    }

    /// Joint angles of all legs of `mode` at IK point `point`; `None` if a leg failed there.
    pub fn mode_q(&self, mode: &AssemblyMode, point: usize) -> Option<[[f64; 6]; 6]> {
        let mut q = [[0.0; 6]; 6];
        for (i, qi) in q.iter_mut().enumerate() {
            *qi = *self.tracks[mode.track(i)].q(point)?;
        }
        Some(q)
    }

    /// Copies the leg frames of `mode` at `point` into `out`; `false` (and `out` partly
    /// written) if a leg failed there.
    pub fn mode_frames(&self, mode: &AssemblyMode, point: usize, out: &mut [LegFrames; 6]) -> bool {
        for (i, f) in out.iter_mut().enumerate() {
            match self.tracks[mode.track(i)].frames(point) {
                Some(src) => *f = *src,
                None => return false,
            }
        }
        true
    }

    /// Finds the assembly modes of `robot` at the IK points `points` (end-effector poses in
    /// frame 0) for the particle seed `seed` ([`super::leg_ik::particle_seed`]) (docs/model.md §2.3).
    /// Returns the number of distinct modes ([`Self::modes`]).
    ///
    /// 1. Discovery at point 1: start 0 solves every leg from zeros; starts 1..N_r draw leg 1
    ///    uniformly (stream `[PURPOSE_DISCOVERY_START, s, 0, 1, 0]`) and start legs 2..6 from
    ///    leg 1's solution (from the draw if leg 1 failed). Every leg IK has
    ///    `restarts_first_point` restarts (stream `[PURPOSE_LEG_IK_RESTART, s, 0, leg, r]`).
    ///    Legs are independent; leg 1 failing at start 0 ends the search (early exit). A leg whose
    ///    target violates a reach condition ([`LegReach::excludes`]) cannot succeed, so discovery
    ///    fails whatever the others do; its attempts run right after leg 1's, and the first one
    ///    with `cond(Φ_q,i) ≤ 1e10` ends the search, which is then `ref_ik_failed` as the full
    ///    search would find.
    /// 2. Branches: the first solution of a leg, and the solution farthest from it if some joint
    ///    point differs by more than `0.05·L_leg` (ties: the earlier one).
    /// 3. Tracks: each branch continues through points 2..N from the previous solution with
    ///    `restarts_later_points` restarts (stream `[PURPOSE_TRACK_RESTART, b, k, leg, r]`); at a
    ///    point the leg provably cannot reach, the restarts stop at the first failed attempt with
    ///    `cond ≤ 1e10` (it settles that the track's failure is not all singular).
    /// 4. Modes: every branch combination in ascending index; a leg whose two tracks agree
    ///    within 1e-5 m at every point contributes only `b = 0` (the duplicates' lower index).
    pub fn solve(
        &mut self,
        robot: &Robot,
        points: &[Pose],
        seed: u64,
        options: &AssemblyOptions,
    ) -> Result<usize, AssemblyError> {
        self.reset(points.len());
        if points.is_empty() {
            return Err(AssemblyError::NoPoints);
        }
        let reach = robot.legs.each_ref().map(LegReach::new);
        self.discover(robot, &reach, &points[0], seed, options)?;
        self.order_branches(robot);
        self.follow_tracks(robot, &reach, points, seed, options);
        self.recombine(options.filter);
        Ok(self.n_modes)
    }

    fn reset(&mut self, n: usize) {
        self.n_points = n;
        for t in &mut self.tracks {
            t.ensure(n);
            t.solved = 0;
            t.failure = None;
            t.elbow_sign = 0;
        }
        self.legs = [LegDiscovery::default(); 6];
        self.n_modes = 0;
    }

    fn discover(
        &mut self,
        robot: &Robot,
        reach: &[LegReach; 6],
        first: &Pose,
        seed: u64,
        options: &AssemblyOptions,
    ) -> Result<(), AssemblyError> {
        let t_0_p = robot.platform_pose(first);
        let targets: [Pose; 6] = std::array::from_fn(|i| robot.leg_target(i, &t_0_p));
        let proven: [bool; 6] =
            std::array::from_fn(|i| options.reach_proofs && reach[i].excludes(&targets[i]));
        let order = leg_order(&proven);
        let limits = options.limits.as_ref();
        let mut frames = LegFrames::default();
        let mut failed_cond = [f64::INFINITY; 6];
        for s in 0..=options.random_starts {
            let restarts = IkRestarts {
                count: options.restarts_first_point,
                limits: options.limits,
                seed: RestartSeed { seed, purpose: PURPOSE_LEG_IK_RESTART, start: s as u64, point: 0 },
            };
            let draw = if s == 0 {
                [0.0; 6]
            } else {
                let stream =
                    RestartSeed { seed, purpose: PURPOSE_DISCOVERY_START, start: s as u64, point: 0 };
                random_start(&mut stream.stream(1, 0), limits)
            };
            let mut leg1 = None;
            for i in order {
                let q0 = if i == 0 || s == 0 { draw } else { leg1.unwrap_or(draw) };
                match leg_ik_restarts_until(
                    &robot.legs[i],
                    &targets[i],
                    &q0,
                    LEG_IK_MAX_ITER,
                    &restarts,
                    i + 1,
                    &mut frames,
                    || decisive_cond(proven[i]),
                ) {
                    Ok(sol) => {
                        if i == 0 {
                            leg1 = Some(sol.q);
                        }
                        self.offer(i, &sol.q, &frames, BRANCH_DISTANCE_RATIO * robot.legs[i].reach());
                    }
                    Err(f) => {
                        failed_cond[i] = failed_cond[i].min(f.min_cond);
                        if s == 0 && i == 0 {
                            let mut failed_legs = [false; 6];
                            failed_legs[0] = true;
                            return Err(AssemblyError::Discovery(DiscoveryFailure {
                                leg: 1,
                                failed_legs,
                                early_exit: true,
                                proven: proven[0],
                                starts: 1,
                                min_cond: f.min_cond,
                                n_points: self.n_points,
                            }));
                        }
                        if proven[i] && f.min_cond <= IK_ALL_SINGULAR_COND {
                            return Err(AssemblyError::Discovery(DiscoveryFailure {
                                leg: i + 1,
                                failed_legs: proven,
                                early_exit: false,
                                proven: true,
                                starts: s + 1,
                                min_cond: f.min_cond,
                                n_points: self.n_points,
                            }));
                        }
                    }
                }
            }
        }
        let failed_legs: [bool; 6] = std::array::from_fn(|i| self.legs[i].branches == 0);
        if let Some(leg) = failed_legs.iter().position(|&f| f) {
            let min_cond =
                (0..6).filter(|&i| failed_legs[i]).fold(f64::INFINITY, |m, i| m.min(failed_cond[i]));
            return Err(AssemblyError::Discovery(DiscoveryFailure {
                leg: leg + 1,
                failed_legs,
                early_exit: false,
                proven: false,
                starts: 1 + options.random_starts,
                min_cond,
                n_points: self.n_points,
            }));
        }
        Ok(())
    }

    /// Offers a converged solution of leg `leg` at the first point to its branch set.
    fn offer(&mut self, leg: usize, q: &[f64; 6], frames: &LegFrames, min_distance: f64) {
        let stats = &mut self.legs[leg];
        stats.solutions += 1;
        let first = track_id(leg, 0);
        if stats.branches == 0 {
            store_first(&mut self.tracks[first], q, frames);
            stats.branches = 1;
            return;
        }
        let reference = &self.tracks[first].frames[0];
        let d = (0..7).fold(0.0_f64, |m, j| m.max((frames.pos[j] - reference.pos[j]).norm()));
        if d > min_distance && d > stats.branch_distance {
            store_first(&mut self.tracks[track_id(leg, 1)], q, frames);
            stats.branches = 2;
            stats.branch_distance = d;
        }
    }

    /// Elbow signs of all branches; b = 0 becomes the more outward branch when the signs differ.
    fn order_branches(&mut self, robot: &Robot) {
        for leg in 0..6 {
            for b in 0..self.legs[leg].branches {
                let t = &mut self.tracks[track_id(leg, b)];
                t.elbow_sign = elbow_sign(robot, leg, &t.frames[0]);
            }
            if self.legs[leg].branches == 2 {
                let (b0, b1) = (track_id(leg, 0), track_id(leg, 1));
                if self.tracks[b0].elbow_sign < self.tracks[b1].elbow_sign {
                    self.tracks.swap(b0, b1);
                }
            }
        }
    }

    fn follow_tracks(
        &mut self,
        robot: &Robot,
        reach: &[LegReach; 6],
        points: &[Pose],
        seed: u64,
        options: &AssemblyOptions,
    ) {
        let mut frames = LegFrames::default();
        for (k, pose) in points.iter().enumerate().skip(1) {
            let t_0_p = robot.platform_pose(pose);
            for leg in 0..6 {
                let branches = self.legs[leg].branches;
                if (0..branches).all(|b| self.tracks[track_id(leg, b)].failure.is_some()) {
                    continue;
                }
                let target = robot.leg_target(leg, &t_0_p);
                // Evaluated at the first failed attempt of the leg at this point, once.
                let mut proven = None;
                for b in 0..branches {
                    let track = &mut self.tracks[track_id(leg, b)];
                    if track.failure.is_some() {
                        continue;
                    }
                    let restarts = IkRestarts {
                        count: options.restarts_later_points,
                        limits: options.limits,
                        seed: RestartSeed {
                            seed,
                            purpose: PURPOSE_TRACK_RESTART,
                            start: b as u64,
                            point: k as u64,
                        },
                    };
                    let q0 = track.q[k - 1];
                    match leg_ik_restarts_until(
                        &robot.legs[leg],
                        &target,
                        &q0,
                        LEG_IK_MAX_ITER,
                        &restarts,
                        leg + 1,
                        &mut frames,
                        || {
                            let p = *proven
                                .get_or_insert_with(|| options.reach_proofs && reach[leg].excludes(&target));
                            decisive_cond(p)
                        },
                    ) {
                        Ok(sol) => {
                            track.q[k] = sol.q;
                            track.frames[k] = frames;
                            track.solved = k + 1;
                        }
                        Err(f) => {
                            track.failure = Some(TrackFailure {
                                point: k,
                                kind: f.last.kind,
                                attempts: f.attempts,
                                min_cond: f.min_cond,
                            });
                        }
                    }
                }
            }
        }
    }

    fn recombine(&mut self, filter: AssemblyFilter) {
        let mut distinct = [1usize; 6];
        for (leg, stats) in self.legs.iter_mut().enumerate() {
            if stats.branches == 2 {
                let (a, b) = (&self.tracks[track_id(leg, 0)], &self.tracks[track_id(leg, 1)]);
                stats.duplicate_branches = a.same_as(b, DUPLICATE_MODE_TOL);
                distinct[leg] = if stats.duplicate_branches { 1 } else { 2 };
            }
        }
        let n = self.n_points;
        self.n_modes = 0;
        for index in 0..MAX_MODES {
            let branches: [u8; 6] = std::array::from_fn(|i| ((index >> i) & 1) as u8);
            if (0..6).any(|i| usize::from(branches[i]) >= distinct[i]) {
                continue;
            }
            let mut mode = AssemblyMode { index, branches, ..EMPTY_MODE };
            for leg in 0..6 {
                let t = &self.tracks[mode.track(leg)];
                mode.elbow_signs[leg] = t.elbow_sign;
                if let Some(f) = &t.failure {
                    match mode.first_failed_point {
                        Some(p) if p < f.point => {}
                        Some(p) if p == f.point => {
                            mode.failed_legs[leg] = true;
                            mode.failure_min_cond = mode.failure_min_cond.min(f.min_cond);
                        }
                        _ => {
                            mode.first_failed_point = Some(f.point);
                            mode.failed_legs = [false; 6];
                            mode.failed_legs[leg] = true;
                            mode.failure_min_cond = f.min_cond;
                        }
                    }
                }
            }
            mode.n_failed = mode.first_failed_point.map_or(0, |p| n - p);
            mode.n_mismatch = filter_mismatch(filter, &mode.elbow_signs);
            self.modes[self.n_modes] = mode;
            self.n_modes += 1;
        }
    }
}

/// Order of the legs within a discovery start: leg 1 (its solution starts the others), then the
/// legs proven unreachable (one of their failed attempts can decide the search), then the rest.
/// Legs are independent within a start, so the order changes no result.
fn leg_order(proven: &[bool; 6]) -> [usize; 6] {
    let mut order = [0; 6];
    let rest = (1..6).filter(|&i| proven[i]).chain((1..6).filter(|&i| !proven[i]));
    for (slot, i) in order[1..].iter_mut().zip(rest) {
        *slot = i;
    }
    order
}

/// Early-stop threshold of [`leg_ik_restarts_until`] for a leg IK whose failure is proven
/// ([`LegReach::excludes`]): a failed attempt with `cond ≤ 1e10` settles `ref_ik_failed` against
/// `ref_ik_all_singular`. Otherwise 0 (every attempt runs).
#[inline]
fn decisive_cond(proven: bool) -> f64 {
    if proven { IK_ALL_SINGULAR_COND } else { 0.0 }
}

fn store_first(track: &mut Track, q: &[f64; 6], frames: &LegFrames) {
    track.q[0] = *q;
    track.frames[0] = *frames;
    track.solved = 1;
}

/// Elbow sign `s_i` of leg `leg` (0-based) with forward kinematics `frames` (docs/model.md §2.3):
/// `Q` = distinct joint point other than `A_i`, `B_i` farthest from the line `A_iB_i` (ties: the
/// first in chain order), `F` its foot, `u_r` the horizontal (⟂ `z_0`) unit vector from the axis
/// `z_0` to `F` (to `A_i` if `F` is on the axis); `s_i = sign((Q − F)·u_r)` if
/// `|(Q − F)·u_r| > 0.01·L_leg`, else 0. Legs without an intermediate joint point give 0.
pub fn elbow_sign(robot: &Robot, leg: usize, frames: &LegFrames) -> i8 {
    let dh = &robot.legs[leg];
    let base = &robot.base_frames[leg];
    let (idx, n) = dh.distinct_points();
    if n < 3 {
        return 0;
    }
    let a = base.transform_point(&frames.pos[0]);
    let b = base.transform_point(&frames.pos[6]);
    let ab = b - a;
    let len2 = ab.norm_squared();
    let mut best: Option<(Vector3<f64>, Vector3<f64>)> = None;
    let mut best_d = -1.0;
    for &j in &idx[1..n - 1] {
        let p = base.transform_point(&frames.pos[j]);
        let t = if len2 > 0.0 { (p - a).dot(&ab) / len2 } else { 0.0 };
        let foot = a + ab * t;
        let d = (p - foot).norm();
        if d > best_d {
            best_d = d;
            best = Some((p, foot));
        }
    }
    let Some((q, foot)) = best else { return 0 };
    let mut u = Vector3::new(foot[0], foot[1], 0.0);
    if u.norm() < AXIS_TOL {
        u = Vector3::new(a[0], a[1], 0.0);
    }
    let norm = u.norm();
    if norm.is_nan() || norm < AXIS_TOL {
        return 0;
    }
    let offset = (q - foot).dot(&u) / norm;
    if offset.abs() > ELBOW_SIGN_RATIO * dh.reach() { if offset > 0.0 { 1 } else { -1 } } else { 0 }
}

/// Number of legs whose elbow sign violates the `assembly` filter (docs/model.md §2.3): `all` → 0;
/// `elbow_out` → legs with `s_i = −1`; `elbow_in` → legs with `s_i = +1`; `alternating` → the
/// fewer mismatches of `(+,−,+,−,+,−)` and its negation (0 matches both).
pub fn filter_mismatch(filter: AssemblyFilter, signs: &[i8; 6]) -> usize {
    let count =
        |bad: &dyn Fn(usize, i8) -> bool| signs.iter().enumerate().filter(|&(i, &s)| bad(i, s)).count();
    match filter {
        AssemblyFilter::All => 0,
        AssemblyFilter::ElbowOut => count(&|_, s| s < 0),
        AssemblyFilter::ElbowIn => count(&|_, s| s > 0),
        AssemblyFilter::Alternating => {
            let pattern = |i: usize| if i.is_multiple_of(2) { 1 } else { -1 };
            let a = count(&|i, s| s != 0 && s != pattern(i));
            let b = count(&|i, s| s != 0 && s != -pattern(i));
            a.min(b)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::case_a::{CASE_A_POSE, CASE_A_Q, case_a};
    use crate::fixtures::robots::{CHAIN_STRUCTURES, assemble, chain_robot, frames_of, pose_path};
    use crate::kinematics::closure::closure_residual;
    use crate::kinematics::leg_fk::leg_fk;
    use crate::kinematics::leg_ik::particle_seed;

    /// `n` IK points along the test path through `x0` (the first is `x0`).
    fn points_near(x0: &[f64; 6], n: usize) -> Vec<Pose> {
        (0..n).map(|k| Pose::from_xyz_euler(&pose_path(x0, 0.3 * k as f64))).collect()
    }

    fn max_point_distance(a: &LegFrames, b: &LegFrames) -> f64 {
        (0..7).fold(0.0_f64, |m, j| m.max((a.pos[j] - b.pos[j]).norm()))
    }

    /// Everything a solve produced, bit for bit.
    fn snapshot(ws: &AssemblyWorkspace) -> Vec<u64> {
        let mut out = vec![ws.n_points() as u64, ws.modes().len() as u64];
        for m in ws.modes() {
            out.extend([
                m.index as u64,
                m.n_mismatch as u64,
                m.n_failed as u64,
                m.failure_min_cond.to_bits(),
            ]);
            out.extend(m.elbow_signs.map(|s| s as u64));
            out.push(m.first_failed_point.map_or(u64::MAX, |p| p as u64));
        }
        for id in 0..MAX_TRACKS {
            let Some(t) = ws.track(id) else { continue };
            out.extend([id as u64, t.solved_points() as u64, t.elbow_sign() as u64]);
            for k in 0..t.solved_points() {
                out.extend(t.q(k).unwrap().map(f64::to_bits));
            }
        }
        for leg in 0..6 {
            let d = ws.leg_discovery(leg);
            out.extend([d.solutions as u64, d.branches as u64, d.branch_distance.to_bits()]);
        }
        out
    }

    /// The invariants of docs/model.md §2.3 on a solved workspace.
    fn check_modes(name: &str, robot: &Robot, points: &[Pose], ws: &AssemblyWorkspace) {
        let mut expected = 1;
        for leg in 0..6 {
            let d = ws.leg_discovery(leg);
            assert!((1..=2).contains(&d.branches), "{name}");
            if d.branches == 2 {
                let (t0, t1) = (ws.track(track_id(leg, 0)).unwrap(), ws.track(track_id(leg, 1)).unwrap());
                // Distinct branches, b = 0 the more outward one.
                let dist = max_point_distance(t0.frames(0).unwrap(), t1.frames(0).unwrap());
                assert!(dist > BRANCH_DISTANCE_RATIO * robot.legs[leg].reach(), "{name} leg {leg}");
                assert!((dist - d.branch_distance).abs() < 1e-15);
                assert!(t0.elbow_sign() >= t1.elbow_sign(), "{name} leg {leg}");
                expected *= if d.duplicate_branches { 1 } else { 2 };
            }
        }
        assert_eq!(ws.modes().len(), expected, "{name}");
        let mut frames = [LegFrames::default(); 6];
        for (n, m) in ws.modes().iter().enumerate() {
            assert_eq!(m.index, (0..6).map(|i| usize::from(m.branches[i]) << i).sum::<usize>());
            if n > 0 {
                assert!(m.index > ws.modes()[n - 1].index, "ascending indices");
            }
            for leg in 0..6 {
                let t = ws.track(m.track(leg)).unwrap();
                assert_eq!(m.elbow_signs[leg], t.elbow_sign());
                assert_eq!(t.elbow_sign(), elbow_sign(robot, leg, t.frames(0).unwrap()));
            }
            assert_eq!(m.n_mismatch, 0, "filter all");
            for (k, pose) in points.iter().enumerate() {
                if m.first_failed_point.is_some_and(|p| k >= p) {
                    assert!(ws.mode_q(m, k).is_none() && !ws.mode_frames(m, k, &mut frames));
                    continue;
                }
                assert!(ws.mode_frames(m, k, &mut frames));
                let r = closure_residual(robot, pose, &frames);
                assert!(r < 1e-9, "{name} mode {} point {k}: residual {r:e}", m.index);
                let q = ws.mode_q(m, k).unwrap();
                assert_eq!(frames, frames_of(robot, &q));
            }
        }
        // Distinct modes: some leg differs by more than the duplicate tolerance at some point.
        for (a, ma) in ws.modes().iter().enumerate() {
            for mb in &ws.modes()[a + 1..] {
                let differs = (0..6).any(|leg| {
                    let (ta, tb) = (ws.track(ma.track(leg)).unwrap(), ws.track(mb.track(leg)).unwrap());
                    !ta.same_as(tb, DUPLICATE_MODE_TOL)
                });
                assert!(differs, "{name}: modes {} and {} are duplicates", ma.index, mb.index);
            }
        }
    }

    #[test]
    fn case_a_has_64_modes_including_the_reference_solution() {
        let robot = case_a();
        let points = points_near(&CASE_A_POSE, 4);
        let mut ws = AssemblyWorkspace::new(points.len());
        let n = ws.solve(&robot, &points, particle_seed("6-RUS:G6P4", &[1.0]), &AssemblyOptions::default());
        assert_eq!(n, Ok(64));
        check_modes("Case A", &robot, &points, &ws);
        assert!(ws.modes().iter().all(AssemblyMode::is_complete));
        // Every RUS leg has an outward and an inward crank branch.
        for leg in 0..6 {
            let signs = [0, 1].map(|b| ws.track(track_id(leg, b)).unwrap().elbow_sign());
            assert_eq!(signs, [1, -1], "leg {}", leg + 1);
        }
        // The printed reference solution (docs/model.md §8.2) is one of the modes, with its elbow signs.
        let reference = frames_of(&robot, &CASE_A_Q);
        let mode = ws
            .modes()
            .iter()
            .find(|m| {
                (0..6).all(|i| {
                    max_point_distance(ws.track(m.track(i)).unwrap().frames(0).unwrap(), &reference[i]) < 1e-6
                })
            })
            .expect("reference solution among the modes");
        for i in 0..6 {
            assert_eq!(mode.elbow_signs[i], elbow_sign(&robot, i, &reference[i]));
            assert_eq!(mode.branches[i], u8::from(mode.elbow_signs[i] < 0));
        }
        // Index examples of docs/model.md §2.3: 0 = all out, 63 = all in, 42 = legs 2, 4, 6 in.
        assert_eq!(ws.mode(0).unwrap().elbow_signs, [1; 6]);
        assert_eq!(ws.mode(63).unwrap().elbow_signs, [-1; 6]);
        assert_eq!(ws.mode(42).unwrap().elbow_signs, [1, -1, 1, -1, 1, -1]);
    }

    #[test]
    fn assembly_filter_counts_mismatching_legs_per_mode() {
        let robot = case_a();
        let points = points_near(&CASE_A_POSE, 2);
        let mut ws = AssemblyWorkspace::new(2);
        let seed = particle_seed("6-RUS:G6P4", &[2.0]);
        for (filter, m0, m63, m42, m21) in [
            (AssemblyFilter::ElbowOut, 0, 6, 3, 3),
            (AssemblyFilter::ElbowIn, 6, 0, 3, 3),
            (AssemblyFilter::Alternating, 3, 3, 0, 0),
        ] {
            let options = AssemblyOptions { filter, ..Default::default() };
            assert_eq!(ws.solve(&robot, &points, seed, &options), Ok(64));
            let mismatch = |i| ws.mode(i).unwrap().n_mismatch;
            assert_eq!(
                [mismatch(0), mismatch(63), mismatch(42), mismatch(21)],
                [m0, m63, m42, m21],
                "{filter}"
            );
            assert_eq!(
                ws.modes().iter().filter(|m| m.matches_filter()).count(),
                if m42 == 0 { 2 } else { 1 }
            );
        }
    }

    #[test]
    fn chain_robots_give_valid_deduplicated_modes() {
        for name in CHAIN_STRUCTURES {
            let robot = chain_robot(name);
            let (x0, _) = assemble(&robot).expect("reachable test pose");
            let points = points_near(&x0, 4);
            let mut ws = AssemblyWorkspace::new(points.len());
            let n =
                ws.solve(&robot, &points, particle_seed(name, &[0.5]), &AssemblyOptions::default()).unwrap();
            assert!(n >= 16, "{name}: {n} modes");
            check_modes(name, &robot, &points, &ws);
        }
    }

    #[test]
    fn results_are_deterministic_and_independent_of_workspace_reuse() {
        let a = case_a();
        let pa = points_near(&CASE_A_POSE, 3);
        let sa = particle_seed("6-RUS:G6P4", &[0.1, 0.2]);
        let b = chain_robot("6-RUUR:G6P2:mirror");
        let pb = points_near(&assemble(&b).unwrap().0, 6);
        let sb = particle_seed("6-RUUR:G6P2:mirror", &[0.3]);
        let options = AssemblyOptions { random_starts: 10, ..Default::default() };
        let mut fresh = AssemblyWorkspace::new(3);
        fresh.solve(&a, &pa, sa, &options).unwrap();
        let first = snapshot(&fresh);
        // Reused workspace, with a larger point list in between (grows the storage once).
        let mut ws = AssemblyWorkspace::new(3);
        ws.solve(&a, &pa, sa, &options).unwrap();
        assert_eq!(snapshot(&ws), first);
        ws.solve(&b, &pb, sb, &options).unwrap();
        let second = snapshot(&ws);
        assert_eq!(ws.n_points(), 6);
        ws.solve(&a, &pa, sa, &options).unwrap();
        assert_eq!(snapshot(&ws), first);
        ws.solve(&b, &pb, sb, &options).unwrap();
        assert_eq!(snapshot(&ws), second);
        // A failed solve in between leaves nothing behind either.
        let far = [Pose::from_xyz_euler(&[0.0, 0.0, 3.0, 0.0, 0.0, 0.0])];
        assert!(ws.solve(&a, &far, sa, &options).is_err());
        assert!(ws.modes().is_empty());
        ws.solve(&a, &pa, sa, &options).unwrap();
        assert_eq!(snapshot(&ws), first);
    }

    #[test]
    fn unreachable_points_fail_with_counts() {
        let robot = case_a();
        let seed = particle_seed("6-RUS:G6P4", &[3.0]);
        let options = AssemblyOptions { random_starts: 4, ..Default::default() };
        let far = Pose::from_xyz_euler(&[0.0, 0.0, 3.0, 0.0, 0.0, 0.0]);
        let mut ws = AssemblyWorkspace::new(5);
        // Point 3 of 5 unreachable: every track stops there, points 3..5 fail in every mode.
        let mut points = points_near(&CASE_A_POSE, 5);
        points[2] = far;
        assert_eq!(ws.solve(&robot, &points, seed, &options), Ok(64));
        for m in ws.modes() {
            assert_eq!((m.first_failed_point, m.n_failed, m.failed_legs), (Some(2), 3, [true; 6]));
            assert!(m.failure_min_cond.is_finite() && !m.all_singular() && !m.is_complete());
        }
        for id in 0..MAX_TRACKS {
            let t = ws.track(id).unwrap();
            let f = t.failure().unwrap();
            assert_eq!((f.point, t.solved_points()), (2, 2));
            // Proven out of reach: the first attempt with cond ≤ 1e10 settles the failure.
            assert!(f.attempts < 1 + RESTARTS_LATER_POINTS && f.min_cond <= IK_ALL_SINGULAR_COND);
            assert!(t.q(1).is_some() && t.q(2).is_none() && t.frames(4).is_none());
        }
        let full = AssemblyOptions { reach_proofs: false, ..options };
        let mut unproven = AssemblyWorkspace::new(5);
        unproven.solve(&robot, &points, seed, &full).unwrap();
        for id in 0..MAX_TRACKS {
            assert_eq!(unproven.track(id).unwrap().failure().unwrap().attempts, 1 + RESTARTS_LATER_POINTS);
        }
        check_modes("Case A, point 3 unreachable", &robot, &points, &ws);
        // Only the last point unreachable: one failed point.
        let mut points = points_near(&CASE_A_POSE, 5);
        points[4] = far;
        ws.solve(&robot, &points, seed, &options).unwrap();
        assert!(ws.modes().iter().all(|m| (m.first_failed_point, m.n_failed) == (Some(4), 1)));
        // First point unreachable: leg 1 fails from zeros and its 20 restarts, early exit.
        points[0] = far;
        let Err(AssemblyError::Discovery(f)) = ws.solve(&robot, &points, seed, &options) else {
            panic!("discovery must fail")
        };
        assert_eq!((f.leg, f.early_exit, f.proven, f.starts, f.n_points), (1, true, true, 1, 5));
        assert_eq!(f.failed_legs, [true, false, false, false, false, false]);
        assert!(f.min_cond.is_finite() && !f.all_singular());
        assert!(ws.modes().is_empty());
        let Err(AssemblyError::Discovery(g)) = unproven.solve(&robot, &points, seed, &full) else {
            panic!("discovery must fail")
        };
        assert_eq!((g.leg, g.early_exit, g.proven, g.starts, g.all_singular()), (1, true, false, 1, false));
        assert!(g.min_cond <= f.min_cond);
        // A leg too short to reach its coupling point at the first point: no early exit.
        let mut short = robot.clone();
        short.legs[2].a = short.legs[2].a.map(|v| 0.2 * v);
        short.legs[2].d = short.legs[2].d.map(|v| 0.2 * v);
        let points = points_near(&CASE_A_POSE, 5);
        let Err(AssemblyError::Discovery(f)) = ws.solve(&short, &points, seed, &full) else {
            panic!("discovery must fail")
        };
        assert_eq!((f.leg, f.early_exit, f.proven, f.starts), (3, false, false, 5));
        assert_eq!(f.failed_legs, [false, false, true, false, false, false]);
        // Proven: leg 3 right after leg 1 at the zero start, one attempt settles it.
        let Err(AssemblyError::Discovery(p)) = ws.solve(&short, &points, seed, &options) else {
            panic!("discovery must fail")
        };
        assert_eq!((p.leg, p.early_exit, p.proven, p.starts), (3, false, true, 1));
        assert_eq!((p.failed_legs, p.all_singular()), (f.failed_legs, f.all_singular()));
        assert_eq!(ws.solve(&robot, &[], seed, &options), Err(AssemblyError::NoPoints));
    }

    /// [`snapshot`] without the statistics of proven failures (attempt counts, `min_cond`), with
    /// each mode's `all_singular` instead.
    fn outcome(ws: &AssemblyWorkspace) -> Vec<u64> {
        let mut out = vec![ws.modes().len() as u64];
        for m in ws.modes() {
            out.extend([m.index as u64, m.n_failed as u64, u64::from(m.all_singular())]);
            out.extend(m.failed_legs.map(u64::from));
        }
        for id in 0..MAX_TRACKS {
            let Some(t) = ws.track(id) else { continue };
            out.extend([id as u64, t.solved_points() as u64, t.elbow_sign() as u64]);
            for k in 0..t.solved_points() {
                out.extend(t.q(k).unwrap().map(f64::to_bits));
            }
        }
        out
    }

    #[test]
    fn reach_proofs_change_no_outcome() {
        // Point lists that leave the workspace: with and without the reach conditions the same
        // modes (joint angles bit for bit, failed points, all-singular flags) or the same failure.
        let options = AssemblyOptions { random_starts: 6, ..Default::default() };
        let full = AssemblyOptions { reach_proofs: false, ..options };
        let (mut a, mut b) = (AssemblyWorkspace::new(6), AssemblyWorkspace::new(6));
        let mut proven = 0;
        for name in CHAIN_STRUCTURES {
            let robot = chain_robot(name);
            let (x0, _) = assemble(&robot).expect("reachable test pose");
            let l = robot.legs[0].reach();
            for (n, step) in [0.0, 0.15, 0.3, 0.6, 1.2].into_iter().enumerate() {
                let points: Vec<Pose> = (0..6)
                    .map(|k| {
                        let mut x = pose_path(&x0, 0.3 * k as f64);
                        x[n % 3] += step * l * k as f64 / 5.0 + if n == 4 { step * l } else { 0.0 };
                        Pose::from_xyz_euler(&x)
                    })
                    .collect();
                let seed = particle_seed(name, &[step]);
                match (a.solve(&robot, &points, seed, &options), b.solve(&robot, &points, seed, &full)) {
                    (Ok(m), Ok(n)) => {
                        assert_eq!(m, n, "{name} step {step}");
                        assert_eq!(outcome(&a), outcome(&b), "{name} step {step}");
                        proven += (0..MAX_TRACKS)
                            .filter_map(|id| a.track(id).and_then(Track::failure))
                            .filter(|f| f.attempts < 1 + RESTARTS_LATER_POINTS)
                            .count();
                    }
                    (Err(AssemblyError::Discovery(f)), Err(AssemblyError::Discovery(g))) => {
                        assert_eq!((f.all_singular(), f.n_points), (g.all_singular(), g.n_points), "{name}");
                        assert!(!g.proven && (f.proven || f == g), "{name} step {step}");
                        proven += usize::from(f.proven);
                    }
                    (x, y) => panic!("{name} step {step}: {x:?} vs {y:?}"),
                }
            }
        }
        assert!(proven > 0, "some failure was proven");
    }

    #[test]
    fn identical_branches_collapse_into_one_mode() {
        let robot = case_a();
        let points = points_near(&CASE_A_POSE, 3);
        let mut ws = AssemblyWorkspace::new(3);
        let options = AssemblyOptions { random_starts: 6, ..Default::default() };
        ws.solve(&robot, &points, particle_seed("6-RUS:G6P4", &[4.0]), &options).unwrap();
        assert_eq!(ws.modes().len(), 64);
        // Make branch 1 of leg 2 a copy of branch 0, with joint points 5e-6 m off: duplicates.
        let (b0, b1) = (track_id(1, 0), track_id(1, 1));
        ws.tracks[b1] = ws.tracks[b0].clone();
        for f in &mut ws.tracks[b1].frames {
            f.pos[2].x += 5e-6;
        }
        ws.recombine(AssemblyFilter::All);
        assert!(ws.leg_discovery(1).duplicate_branches);
        assert_eq!(ws.modes().len(), 32);
        assert!(ws.modes().iter().all(|m| m.branches[1] == 0), "the lower index is kept");
        // 2e-5 m apart at one point: distinct again.
        ws.tracks[b1].frames[2].pos[2].x += 1.5e-5;
        ws.recombine(AssemblyFilter::All);
        assert!(!ws.leg_discovery(1).duplicate_branches);
        assert_eq!(ws.modes().len(), 64);
        // A second leg duplicated as well: 16 modes.
        let (c0, c1) = (track_id(4, 0), track_id(4, 1));
        ws.tracks[b1] = ws.tracks[b0].clone();
        ws.tracks[c1] = ws.tracks[c0].clone();
        ws.recombine(AssemblyFilter::All);
        assert_eq!(ws.modes().len(), 16);
        assert_eq!(ws.modes().last().unwrap().index, 0b101101);
    }

    #[test]
    fn elbow_sign_follows_the_geometric_rule() {
        let robot = case_a();
        let leg = 0;
        let base = robot.base_frames[leg];
        let to_leg = base.inverse();
        let l = robot.legs[leg].reach();
        // RUS distinct points: A = O_0, Q = O_2, B = O_4 (= O_5 = O_6).
        let frames_with = |q: Vector3<f64>, b: Vector3<f64>| {
            let mut f = LegFrames::default();
            f.pos[0] = to_leg.transform_point(&base.pos);
            f.pos[1] = f.pos[0];
            f.pos[2] = to_leg.transform_point(&q);
            f.pos[3] = f.pos[2];
            for j in 4..7 {
                f.pos[j] = to_leg.transform_point(&b);
            }
            f
        };
        let a = base.pos;
        let horizontal = |v: Vector3<f64>| Vector3::new(v.x, v.y, 0.0).normalize();
        for b in [Vector3::new(0.3 * a.x, 0.3 * a.y, 0.45), Vector3::new(0.0, 0.0, 0.45)] {
            // Foot at the midpoint, or at B on the axis (then u_r points to A).
            let on_axis = b.x == 0.0;
            let foot = if on_axis { b } else { (a + b) / 2.0 };
            let u_r = horizontal(if on_axis { a } else { foot });
            let ab = (b - a).normalize();
            let n = (u_r - ab * u_r.dot(&ab)).normalize();
            let offset = |delta: f64| elbow_sign(&robot, leg, &frames_with(foot + n * delta, b));
            let along = n.dot(&u_r);
            assert!(along > 0.5);
            assert_eq!(offset(0.1), 1, "outward");
            assert_eq!(offset(-0.1), -1, "inward");
            assert_eq!(offset(1.01 * ELBOW_SIGN_RATIO * l / along), 1);
            assert_eq!(offset(0.99 * ELBOW_SIGN_RATIO * l / along), 0, "within 1 % of L_leg");
            assert_eq!(offset(-0.99 * ELBOW_SIGN_RATIO * l / along), 0);
        }
        // A real configuration: the sign of the crank end O_2 relative to the line A–B.
        let mut f = LegFrames::default();
        leg_fk(&robot.legs[leg], &CASE_A_Q[leg], &mut f);
        let s = elbow_sign(&robot, leg, &f);
        let (q, b) = (base.transform_point(&f.pos[2]), base.transform_point(&f.pos[6]));
        let ab = (b - a).normalize();
        let foot = a + ab * (q - a).dot(&ab);
        assert_eq!(f64::from(s), ((q - foot).dot(&horizontal(foot))).signum());
        // Non-finite frames never panic.
        f.pos[2].x = f64::NAN;
        assert_eq!(elbow_sign(&robot, leg, &f), 0);
    }

    #[test]
    fn filter_mismatch_counts_legs() {
        use AssemblyFilter::*;
        let cases: [([i8; 6], [usize; 4]); 6] = [
            ([1; 6], [0, 0, 6, 3]),
            ([-1; 6], [0, 6, 0, 3]),
            ([0; 6], [0, 0, 0, 0]),
            ([1, -1, 1, -1, 1, -1], [0, 3, 3, 0]),
            ([-1, 1, -1, 1, 0, 1], [0, 2, 3, 0]),
            ([1, 1, 0, -1, 1, 1], [0, 1, 4, 2]),
        ];
        for (signs, expected) in cases {
            let got = [All, ElbowOut, ElbowIn, Alternating].map(|f| filter_mismatch(f, &signs));
            assert_eq!(got, expected, "{signs:?}");
        }
    }
}
