//! Numeric rank check of the actuation Jacobian for catalog rows of unknown rank (docs/model.md §1.6,
//! only `6-RURU:G5P1`).
//!
//! Random designs of the structure are drawn from a SplitMix64 stream seeded with FNV-1a-64 of
//! the catalog name (each parameter uniform in its layout bounds, in layout order); each design
//! is solved at one end-effector pose (the task's first reference point) by the assembly-mode
//! search of docs/model.md §2.3. A converged design is full rank when some assembly mode has
//! `σ_min/σ_max(J_qa_x) ≥ 1e-10`: robots with six-fold symmetric couplings are singular at a
//! symmetric pose in the modes with all legs on the same branch (the rates `v_z` and `ω_z` then
//! both move all actuators equally), so one mode is not enough. One full-rank design admits the
//! structure;
//! 5 converged rank-deficient designs reject it; fewer than 5 converged designs within 200 draws
//! admit it with a warning.
//!
//! `Model::admit` (evaluation/model.rs) runs the check for `Model::compile` on every compilation
//! of a row of unknown rank; rows of known rank never run it, and it never runs per particle. It
//! allocates the parameter layout and a one-point IK workspace; for `6-RURU:G5P1` on the HRC task
//! it takes about 25 ms of CPU time in release (5 of 37 drawn designs converge).

use super::assembly::{AssemblyOptions, AssemblyWorkspace};
use super::frames::WorldToBase;
use super::jacobian::PkmJacobians;
use super::leg_fk::LegFrames;
use super::leg_ik::particle_seed;
use crate::math::linalg::cond6;
use crate::math::{Fnv1a64, Pose, SplitMix64};
use crate::robot::catalog::CatalogEntry;
use crate::robot::geometry::Robot;
use crate::robot::params::{LayoutError, ParameterLayout, ParameterSettings};

/// Converged designs needed for a rejection (docs/model.md §1.6).
pub const RANK_CHECK_SAMPLES: usize = 5;
/// Largest number of designs drawn (docs/model.md §1.6).
pub const RANK_CHECK_MAX_DRAWS: usize = 200;
/// `σ_min/σ_max(J_qa_x)` below this is rank-deficient (docs/model.md §1.6).
pub const RANK_RATIO_LIMIT: f64 = 1e-10;

/// Outcome of the numeric rank check.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RankVerdict {
    /// A converged design has a full-rank `J_qa_x`: admitted.
    FullRank,
    /// [`RANK_CHECK_SAMPLES`] converged designs, all rank-deficient: rejected.
    Deficient,
    /// Fewer converged designs within [`RANK_CHECK_MAX_DRAWS`], none full rank: admitted with a
    /// warning.
    Inconclusive,
}

/// Result and statistics of [`numeric_rank_check`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RankCheckReport {
    /// The verdict.
    pub verdict: RankVerdict,
    /// Designs drawn.
    pub draws: usize,
    /// Designs whose IK converged at the pose.
    pub converged: usize,
    /// Largest `σ_min/σ_max(J_qa_x)` over the modes of the converged designs (0 if none; 0 for
    /// an exactly singular `J_qa_x`).
    pub best_ratio: f64,
}

impl RankCheckReport {
    /// Whether the structure is admitted (with or without warning).
    #[inline]
    pub fn admitted(&self) -> bool {
        self.verdict != RankVerdict::Deficient
    }

    /// Whether admission comes with a warning (too few converged designs).
    #[inline]
    pub fn warning(&self) -> bool {
        self.verdict == RankVerdict::Inconclusive
    }
}

/// Numeric rank check of the catalog row `entry` (docs/model.md §1.6) under the task's parameter
/// `settings`, at the end-effector pose `x_world = [r; φ]` (m; XYZ rad, world frame), e.g. the
/// task's first reference point.
///
/// Design `n` uses the next `len(p)` values `u ∈ [0, 1)` of the stream
/// `SplitMix64(FNV-1a-64(catalog name))`, `p_k = lb_k + (ub_k − lb_k)·u`. Its IK is the
/// assembly-mode search at the single point with default options and the seed
/// [`particle_seed`]`(catalog name, p)`; its ratio is the largest over the modes. Designs with a
/// coupling point out of reach (`‖B_i − A_i‖ > L_leg`) or an invalid base-frame pose count as
/// not converged without an IK. Stops at the first full-rank design.
pub fn numeric_rank_check(
    entry: &CatalogEntry,
    settings: &ParameterSettings,
    x_world: &[f64; 6],
) -> Result<RankCheckReport, LayoutError> {
    let layout = ParameterLayout::for_entry(entry, settings)?;
    let bounds: Vec<(f64, f64)> = layout.parameters().iter().map(|p| (p.lower, p.upper)).collect();
    let mut rng = SplitMix64::new(Fnv1a64::hash(entry.name.as_bytes()));
    let mut p = vec![0.0; bounds.len()];
    let mut frames = [LegFrames::default(); 6];
    let mut ws = AssemblyWorkspace::new(1);
    let mut report =
        RankCheckReport { verdict: RankVerdict::Inconclusive, draws: 0, converged: 0, best_ratio: 0.0 };
    while report.draws < RANK_CHECK_MAX_DRAWS && report.converged < RANK_CHECK_SAMPLES {
        report.draws += 1;
        for (v, &(lo, hi)) in p.iter_mut().zip(&bounds) {
            *v = rng.uniform(lo, hi);
        }
        let Some(ratio) = design_ratio(&layout, &entry.name, &p, x_world, &mut ws, &mut frames) else {
            continue;
        };
        report.converged += 1;
        report.best_ratio = report.best_ratio.max(ratio);
        if ratio >= RANK_RATIO_LIMIT {
            report.verdict = RankVerdict::FullRank;
            return Ok(report);
        }
    }
    if report.converged >= RANK_CHECK_SAMPLES {
        report.verdict = RankVerdict::Deficient;
    }
    Ok(report)
}

