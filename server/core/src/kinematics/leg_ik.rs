//! Leg-wise inverse kinematics (docs/model.md §2.2): frame 6 of one leg onto a target pose in the leg
//! base frame, by damped Newton iterations with deterministic random restarts.
//!
//! Everything here is allocation-free; the caller owns the [`LegFrames`] scratch, which holds the
//! forward kinematics of the returned joint angles on exit (solution or last iterate).

use std::f64::consts::{PI, TAU};

use nalgebra::{Matrix6, Vector6};

use super::leg_fk::{LegFrames, leg_fk_with, leg_jacobian, twist_sin_cos};
use crate::math::linalg::cond6;
use crate::math::{Fnv1a64, Pose, SplitMix64, rotation_vector};
use crate::robot::{JointLimits, LegDh};

/// Iteration limit of a leg IK start at reference points (docs/model.md §2.2).
pub const LEG_IK_MAX_ITER: usize = 60;
/// Iteration limit of the predictor start on the trajectory (docs/model.md §2.4).
pub const TRAJ_IK_MAX_ITER: usize = 20;
/// Convergence tolerance on `‖e_t‖_∞` (m, docs/model.md §2.2).
pub const IK_TOL_POS: f64 = 1e-9;
/// Convergence tolerance on `‖e_r‖_∞` (rad, docs/model.md §2.2).
pub const IK_TOL_ROT: f64 = 1e-9;

/// Largest joint step of one iteration, `max_j |Δq_j|` (rad).
const MAX_STEP: f64 = 0.5;
/// Pivot-ratio estimate of `cond(J)` above which Levenberg–Marquardt replaces Newton.
const LM_COND: f64 = 1e8;
/// Initial LM damping relative to `‖J‖_F²`.
const LM_LAMBDA: f64 = 1e-6;
/// Damping doublings tried before an iteration gives up ("no step accepted").
const LM_MAX_DOUBLINGS: usize = 10;
/// Line-search step fractions `t = 1 … 2⁻⁶`.
const LINE_SEARCH_STEPS: usize = 7;
/// Sufficient relative decrease per unit step fraction: accept if `‖e'‖ ≤ (1 − 1e-4·t)‖e‖`.
const SUFFICIENT_DECREASE: f64 = 1e-4;
/// Stall test: fail when `‖e‖` fell by less than 1 % over this many iterations.
const STALL_WINDOW: usize = 5;
/// Stall test ratio.
const STALL_RATIO: f64 = 0.99;

/// A failed attempt is "singular" when `cond(Φ_q,i)` exceeds this; a leg IK failure all of whose
/// attempts are singular is `ref_ik_all_singular` (docs/model.md §5.2).
pub const IK_ALL_SINGULAR_COND: f64 = 1e10;

/// Purpose code of the random restarts of [`leg_ik_restarts`] in the seed path (docs/model.md §2.2).
pub const PURPOSE_LEG_IK_RESTART: u64 = 1;
/// Purpose code of the random leg-1 starts of assembly-mode discovery (docs/model.md §2.3).
pub const PURPOSE_DISCOVERY_START: u64 = 2;
/// Purpose code of the random restarts along the assembly-mode tracks at IK points 2..N
/// (docs/model.md §2.3 step 3); the seed path's `start` is the branch index.
pub const PURPOSE_TRACK_RESTART: u64 = 3;

/// A converged leg IK (docs/model.md §2.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegIkSolution {
    /// Joint angles (rad), not wrapped.
    pub q: [f64; 6],
    /// Newton/LM iterations taken (0 if the start already met the tolerance).
    pub iterations: usize,
    /// Final `‖e_t‖_∞` (m).
    pub err_pos: f64,
    /// Final `‖e_r‖_∞` (rad).
    pub err_rot: f64,
}

/// Why a leg IK start failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LegIkFailureKind {
    /// The iteration limit was reached.
    MaxIterations,
    /// No line-search step (nor any LM damping) decreased the error enough.
    NoStepAccepted,
    /// `‖e‖` fell by less than 1 % over 5 iterations (local minimum, unreachable target).
    Stalled,
    /// The target or an iterate produced non-finite values.
    NonFinite,
    /// Converged, but outside the joint limits ([`leg_ik_restarts`] only).
    OutsideLimits,
}

/// A failed leg IK start, with the state of its last iterate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegIkFailure {
    /// Reason.
    pub kind: LegIkFailureKind,
    /// Joint angles of the last iterate (rad).
    pub q: [f64; 6],
    /// Iterations taken.
    pub iterations: usize,
    /// `‖e_t‖_∞` of the last iterate (m).
    pub err_pos: f64,
    /// `‖e_r‖_∞` of the last iterate (rad).
    pub err_rot: f64,
    /// `cond(Φ_q,i)` (2-norm; = cond of the leg's geometric Jacobian) at the last iterate, as needed
    /// by `ref_ik_all_singular` (docs/model.md §5.2): exact whenever it exceeds
    /// [`IK_ALL_SINGULAR_COND`], otherwise possibly an upper bound of it that is at most half that
    /// limit ([`failure_cond`]); ∞ if singular or non-finite.
    pub cond: f64,
}

