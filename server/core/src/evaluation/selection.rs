//! Assembly-mode selection (docs/model.md §5.5, §5.1 step 6).
//!
//! Each surviving assembly mode of a particle is summarized by a [`ModeSummary`]; the
//! particle reports the mode chosen by [`select_mode`]. The summaries hold only what the
//! choice may depend on: soft-limit violations are not part of them, so they cannot
//! influence it.

use std::cmp::Ordering;

use crate::pareto::{MODE_ZERO_DIFFERENCE, dominates, shift_to_minimum};
use crate::task::{ModeSelection, Objective, ObjectiveSettings};

/// Capacity of the objective vector of a mode: every objective of [`Objective::ALL`].
pub const MAX_OBJECTIVES: usize = Objective::ALL.len();

/// What the selection needs to know about one assembly mode (docs/model.md §5.5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModeSummary {
    /// `None` for a valid mode; otherwise the band value `fval` of its first (hard)
    /// violation (docs/model.md §5.2).
    pub penalty: Option<f64>,
    /// Normalized objectives of a valid mode in the order of the enabled list
    /// (`ObjectiveSettings::list`); unused entries are 0.
    pub objectives: [f64; MAX_OBJECTIVES],
    /// `max_k cond(J_qa_x)` over the trajectory samples (first tie-breaker).
    pub max_cond: f64,
    /// Total moved mass (kg, second tie-breaker).
    pub moved_mass: f64,
}

impl ModeSummary {
    /// A valid mode with its normalized objectives (enabled order; entries beyond
    /// [`MAX_OBJECTIVES`] are ignored), `max_k cond(J_qa_x)` and moved mass (kg).
    pub fn valid(objectives: &[f64], max_cond: f64, moved_mass: f64) -> Self {
        debug_assert!(objectives.len() <= MAX_OBJECTIVES, "more objectives than Objective::ALL");
        let mut values = [0.0; MAX_OBJECTIVES];
        for (v, o) in values.iter_mut().zip(objectives) {
            *v = *o;
        }
        ModeSummary { penalty: None, objectives: values, max_cond, moved_mass }
    }

    /// An invalid mode with the band value `penalty` of its first violation.
    pub fn invalid(penalty: f64) -> Self {
        ModeSummary {
            penalty: Some(penalty),
            objectives: [0.0; MAX_OBJECTIVES],
            max_cond: f64::NAN,
            moved_mass: f64::NAN,
        }
    }

    /// Whether the mode passed every hard check.
    #[inline]
    pub fn is_valid(&self) -> bool {
        self.penalty.is_none()
    }
}

/// The mode a particle reports (docs/model.md §5.5): an index into `modes`, which must be in
/// ascending assembly-mode index order (positions are the "smallest index" tie-breaker);
/// `None` only if `modes` is empty. At most 2⁶ = 64 modes exist (docs/model.md §2.3); the
/// function has no capacity limit and does not allocate.
///
/// * **Valid modes, `mode_selection = "pareto"` and ≥ 2 enabled objectives**: per objective
///   the minimum over the valid modes is subtracted and differences below 1e-10 are zeroed
///   ([`MODE_ZERO_DIFFERENCE`]); the candidates are the modes not Pareto-dominated on these
///   shifted vectors. Weights play no part.
/// * **Valid modes, one objective or `"scalar"`**: the candidates are the modes of minimum
///   aggregate (`ObjectiveSettings::aggregate`, the band-0 `fval`; exact ties only).
/// * Among the candidates the tie-breakers decide, in order: smallest `max_k cond(J_qa_x)`,
///   smallest moved mass, smallest index. docs/model.md §5.5 does not rank non-dominated modes
///   against each other, so every non-dominated mode counts as tied and the same
///   documented tie-breakers choose: the best-conditioned mode is the most robust
///   representative of the front, and no objective is preferred over another.
/// * **No valid mode**: the lowest penalty wins, ties by the lowest index.
///
/// NaN never panics: it ranks last in every comparison (and a NaN objective neither
/// dominates nor is dominated).
pub fn select_mode(
    modes: &[ModeSummary],
    selection: ModeSelection,
    objectives: &ObjectiveSettings,
) -> Option<usize> {
    let by_index = |a: &usize, b: &usize| a.cmp(b);
    if !modes.iter().any(ModeSummary::is_valid) {
        let penalty = |i: usize| modes[i].penalty.unwrap_or(f64::NAN);
        return (0..modes.len()).min_by(|a, b| nan_last(penalty(*a), penalty(*b)).then(by_index(a, b)));
    }
    let dim = objectives.list.len().min(MAX_OBJECTIVES);
    let valid = move |i: &usize| modes[*i].is_valid();
    let tie_break = |a: &usize, b: &usize| {
        let (ma, mb) = (&modes[*a], &modes[*b]);
        nan_last(ma.max_cond, mb.max_cond).then(nan_last(ma.moved_mass, mb.moved_mass)).then(by_index(a, b))
    };

    if selection == ModeSelection::Pareto && dim >= 2 {
        let mut minima = [f64::INFINITY; MAX_OBJECTIVES];
        for m in modes.iter().filter(|m| m.is_valid()) {
            for (lo, v) in minima.iter_mut().zip(&m.objectives[..dim]) {
                *lo = lo.min(*v);
            }
        }
        let shifted = |i: usize| -> [f64; MAX_OBJECTIVES] {
            std::array::from_fn(|k| {
                if k < dim {
                    shift_to_minimum(modes[i].objectives[k], minima[k], MODE_ZERO_DIFFERENCE)
                } else {
                    0.0
                }
            })
        };
        let non_dominated = |i: &usize| {
            let row = shifted(*i);
            !(0..modes.len()).filter(valid).any(|j| j != *i && dominates(&shifted(j)[..dim], &row[..dim]))
        };
        (0..modes.len()).filter(valid).filter(non_dominated).min_by(tie_break)
    } else {
        let aggregate = |i: usize| objectives.aggregate(&modes[i].objectives[..dim]);
        let best = (0..modes.len()).filter(valid).map(aggregate).min_by(|a, b| nan_last(*a, *b))?;
        (0..modes.len())
            .filter(valid)
            .filter(|i| nan_last(aggregate(*i), best) == Ordering::Equal)
            .min_by(tie_break)
    }
}