/// Largest `σ_min/σ_max(J_qa_x)` over the assembly modes of design `p` at the world pose, `None`
/// if its IK does not converge.
fn design_ratio(
    layout: &ParameterLayout,
    name: &str,
    p: &[f64],
    x_world: &[f64; 6],
    ws: &mut AssemblyWorkspace,
    frames: &mut [LegFrames; 6],
) -> Option<f64> {
    let robot = Robot::new(&layout.to_robot(p).ok()?);
    let x = WorldToBase::new(&robot.t_w_0).pose(x_world, None)?;
    let t_0_e = Pose::from_xyz_euler(&x);
    let t_0_p = robot.platform_pose(&t_0_e);
    let reachable = (0..6).all(|i| {
        let b = t_0_p.transform_point(&robot.platform_frames[i].pos);
        (b - robot.base_frames[i].pos).norm() <= robot.legs[i].reach()
    });
    if !reachable {
        return None;
    }
    let n = ws.solve(&robot, &[t_0_e], particle_seed(name, p), &AssemblyOptions::default()).ok()?;
    let mut best: Option<f64> = None;
    for k in 0..n {
        if !ws.mode_frames(&ws.modes()[k], 0, frames) {
            continue;
        }
        let Ok(jac) = PkmJacobians::new(&robot, &x, frames) else { continue };
        let c = cond6(&jac.j_qa_x);
        let ratio = if c.is_finite() { 1.0 / c } else { 0.0 };
        best = Some(best.map_or(ratio, |b: f64| b.max(ratio)));
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::catalog::{Catalog, RankStatus};
    use crate::robot::chain::LegChain;

    /// First reference point of the HRC task, R1 = (0, 0, 0.85), φ = 0 (docs/model.md §4.4).
    const R1: [f64; 6] = [0.0, 0.0, 0.85, 0.0, 0.0, 0.0];

    /// Rows of `chain` with actuated joint 1 and the given known rank.
    fn rows(catalog: &Catalog, chain: LegChain, rank: RankStatus) -> Vec<&CatalogEntry> {
        let known = |e: &&CatalogEntry| e.structure.chain == chain && e.actuated_joint == 1 && e.rank == rank;
        catalog.entries().iter().filter(known).collect()
    }

    /// Runs the check on `rows` and asserts agreement with the catalog; returns the warnings.
    fn assert_agrees(rows: &[&CatalogEntry]) -> usize {
        let settings = ParameterSettings::hrc();
        let mut warnings = 0;
        for e in rows {
            let r = numeric_rank_check(e, &settings, &R1).unwrap();
            assert_eq!(r.admitted(), e.rank == RankStatus::FullRank, "{e}: {r:?}");
            match r.verdict {
                RankVerdict::FullRank => assert!(r.best_ratio >= RANK_RATIO_LIMIT && r.converged >= 1),
                RankVerdict::Deficient => {
                    assert_eq!(r.converged, RANK_CHECK_SAMPLES);
                    assert!(r.best_ratio < RANK_RATIO_LIMIT);
                }
                RankVerdict::Inconclusive => assert!(r.converged < RANK_CHECK_SAMPLES),
            }
            assert!(r.draws <= RANK_CHECK_MAX_DRAWS);
            warnings += usize::from(r.warning());
        }
        warnings
    }

    /// Every actuated-joint-1 row of known rank, 222 rows (about 5 s of CPU time in release;
    /// `cargo test --release -p prfit-core --lib rank_check -- --nocapture` prints the time per
    /// chain).
    #[test]
    fn agrees_with_the_catalog_on_every_row_of_known_rank() {
        let catalog = Catalog::builtin();
        let mut total = 0;
        for chain in LegChain::ALL {
            let t = std::time::Instant::now();
            let mut all = rows(&catalog, chain, RankStatus::FullRank);
            all.extend(rows(&catalog, chain, RankStatus::Deficient));
            let warnings = assert_agrees(&all);
            assert_eq!(warnings, 0, "{chain}: no warnings expected");
            println!("6-{chain}: {} rows agree, {:?}", all.len(), t.elapsed());
            total += all.len();
        }
        assert_eq!(total, 222);
    }

    #[test]
    fn ruru_g5p1_is_rank_deficient() {
        let catalog = Catalog::builtin();
        let e = catalog.resolve("6-RURU:G5P1").unwrap();
        assert_eq!(e.rank, RankStatus::Unknown);
        let settings = ParameterSettings::hrc();
        let r = numeric_rank_check(e, &settings, &R1).unwrap();
        assert_eq!((r.verdict, r.converged), (RankVerdict::Deficient, RANK_CHECK_SAMPLES), "{r:?}");
        // Structurally singular: σ_min/σ_max sits at the IK accuracy level, far below the limit.
        assert!(r.best_ratio < 1e-2 * RANK_RATIO_LIMIT, "{r:?}");
        assert_eq!(numeric_rank_check(e, &settings, &R1).unwrap(), r, "deterministic");
    }

    #[test]
    fn unreachable_pose_is_inconclusive() {
        let catalog = Catalog::builtin();
        let e = catalog.resolve("6-RUS:G6P4").unwrap();
        let far = [0.0, 0.0, -100.0, 0.0, 0.0, 0.0];
        let r = numeric_rank_check(e, &ParameterSettings::hrc(), &far).unwrap();
        assert_eq!(
            r,
            RankCheckReport {
                verdict: RankVerdict::Inconclusive,
                draws: RANK_CHECK_MAX_DRAWS,
                converged: 0,
                best_ratio: 0.0
            }
        );
        assert!(r.admitted() && r.warning());
    }
}