/// IK error `e = [O_6 − p_target; rotation vector of R_6·R_targetᵀ]` (m; rad, docs/model.md §2.2).
#[inline]
pub fn leg_ik_error(frames: &LegFrames, target: &Pose) -> Vector6<f64> {
    let et = frames.pos[6] - target.pos;
    let er = rotation_vector(&(frames.rot[6] * target.rot.transpose()));
    Vector6::new(et[0], et[1], et[2], er[0], er[1], er[2])
}

/// `(‖e_t‖_∞, ‖e_r‖_∞)`.
#[inline]
fn inf_norms(e: &Vector6<f64>) -> (f64, f64) {
    let t = e[0].abs().max(e[1].abs()).max(e[2].abs());
    let r = e[3].abs().max(e[4].abs()).max(e[5].abs());
    (t, r)
}

/// Partial-pivot LU of a 6×6 matrix on the stack, with the floating-point operations of
/// nalgebra's `LU` in the same order (first largest pivot, reciprocal scaling of the column,
/// `a − l·u` updates, zero pivot columns skipped), so solutions agree bit for bit.
struct Lu6 {
    /// `L` (unit diagonal, below) and `U` (on and above the diagonal), `m[row][column]`.
    m: [[f64; 6]; 6],
    /// Row swaps `(i, pivot row)` in elimination order.
    swaps: [(usize, usize); 6],
    n_swaps: usize,
}

impl Lu6 {
    fn new(a: &Matrix6<f64>) -> Self {
        let mut m: [[f64; 6]; 6] = std::array::from_fn(|r| std::array::from_fn(|c| a[(r, c)]));
        let (mut swaps, mut n_swaps) = ([(0, 0); 6], 0);
        for i in 0..6 {
            let mut piv = i;
            let mut best = m[i][i].abs();
            for r in i + 1..6 {
                let v = m[r][i].abs();
                if v > best {
                    best = v;
                    piv = r;
                }
            }
            let diag = m[piv][i];
            if diag == 0.0 {
                continue;
            }
            if piv != i {
                swaps[n_swaps] = (i, piv);
                n_swaps += 1;
                m.swap(i, piv);
            }
            let inv_diag = 1.0 / diag;
            for r in i + 1..6 {
                m[r][i] *= inv_diag;
            }
            for c in i + 1..6 {
                let u = m[i][c];
                for r in i + 1..6 {
                    m[r][c] += -u * m[r][i];
                }
            }
        }
        Self { m, swaps, n_swaps }
    }

    /// `(min, max)` of the pivot magnitudes `|U_ii|`.
    fn pivot_range(&self) -> (f64, f64) {
        (0..6).fold((f64::INFINITY, 0.0_f64), |(lo, hi), i| {
            let p = self.m[i][i].abs();
            (lo.min(p), hi.max(p))
        })
    }

    /// Solution of `A x = b`; `None` at a zero pivot.
    fn solve(&self, b: &Vector6<f64>) -> Option<Vector6<f64>> {
        let mut x = *b;
        for &(i, p) in &self.swaps[..self.n_swaps] {
            x.swap_rows(i, p);
        }
        for i in 0..5 {
            let coeff = x[i];
            for r in i + 1..6 {
                x[r] += -coeff * self.m[r][i];
            }
        }
        for i in (0..6).rev() {
            let diag = self.m[i][i];
            if diag == 0.0 {
                return None;
            }
            let coeff = x[i] / diag;
            x[i] = coeff;
            for r in 0..i {
                x[r] += -coeff * self.m[r][i];
            }
        }
        Some(x)
    }
}

/// [`LegIkFailure::cond`] of a failed attempt with Jacobian `jac`: the Frobenius bound
/// `κ_F = ‖J‖_F‖J⁻¹‖_F ≥ cond₂(J)` from the stack LU when it is at most half of
/// [`IK_ALL_SINGULAR_COND`] (the factor 2 dwarfs the rounding of `κ_F`), else `cond₂(J)` by the SVD.
/// Only the comparison with [`IK_ALL_SINGULAR_COND`] uses the value, and it is the same either way.
fn failure_cond(jac: &Matrix6<f64>) -> f64 {
    let lu = Lu6::new(jac);
    let mut inv_norm2 = 0.0;
    for c in 0..6 {
        match lu.solve(&Vector6::ith(c, 1.0)) {
            Some(x) => inv_norm2 += x.norm_squared(),
            None => return cond6(jac),
        }
    }
    let bound = jac.norm() * inv_norm2.sqrt();
    if bound <= 0.5 * IK_ALL_SINGULAR_COND { bound } else { cond6(jac) }
}