/// Total order on `f64` with NaN after `+∞` (and equal to itself); `−0 = +0`.
#[inline]
fn nan_last(a: f64, b: f64) -> Ordering {
    match (a.is_nan(), b.is_nan()) {
        (false, false) => a.partial_cmp(&b).unwrap_or(Ordering::Equal),
        (true, true) => Ordering::Equal,
        (true, false) => Ordering::Greater,
        (false, true) => Ordering::Less,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(n: usize) -> ObjectiveSettings {
        ObjectiveSettings::with_equal_weights(Objective::ALL[..n].to_vec())
    }

    #[test]
    fn pareto_front_then_tie_breakers() {
        let modes = [
            ModeSummary::valid(&[100.0, 200.0], 50.0, 10.0), // 0: front
            ModeSummary::valid(&[150.0, 250.0], 1.0, 1.0),   // 1: dominated by 0 (best cond anyway)
            ModeSummary::valid(&[300.0, 100.0], 40.0, 12.0), // 2: front, best cond on the front
            ModeSummary::invalid(5.0),                       // never chosen while a mode is valid
        ];
        let s = settings(2);
        assert_eq!(select_mode(&modes, ModeSelection::Pareto, &s), Some(2));
        // Scalar: aggregates 150, 200, 200 → mode 0 regardless of conditioning.
        assert_eq!(select_mode(&modes, ModeSelection::Scalar, &s), Some(0));
        // Equal cond on the front → smaller mass; equal mass → smaller index.
        let mut m = modes;
        m[2].max_cond = 50.0;
        assert_eq!(select_mode(&m, ModeSelection::Pareto, &s), Some(0));
        m[2].moved_mass = 10.0;
        assert_eq!(select_mode(&m, ModeSelection::Pareto, &s), Some(0));
        m[0].moved_mass = 11.0;
        assert_eq!(select_mode(&m, ModeSelection::Pareto, &s), Some(2));
    }

    #[test]
    fn near_minimum_differences_are_zeroed() {
        // Mode 1 is worse than mode 0 by 5e-11 in f1 only: after the column-minimum
        // subtraction both are 0 there, so neither dominates and the better-conditioned
        // mode 1 wins. A difference of 1e-9 is kept and mode 0 dominates.
        let s = settings(2);
        let modes = [
            ModeSummary::valid(&[10.0, 20.0], 9.0, 1.0),
            ModeSummary::valid(&[10.0 + 5e-11, 20.0], 8.0, 1.0),
        ];
        assert_eq!(select_mode(&modes, ModeSelection::Pareto, &s), Some(1));
        let far = [modes[0], ModeSummary::valid(&[10.0 + 1e-9, 20.0], 8.0, 1.0)];
        assert_eq!(select_mode(&far, ModeSelection::Pareto, &s), Some(0));
    }

    #[test]
    fn single_objective_and_scalar_use_the_weighted_aggregate() {
        // One objective: "pareto" falls back to the minimum aggregate.
        let one = settings(1);
        let modes = [ModeSummary::valid(&[3.0], 1.0, 1.0), ModeSummary::valid(&[2.0], 9.0, 9.0)];
        assert_eq!(select_mode(&modes, ModeSelection::Pareto, &one), Some(1));
        // Weights matter for the scalar choice: (1·a + 3·b)/4.
        let mut w = settings(2);
        w.weights = vec![1.0, 3.0];
        let modes = [ModeSummary::valid(&[0.0, 10.0], 1.0, 1.0), ModeSummary::valid(&[20.0, 2.0], 1.0, 1.0)];
        assert_eq!(select_mode(&modes, ModeSelection::Scalar, &w), Some(1)); // 7.5 vs 6.5
        w.weights = vec![3.0, 1.0];
        assert_eq!(select_mode(&modes, ModeSelection::Scalar, &w), Some(0)); // 2.5 vs 15.5
        // Exact aggregate ties go to the tie-breakers (smaller cond: mode 1).
        let tied = [ModeSummary::valid(&[4.0, 6.0], 3.0, 1.0), ModeSummary::valid(&[6.0, 4.0], 2.0, 1.0)];
        assert_eq!(select_mode(&tied, ModeSelection::Scalar, &settings(2)), Some(1));
    }

    #[test]
    fn invalid_modes_choose_lowest_penalty_then_index() {
        let s = settings(6);
        let modes = [
            ModeSummary::invalid(3e7),
            ModeSummary::invalid(2e7),
            ModeSummary::invalid(f64::NAN),
            ModeSummary::invalid(2e7),
        ];
        assert_eq!(select_mode(&modes, ModeSelection::Pareto, &s), Some(1));
        assert_eq!(select_mode(&modes[2..], ModeSelection::Scalar, &s), Some(1));
        assert_eq!(select_mode(&[], ModeSelection::Pareto, &s), None);
    }

    #[test]
    fn nan_never_panics_and_ranks_last() {
        let s = settings(2);
        let modes = [
            ModeSummary::valid(&[1.0, 1.0], f64::NAN, 1.0),
            ModeSummary::valid(&[1.0, 1.0], 5.0, f64::NAN),
            ModeSummary::valid(&[f64::NAN, 0.0], 1.0, 1.0),
        ];
        // Modes 0, 1 tie on the front with the NaN-objective mode 2; cond 1.0 < 5.0 < NaN.
        assert_eq!(select_mode(&modes, ModeSelection::Pareto, &s), Some(2));
        // Scalar: mode 2 has a NaN aggregate → last; modes 0, 1 tie → cond 5.0 beats NaN.
        assert_eq!(select_mode(&modes, ModeSelection::Scalar, &s), Some(1));
        assert_eq!(nan_last(f64::NAN, f64::INFINITY), Ordering::Greater);
        assert_eq!(nan_last(-0.0, 0.0), Ordering::Equal);
    }

    #[test]
    fn full_set_of_64_modes_is_deterministic() {
        // 64 modes on a 3-objective trade-off: the choice is the same for every call and
        // equals the brute-force definition.
        let s = settings(3);
        let modes: [ModeSummary; 64] = std::array::from_fn(|i| {
            let t = i as f64 / 63.0;
            let wobble = ((i * 37) % 11) as f64;
            ModeSummary::valid(&[100.0 * t + wobble, 100.0 * (1.0 - t) + wobble, 50.0], 10.0 + wobble, 5.0)
        });
        let chosen = select_mode(&modes, ModeSelection::Pareto, &s).unwrap();
        assert_eq!(select_mode(&modes, ModeSelection::Pareto, &s), Some(chosen));
        let front: Vec<usize> = crate::pareto::non_dominated(
            &modes.iter().map(|m| m.objectives[..3].to_vec()).collect::<Vec<_>>(),
        )
        .collect();
        assert!(front.contains(&chosen));
        let best = front
            .iter()
            .copied()
            .min_by(|a, b| modes[*a].max_cond.total_cmp(&modes[*b].max_cond).then(a.cmp(b)))
            .unwrap();
        assert_eq!(chosen, best);
    }
}