/// Newton step `J Δq = −e` by partial-pivot LU; `None` if the pivots indicate `cond > 1e8`.
fn newton_step(jac: &Matrix6<f64>, e: &Vector6<f64>) -> Option<Vector6<f64>> {
    let lu = Lu6::new(jac);
    let (lo, hi) = lu.pivot_range();
    // `!(a <= b)` also rejects NaN pivots.
    if !(lo > 0.0 && hi <= LM_COND * lo) {
        return None;
    }
    lu.solve(&(-e)).filter(|d| d.iter().all(|v| v.is_finite()))
}

/// Levenberg–Marquardt step `(JᵀJ + λI) Δq = −Jᵀe`.
fn lm_step(jac: &Matrix6<f64>, e: &Vector6<f64>, lambda: f64) -> Option<Vector6<f64>> {
    let mut a = jac.transpose() * jac;
    for i in 0..6 {
        a[(i, i)] += lambda;
    }
    let g = -(jac.transpose() * e);
    a.cholesky().map(|c| c.solve(&g)).filter(|d| d.iter().all(|v| v.is_finite()))
}

/// Scales a step so that `max_j |Δq_j| ≤ 0.5` rad.
#[inline]
fn limit_step(mut dq: Vector6<f64>) -> Vector6<f64> {
    let m = dq.amax();
    if m > MAX_STEP {
        dq *= MAX_STEP / m;
    }
    dq
}

/// The target and the `q`-independent part of the forward kinematics of one leg IK solve.
struct Problem<'a> {
    dh: &'a LegDh,
    /// [`twist_sin_cos`] of `dh`.
    twist: [(f64, f64); 6],
    target: &'a Pose,
}

impl Problem<'_> {
    /// Forward kinematics of `q` into `out` and the IK error there.
    #[inline]
    fn eval(&self, q: &[f64; 6], out: &mut LegFrames) -> Vector6<f64> {
        leg_fk_with(self.dh, &self.twist, q, out);
        leg_ik_error(out, self.target)
    }
}

/// The iterate of a leg IK: joint angles, their forward kinematics and error, and a second
/// frame buffer for trial points; an accepted trial swaps the buffers instead of copying frames.
struct Iterate<'f> {
    q: [f64; 6],
    e: Vector6<f64>,
    frames: &'f mut LegFrames,
    trial: &'f mut LegFrames,
    /// Whether the buffers are swapped an odd number of times (`frames` is the second buffer).
    swapped: bool,
}

impl Iterate<'_> {
    /// Evaluates `qt` into the trial buffer and accepts it if `accept(‖e(qt)‖)`.
    #[inline]
    fn try_step(&mut self, problem: &Problem<'_>, qt: [f64; 6], accept: impl FnOnce(f64) -> bool) -> bool {
        let et = problem.eval(&qt, self.trial);
        if accept(et.norm()) {
            self.q = qt;
            self.e = et;
            std::mem::swap(&mut self.frames, &mut self.trial);
            self.swapped = !self.swapped;
            true
        } else {
            false
        }
    }
}

/// Backtracking line search along `dq` from the iterate (error norm `norm`). On acceptance the
/// iterate moves and `true` is returned; otherwise it is unchanged.
fn line_search(problem: &Problem<'_>, dq: &Vector6<f64>, it: &mut Iterate<'_>, norm: f64) -> bool {
    let mut t = 1.0;
    for _ in 0..LINE_SEARCH_STEPS {
        let qt: [f64; 6] = std::array::from_fn(|j| it.q[j] + t * dq[j]);
        if it.try_step(problem, qt, |nt| nt <= (1.0 - SUFFICIENT_DECREASE * t) * norm) {
            return true;
        }
        t *= 0.5;
    }
    false
}

/// Error level (m, rad) below which a converged iterate is not polished.
const POLISHED: f64 = 1e-11;

/// One plain Newton step from a converged iterate whose error exceeds [`POLISHED`], kept only if
/// it lowers `‖e‖`: the quadratic convergence takes the closure error from the `1e-9` acceptance
/// level to rounding level, so reported residuals stay below `1e-10` wherever the iteration
/// happened to stop.
fn polish(problem: &Problem<'_>, it: &mut Iterate<'_>) {
    let (err_pos, err_rot) = inf_norms(&it.e);
    if err_pos <= POLISHED && err_rot <= POLISHED {
        return;
    }
    let Some(dq) = newton_step(&leg_jacobian(it.frames), &it.e) else { return };
    let qt: [f64; 6] = std::array::from_fn(|j| it.q[j] + dq[j]);
    let norm = it.e.norm();
    it.try_step(problem, qt, |nt| nt < norm);
}

/// Leg-wise IK (docs/model.md §2.2): frame 6 of the leg with MDH table `dh` onto `target` (given in the
/// leg base frame, see [`crate::robot::Robot::leg_target`]) from the start `q0` (rad).
///
/// Newton with the analytic geometric Jacobian and a partial-pivot LU; Levenberg–Marquardt
/// (`λ = 1e-6‖J‖_F²`, doubled up to 10 times while the line search rejects the step) when the LU
/// pivots indicate `cond > 1e8`; steps scaled to
/// `max|Δq_j| ≤ 0.5` rad; backtracking line search `t = 1 … 2⁻⁶` accepting a relative decrease of
/// `1e-4·t`. Converged when `‖e_t‖_∞ ≤ 1e-9` m and `‖e_r‖_∞ ≤ 1e-9` rad. Fails after `max_iter`
/// iterations, when no step is accepted, or when `‖e‖` fell by < 1 % over 5 iterations. Angles are
/// not wrapped. On return `frames` holds the forward kinematics of the returned `q`; a failure
/// costs one extra 6×6 SVD for [`LegIkFailure::cond`].
pub fn leg_ik(
    dh: &LegDh,
    target: &Pose,
    q0: &[f64; 6],
    max_iter: usize,
    frames: &mut LegFrames,
) -> Result<LegIkSolution, LegIkFailure> {
    let problem = Problem { dh, twist: twist_sin_cos(dh), target };
    let mut spare = LegFrames::default();
    let e = problem.eval(q0, frames);
    let mut it = Iterate { q: *q0, e, frames, trial: &mut spare, swapped: false };
    let result = iterate(&problem, max_iter, &mut it);
    if it.swapped {
        // The last iterate lives in the spare buffer.
        *frames = spare;
    }
    result
}

/// The iterations of [`leg_ik`] from the evaluated start `it`.
fn iterate(
    problem: &Problem<'_>,
    max_iter: usize,
    it: &mut Iterate<'_>,
) -> Result<LegIkSolution, LegIkFailure> {
    // Error norms of the last STALL_WINDOW + 1 iterates (ring buffer).
    let mut history = [f64::INFINITY; STALL_WINDOW + 1];
    let fail = |kind, it: &Iterate<'_>, n| {
        let (err_pos, err_rot) = inf_norms(&it.e);
        let cond = failure_cond(&leg_jacobian(it.frames));
        Err(LegIkFailure { kind, q: it.q, iterations: n, err_pos, err_rot, cond })
    };
    for n in 0..=max_iter {
        let norm = it.e.norm();
        if !norm.is_finite() || !it.q.iter().all(|v| v.is_finite()) {
            return fail(LegIkFailureKind::NonFinite, it, n);
        }
        let (err_pos, err_rot) = inf_norms(&it.e);
        if err_pos <= IK_TOL_POS && err_rot <= IK_TOL_ROT {
            polish(problem, it);
            let (err_pos, err_rot) = inf_norms(&it.e);
            return Ok(LegIkSolution { q: it.q, iterations: n, err_pos, err_rot });
        }
        if n == max_iter {
            return fail(LegIkFailureKind::MaxIterations, it, n);
        }
        history[n % (STALL_WINDOW + 1)] = norm;
        if n >= STALL_WINDOW && norm > STALL_RATIO * history[(n - STALL_WINDOW) % (STALL_WINDOW + 1)] {
            return fail(LegIkFailureKind::Stalled, it, n);
        }
        let jac = leg_jacobian(it.frames);
        let accepted = match newton_step(&jac, &it.e) {
            Some(dq) => line_search(problem, &limit_step(dq), it, norm),
            None => {
                let mut lambda = LM_LAMBDA * jac.norm_squared();
                let mut ok = false;
                for _ in 0..=LM_MAX_DOUBLINGS {
                    ok = lm_step(&jac, &it.e, lambda)
                        .is_some_and(|dq| line_search(problem, &limit_step(dq), it, norm));
                    if ok {
                        break;
                    }
                    lambda *= 2.0;
                }
                ok
            }
        };
        if !accepted {
            return fail(LegIkFailureKind::NoStepAccepted, it, n);
        }
    }
    // The loop always returns at `n == max_iter`.
    fail(LegIkFailureKind::MaxIterations, it, max_iter)
}

/// FNV-1a-64 of the canonical structure name bytes, then the little-endian bytes of all `p_k`:
/// the per-particle seed of every random stream (docs/model.md §2.2).
pub fn particle_seed(structure_name: &str, p: &[f64]) -> u64 {
    Fnv1a64::new().write(structure_name.as_bytes()).write_f64s(p).finish()
}

/// Seed path of the random restarts of one IK context (docs/model.md §2.2): the stream of leg `leg`
/// (1-based) and restart `r` (1-based) is `SplitMix64::derive(seed, [purpose, start, point, leg, r])`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RestartSeed {
    /// Particle seed ([`particle_seed`]).
    pub seed: u64,
    /// Purpose code, e.g. [`PURPOSE_LEG_IK_RESTART`].
    pub purpose: u64,
    /// Start index (assembly-mode discovery start, docs/model.md §2.3; 0 otherwise).
    pub start: u64,
    /// IK point index (0-based position in the IK point list).
    pub point: u64,
}

impl RestartSeed {
    /// The stream of restart `restart` (1-based) of leg `leg` (1-based).
    #[inline]
    pub fn stream(&self, leg: usize, restart: usize) -> SplitMix64 {
        SplitMix64::derive(self.seed, &[self.purpose, self.start, self.point, leg as u64, restart as u64])
    }
}

/// Restart policy of [`leg_ik_restarts`] (docs/model.md §2.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkRestarts {
    /// Random restarts after the given start (20 at the first point, 15 later, 0 on the trajectory).
    pub count: usize,
    /// Joint limits: restart values are drawn within them (finite ones) and a converged solution
    /// outside them counts as failed.
    pub limits: Option<JointLimits>,
    /// Seed path of the restart streams.
    pub seed: RestartSeed,
}

impl IkRestarts {
    /// No restarts and no limits: [`leg_ik_restarts`] reduces to [`leg_ik`].
    pub const NONE: IkRestarts = IkRestarts {
        count: 0,
        limits: None,
        seed: RestartSeed { seed: 0, purpose: PURPOSE_LEG_IK_RESTART, start: 0, point: 0 },
    };
}

/// A leg IK that failed from the given start and all restarts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegIkRestartFailure {
    /// Failure of the last attempt.
    pub last: LegIkFailure,
    /// Attempts made (1 + restarts, fewer after an early stop of [`leg_ik_restarts_until`]).
    pub attempts: usize,
    /// Smallest [`LegIkFailure::cond`] over all failed attempts: `> 1e10` means every attempt failed
    /// near a singularity (`ref_ik_all_singular`, docs/model.md §5.2), and then it is exact.
    pub min_cond: f64,
}

/// Represents `q` within `limits` by shifting each joint by multiples of 2π (the same physical
/// configuration), nearest to `q`; `None` if a joint has no representative inside.
pub fn shift_into_limits(q: &[f64; 6], limits: &JointLimits) -> Option<[f64; 6]> {
    let mut out = *q;
    for j in 0..6 {
        let (lo, hi) = (limits.lower[j], limits.upper[j]);
        let v = q[j];
        let w = if v < lo {
            v + TAU * ((lo - v) / TAU).ceil()
        } else if v > hi {
            v + TAU * ((hi - v) / TAU).floor()
        } else {
            v
        };
        if !(w >= lo && w <= hi) {
            return None;
        }
        out[j] = w;
    }
    Some(out)
}

/// Random start for one restart: uniform in the finite joint limits, else in `[−π, π]`.
pub(crate) fn random_start(rng: &mut SplitMix64, limits: Option<&JointLimits>) -> [f64; 6] {
    std::array::from_fn(|j| {
        let (lo, hi) = match limits {
            Some(l) if l.lower[j].is_finite() && l.upper[j].is_finite() && l.lower[j] <= l.upper[j] => {
                (l.lower[j], l.upper[j])
            }
            _ => (-PI, PI),
        };
        rng.uniform(lo, hi)
    })
}

/// Leg IK from `q0`, then up to `restarts.count` deterministic random restarts (docs/model.md §2.2).
/// `leg` is the 1-based leg index of the seed path. With joint limits, a converged solution is
/// shifted by multiples of 2π into the limits if possible (see [`shift_into_limits`]) and counts as
/// failed otherwise. `max_iter` applies to every attempt.
pub fn leg_ik_restarts(
    dh: &LegDh,
    target: &Pose,
    q0: &[f64; 6],
    max_iter: usize,
    restarts: &IkRestarts,
    leg: usize,
    frames: &mut LegFrames,
) -> Result<LegIkSolution, LegIkRestartFailure> {
    leg_ik_restarts_until(dh, target, q0, max_iter, restarts, leg, frames, || 0.0)
}

/// [`leg_ik_restarts`] that also stops at the first failed attempt with `cond(Φ_q,i) ≤ stop_cond()`
/// (`stop_cond` is called once, at the first failure).
///
/// For a target that no attempt can meet ([`super::reach::LegReach::excludes`]) only whether every
/// attempt fails near a singularity matters (`ref_ik_all_singular` iff all `cond > 1e10`,
/// docs/model.md §5.2), and such an attempt decides it: the failure then holds the attempts made
/// and their smallest `cond`. A threshold of 0 never stops early (`cond ≥ 1`).
#[allow(clippy::too_many_arguments)]
pub fn leg_ik_restarts_until(
    dh: &LegDh,
    target: &Pose,
    q0: &[f64; 6],
    max_iter: usize,
    restarts: &IkRestarts,
    leg: usize,
    frames: &mut LegFrames,
    stop_cond: impl FnOnce() -> f64,
) -> Result<LegIkSolution, LegIkRestartFailure> {
    let limits = restarts.limits.as_ref();
    let mut min_cond = f64::INFINITY;
    let mut last = None;
    let mut stop_cond = Some(stop_cond);
    let mut threshold = 0.0;
    for attempt in 0..=restarts.count {
        let start =
            if attempt == 0 { *q0 } else { random_start(&mut restarts.seed.stream(leg, attempt), limits) };
        let failure = match leg_ik(dh, target, &start, max_iter, frames) {
            Ok(sol) => match limits {
                None => return Ok(sol),
                Some(l) => match shift_into_limits(&sol.q, l) {
                    Some(q) => {
                        // Shifts by 2π leave the frames unchanged.
                        return Ok(LegIkSolution { q, ..sol });
                    }
                    None => LegIkFailure {
                        kind: LegIkFailureKind::OutsideLimits,
                        q: sol.q,
                        iterations: sol.iterations,
                        err_pos: sol.err_pos,
                        err_rot: sol.err_rot,
                        cond: failure_cond(&leg_jacobian(frames)),
                    },
                },
            },
            Err(f) => f,
        };
        min_cond = min_cond.min(failure.cond);
        last = Some(failure);
        if let Some(f) = stop_cond.take() {
            threshold = f();
        }
        if failure.cond <= threshold {
            return Err(LegIkRestartFailure { last: failure, attempts: attempt + 1, min_cond });
        }
    }
    let last = last.unwrap_or(LegIkFailure {
        kind: LegIkFailureKind::NonFinite,
        q: *q0,
        iterations: 0,
        err_pos: f64::NAN,
        err_rot: f64::NAN,
        cond: f64::INFINITY,
    });
    Err(LegIkRestartFailure { last, attempts: restarts.count + 1, min_cond })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::robots::{CHAIN_STRUCTURES, chain_robot};
    use crate::kinematics::leg_fk::leg_fk;
    use crate::math::rot_xyz;
    use nalgebra::{Matrix3, Vector3};

    /// A target produced by the leg's own forward kinematics, so that it is reachable.
    fn reachable_target(dh: &LegDh, q: &[f64; 6]) -> Pose {
        let mut f = LegFrames::default();
        leg_fk(dh, q, &mut f);
        Pose::new(f.rot[6], f.pos[6])
    }

    #[test]
    fn converges_from_perturbed_start_on_every_chain() {
        let q_true = [0.4, -0.7, 1.1, 0.3, -0.5, 0.9];
        for name in CHAIN_STRUCTURES {
            let robot = chain_robot(name);
            for leg in [0, 1] {
                let dh = &robot.legs[leg];
                let target = reachable_target(dh, &q_true);
                let q0 = q_true.map(|v| v + 0.15);
                let mut f = LegFrames::default();
                let sol = leg_ik(dh, &target, &q0, LEG_IK_MAX_ITER, &mut f).expect(name);
                assert!(sol.err_pos <= IK_TOL_POS && sol.err_rot <= IK_TOL_ROT);
                assert!(sol.iterations > 0 && sol.iterations < 20, "{name}: {}", sol.iterations);
                // The frames describe the solution and meet the target.
                let mut g = LegFrames::default();
                leg_fk(dh, &sol.q, &mut g);
                assert_eq!(f, g);
                assert!((g.pos[6] - target.pos).amax() <= IK_TOL_POS);
                assert!((g.rot[6] - target.rot).amax() <= 1e-8);
            }
        }
    }

    #[test]
    fn already_converged_start_takes_no_iteration() {
        let robot = chain_robot("6-RRUU:G5P5");
        let q = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6];
        let target = reachable_target(&robot.legs[0], &q);
        let sol = leg_ik(&robot.legs[0], &target, &q, 60, &mut LegFrames::default()).unwrap();
        assert_eq!(sol.iterations, 0);
        assert_eq!(sol.q, q);
    }

    #[test]
    fn unreachable_target_fails_with_diagnostics() {
        let robot = chain_robot("6-RUS:G1P1");
        let dh = &robot.legs[0];
        let far = Pose::new(rot_xyz(&Vector3::new(0.2, 0.1, 0.0)), Vector3::new(2.0 * dh.reach(), 0.0, 0.0));
        let mut f = LegFrames::default();
        let err = leg_ik(dh, &far, &[0.1; 6], LEG_IK_MAX_ITER, &mut f).unwrap_err();
        assert!(matches!(err.kind, LegIkFailureKind::Stalled | LegIkFailureKind::NoStepAccepted), "{err:?}");
        // The frames describe the last iterate, whichever buffer it was evaluated in.
        let mut g = LegFrames::default();
        leg_fk(dh, &err.q, &mut g);
        assert_eq!(f, g);
        assert!(err.err_pos > 0.1 && err.iterations < LEG_IK_MAX_ITER);
        assert!(err.cond >= 1.0);
        // Too few iterations.
        let q = [0.4, -0.7, 1.1, 0.3, -0.5, 0.9];
        let target = reachable_target(dh, &q);
        let err = leg_ik(dh, &target, &[0.0; 6], 1, &mut LegFrames::default()).unwrap_err();
        assert_eq!((err.kind, err.iterations), (LegIkFailureKind::MaxIterations, 1));
        // Non-finite input never panics.
        let nan = Pose::new(Matrix3::identity(), Vector3::new(f64::NAN, 0.0, 0.0));
        let err = leg_ik(dh, &nan, &[0.0; 6], 60, &mut LegFrames::default()).unwrap_err();
        assert_eq!(err.kind, LegIkFailureKind::NonFinite);
    }

    #[test]
    fn singular_target_uses_damping_and_converges() {
        // RUS wrist singularity: q_5 = 0 aligns z_4 and z_6 (rank 5); the target is reachable, so
        // the damped iterations still converge.
        let robot = chain_robot("6-RUS:G1P1");
        let dh = &robot.legs[0];
        let q = [0.3, 0.5, 0.2, 0.1, 0.0, 0.2];
        let mut f = LegFrames::default();
        leg_fk(dh, &q, &mut f);
        let target = Pose::new(f.rot[6], f.pos[6]);
        assert!(cond6(&leg_jacobian(&f)) > 1e12);
        let start = q.map(|v| v + 0.05);
        let sol = leg_ik(dh, &target, &start, LEG_IK_MAX_ITER, &mut f).unwrap();
        assert!(sol.err_pos <= IK_TOL_POS && sol.err_rot <= IK_TOL_ROT);
        assert!(cond6(&leg_jacobian(&f)) > 1e6, "converged at the singular pose");
    }

    #[test]
    fn newton_step_defers_to_damping_when_ill_conditioned() {
        let mut jac = Matrix6::identity();
        let e = Vector6::new(1.0, -2.0, 0.5, 0.1, 0.0, 0.3);
        assert!((newton_step(&jac, &e).unwrap() + e).norm() < 1e-15);
        jac[(5, 5)] = 1e-9;
        assert!(newton_step(&jac, &e).is_none());
        let dq = lm_step(&jac, &e, LM_LAMBDA * jac.norm_squared()).unwrap();
        // A descent direction for ‖e‖² that ignores the (almost) null direction.
        assert!((jac * dq + e).dot(&(jac * dq + e)) < e.dot(&e));
        assert!(dq[5].abs() < 1e-3);
        assert!(newton_step(&Matrix6::repeat(f64::NAN), &e).is_none());
    }

    #[test]
    fn stack_lu_matches_nalgebra_bit_for_bit() {
        // Random, permuted, ill-conditioned, rank-deficient and non-finite matrices: the same
        // pivots and solutions as nalgebra's LU, bit for bit — except that any NaN equals any
        // NaN (IEEE 754 leaves the sign and payload of a NaN result to the hardware and the
        // compiler's choice of instructions).
        let bits = |v: f64| if v.is_nan() { f64::NAN.to_bits() } else { v.to_bits() };
        let mut rng = SplitMix64::new(42);
        for n in 0..3000 {
            let mut a = Matrix6::from_fn(|_, _| rng.uniform(-2.0, 2.0));
            match n % 6 {
                1 => a.set_column(3, &(a.column(1) * 1e-9 + a.column(2))),
                2 => a.set_row(4, &(a.row(0) * 3.0)),
                3 => a.fill_column(5, 0.0),
                4 => a[(2, 2)] = f64::NAN,
                5 => a = Matrix6::from_fn(|r, c| if (r + n) % 6 == c { 1.0 + r as f64 } else { 0.0 }),
                _ => {}
            }
            let b = Vector6::from_fn(|_, _| rng.uniform(-1.0, 1.0));
            let (lu, reference) = (Lu6::new(&a), a.lu());
            let u = reference.u();
            for i in 0..6 {
                assert_eq!(bits(lu.m[i][i]), bits(u[(i, i)]), "pivot {i} of {a}");
            }
            match (lu.solve(&b), reference.solve(&b)) {
                (Some(x), Some(y)) => {
                    assert_eq!(x.map(bits), y.map(bits), "{a}");
                }
                (None, None) => {}
                (x, y) => panic!("{x:?} vs {y:?} for {a}"),
            }
        }
    }

    #[test]
    fn failure_cond_is_exact_above_the_singular_limit_and_a_bound_below() {
        // Well-conditioned to numerically singular: the same side of 1e10 as the SVD, the SVD's
        // value above half the limit, an upper bound below.
        let mut rng = SplitMix64::new(7);
        let (mut bounded, mut exact) = (0, 0);
        for n in 0..2000 {
            let mut a = Matrix6::from_fn(|_, _| rng.uniform(-1.0, 1.0));
            let eps = 10f64.powf(-rng.uniform(0.0, 16.0));
            a.set_column(n % 6, &(a.column((n + 1) % 6) * rng.uniform(-2.0, 2.0) + a.column(n % 6) * eps));
            let (c, svd) = (failure_cond(&a), cond6(&a));
            assert_eq!(c > IK_ALL_SINGULAR_COND, svd > IK_ALL_SINGULAR_COND, "{c:e} vs {svd:e}");
            if c <= 0.5 * IK_ALL_SINGULAR_COND {
                assert!(c >= svd * (1.0 - 1e-6), "{c:e} vs {svd:e}");
                bounded += 1;
            } else {
                assert_eq!(c, svd);
                exact += 1;
            }
        }
        assert!(bounded > 100 && exact > 100, "{bounded} {exact}");
        assert_eq!(failure_cond(&Matrix6::zeros()), f64::INFINITY);
        assert_eq!(failure_cond(&Matrix6::repeat(f64::NAN)), f64::INFINITY);
    }

    #[test]
    fn particle_seed_is_fnv_of_name_and_parameters() {
        assert_eq!(particle_seed("", &[]), 0xcbf2_9ce4_8422_2325);
        assert_eq!(particle_seed("a", &[]), 0xaf63_dc4c_8601_ec8c);
        let s = particle_seed("6-RUS:G6P4", &[0.5, 1.0]);
        let mut h = Fnv1a64::new();
        h.write(b"6-RUS:G6P4").write(&0.5f64.to_le_bytes()).write(&1.0f64.to_le_bytes());
        assert_eq!(s, h.finish());
        assert_ne!(s, particle_seed("6-RUS:G6P4", &[0.5, 1.0 + 1e-16 * 2.0]));
    }

    #[test]
    fn restart_stream_follows_seed_path() {
        let seed = RestartSeed { seed: 99, purpose: 1, start: 2, point: 3 };
        let z = [1u64, 2, 3, 4, 5].iter().fold(99u64, |z, &v| SplitMix64::mix(z ^ v));
        assert_eq!(seed.stream(4, 5), SplitMix64::new(z));
        assert_ne!(seed.stream(4, 5), seed.stream(5, 4));
    }

    #[test]
    fn restarts_are_deterministic_and_respect_limits() {
        let robot = chain_robot("6-RUS:G6P4");
        let dh = &robot.legs[2];
        let q_true = [0.8, 2.5, 1.0, -0.4, 0.9, -1.2];
        let target = reachable_target(dh, &q_true);
        // A bad start: the restarts must find a solution, the same one on every call.
        let restarts = IkRestarts {
            count: 20,
            limits: None,
            seed: RestartSeed { seed: particle_seed("6-RUS:G6P4", &[1.0]), purpose: 1, start: 0, point: 0 },
        };
        let bad = [3.0, -3.0, 3.0, -3.0, 3.0, -3.0];
        let mut f = LegFrames::default();
        assert!(leg_ik(dh, &target, &bad, 60, &mut f).is_err());
        let a = leg_ik_restarts(dh, &target, &bad, 60, &restarts, 3, &mut f).unwrap();
        let b = leg_ik_restarts(dh, &target, &bad, 60, &restarts, 3, &mut f).unwrap();
        assert_eq!(a, b);
        // Limits that exclude q_1 of every solution except near q_true's: retried until inside.
        let limits =
            JointLimits { lower: [0.6, -TAU, -TAU, -TAU, -TAU, -TAU], upper: [1.0, TAU, TAU, TAU, TAU, TAU] };
        let with_limits = IkRestarts { limits: Some(limits), ..restarts };
        let s = leg_ik_restarts(dh, &target, &[0.0; 6], 60, &with_limits, 3, &mut f).unwrap();
        assert!(limits.contains_leg(&s.q));
        // Impossible limits: every attempt fails, all attempts are counted.
        let empty = JointLimits { lower: [5.0; 6], upper: [5.1; 6] };
        let none = IkRestarts { count: 3, limits: Some(empty), ..restarts };
        let e = leg_ik_restarts(dh, &target, &q_true, 60, &none, 3, &mut f).unwrap_err();
        assert_eq!(e.attempts, 4);
        assert!(e.min_cond.is_finite());
    }

    #[test]
    fn shift_into_limits_uses_nearest_representative() {
        let l = JointLimits { lower: [0.0; 6], upper: [1.0, 1.0, 1.0, 1.0, 1.0, 10.0] };
        let q = [0.5, 0.5 + TAU, 0.5 - 2.0 * TAU, 0.5, 0.5, -1.0];
        let s = shift_into_limits(&q, &l).unwrap();
        for j in 0..5 {
            assert!((s[j] - 0.5).abs() < 1e-12);
        }
        assert!((s[5] - (TAU - 1.0)).abs() < 1e-12);
        assert!(shift_into_limits(&[2.0; 6], &l).is_none());
    }
}
