//! Pareto dominance for minimization on `f64` objective vectors (docs/model.md §5.5, §5.8).
//!
//! Every function takes rows of one fixed dimension (`&[R]` with `R: AsRef<[f64]>`, e.g.
//! `[f64; N]`, `Vec<f64>` or `&[f64]`), never allocates except where noted, and is
//! deterministic: results are indices in ascending order, ties never depend on iteration
//! order. A row containing NaN neither dominates nor is dominated (every comparison with
//! NaN fails), so it is always non-dominated; callers filter such rows if that matters.

/// Differences below this are zero in the assembly-mode comparison (docs/model.md §5.5).
pub const MODE_ZERO_DIFFERENCE: f64 = 1e-10;

/// Whether `a` Pareto-dominates `b` (minimization): `a_k ≤ b_k` for every k and `a_k < b_k`
/// for at least one k. Rows of different length compare on the common prefix.
#[inline]
pub fn dominates(a: &[f64], b: &[f64]) -> bool {
    dominates_within(a, b, 0.0)
}

/// [`dominates`] with differences `|a_k − b_k| < tol` treated as equal: `a` dominates `b`
/// if no component is worse by `tol` or more and one is better by `tol` or more.
/// `tol = 0` is exact dominance.
#[inline]
pub fn dominates_within(a: &[f64], b: &[f64], tol: f64) -> bool {
    let mut better = false;
    for (x, y) in a.iter().zip(b) {
        let d = x - y;
        if d.abs() < tol {
            continue;
        }
        if d > 0.0 || d.is_nan() {
            return false;
        }
        better |= d < 0.0;
    }
    better
}

/// Indices (ascending) of the rows not dominated by any other row (exact dominance).
/// Identical rows do not dominate each other, so all copies are kept. `O(n²·dim)`, no
/// allocation.
pub fn non_dominated<R: AsRef<[f64]>>(rows: &[R]) -> impl Iterator<Item = usize> + '_ {
    non_dominated_within(rows, 0.0)
}

/// [`non_dominated`] with the tolerant comparison of [`dominates_within`].
pub fn non_dominated_within<R: AsRef<[f64]>>(rows: &[R], tol: f64) -> impl Iterator<Item = usize> + '_ {
    (0..rows.len()).filter(move |&i| {
        let row = rows[i].as_ref();
        !rows.iter().enumerate().any(|(j, other)| j != i && dominates_within(other.as_ref(), row, tol))
    })
}

/// Per-column minimum over `rows` into `minima` (length = dimension; NaN entries are
/// ignored, a column without a number gives `+∞`).
pub fn column_minima<R: AsRef<[f64]>>(rows: &[R], minima: &mut [f64]) {
    minima.fill(f64::INFINITY);
    for row in rows {
        for (m, v) in minima.iter_mut().zip(row.as_ref()) {
            *m = m.min(*v);
        }
    }
}

/// `value − minimum`, zeroed if below `tol` (docs/model.md §5.5 preprocessing of one entry).
#[inline]
pub fn shift_to_minimum(value: f64, minimum: f64, tol: f64) -> f64 {
    let d = value - minimum;
    if d < tol { 0.0 } else { d }
}

/// In place, the docs/model.md §5.5 preprocessing: subtract the column minima and zero the
/// differences below `tol` ([`MODE_ZERO_DIFFERENCE`]), so entries within `tol` of the best
/// value of their column tie exactly. No allocation.
pub fn subtract_column_minima<R: AsRef<[f64]> + AsMut<[f64]>>(rows: &mut [R], tol: f64) {
    let dim = rows.first().map_or(0, |r| r.as_ref().len());
    for k in 0..dim {
        let minimum = rows.iter().filter_map(|r| r.as_ref().get(k)).fold(f64::INFINITY, |m, v| m.min(*v));
        for row in rows.iter_mut() {
            if let Some(v) = row.as_mut().get_mut(k) {
                *v = shift_to_minimum(*v, minimum, tol);
            }
        }
    }
}

/// Exact hypervolume of 2-D points (minimization) bounded by `reference`: the area of
/// `⋃_p [p₁, r₁] × [p₂, r₂]`. Points not strictly better than `reference` in both
/// coordinates (or with NaN) contribute nothing; dominated points and duplicates are
/// harmless. Sorts a copy of the contributing points (one allocation), `O(n log n)`.
pub fn hypervolume_2d(points: &[[f64; 2]], reference: [f64; 2]) -> f64 {
    let mut front: Vec<[f64; 2]> =
        points.iter().filter(|p| p[0] < reference[0] && p[1] < reference[1]).copied().collect();
    front.sort_unstable_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    // Horizontal slabs: in ascending x, each point that lowers the best y so far adds the
    // slab [x, r₁] × [y, y_best].
    let mut best_y = reference[1];
    let mut volume = 0.0;
    for p in &front {
        if p[1] < best_y {
            volume += (reference[0] - p[0]) * (best_y - p[1]);
            best_y = p[1];
        }
    }
    volume
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dominance_is_strict_and_irreflexive() {
        assert!(dominates(&[1.0, 2.0], &[1.0, 3.0]));
        assert!(dominates(&[0.0, 2.0], &[1.0, 3.0]));
        assert!(!dominates(&[1.0, 3.0], &[1.0, 2.0]));
        assert!(!dominates(&[1.0, 2.0], &[1.0, 2.0]), "equal rows");
        assert!(!dominates(&[0.0, 4.0], &[1.0, 3.0]), "trade-off");
        assert!(!dominates(&[f64::NAN, 1.0], &[2.0, 2.0]));
        assert!(!dominates(&[1.0, 1.0], &[f64::NAN, 2.0]));
        // Within a tolerance, small differences neither help nor hurt.
        assert!(!dominates_within(&[1.0, 2.0 - 1e-12], &[1.0, 2.0], 1e-10));
        assert!(dominates_within(&[1.0 + 1e-12, 1.0], &[1.0, 2.0], 1e-10));
        assert!(!dominates(&[1.0 + 1e-12, 1.0], &[1.0, 2.0]));
    }

    #[test]
    fn non_dominated_set_in_index_order() {
        let rows = [
            [3.0, 1.0], // 0: front
            [2.0, 2.0], // 1: front
            [2.5, 2.5], // 2: dominated by 1
            [1.0, 3.0], // 3: front
            [2.0, 2.0], // 4: duplicate of 1, kept
            [4.0, 4.0], // 5: dominated
        ];
        assert_eq!(non_dominated(&rows).collect::<Vec<_>>(), [0, 1, 3, 4]);
        // Slices of slices work too; a NaN row is never dominated and dominates nothing.
        let v: Vec<Vec<f64>> = vec![vec![1.0, 1.0], vec![f64::NAN, 0.0], vec![2.0, 2.0]];
        assert_eq!(non_dominated(&v).collect::<Vec<_>>(), [0, 1]);
        let empty: [[f64; 2]; 0] = [];
        assert_eq!(non_dominated(&empty).count(), 0);
        // The tolerance merges near-ties that exact dominance separates.
        let near = [[1.0, 2.0], [1.0 + 1e-12, 2.0]];
        assert_eq!(non_dominated(&near).collect::<Vec<_>>(), [0]);
        assert_eq!(non_dominated_within(&near, 1e-10).collect::<Vec<_>>(), [0, 1]);
    }

    #[test]
    fn column_minima_shift_zeroes_near_minimum_entries() {
        let mut rows = [[5.0, 1.0 + 5e-11, 7.0], [3.0, 1.0, 9.0], [3.0 + 2e-10, 4.0, 7.0]];
        let mut minima = [0.0; 3];
        column_minima(&rows, &mut minima);
        assert_eq!(minima, [3.0, 1.0, 7.0]);
        subtract_column_minima(&mut rows, MODE_ZERO_DIFFERENCE);
        assert_eq!(rows[0], [2.0, 0.0, 0.0]);
        assert_eq!(rows[1], [0.0, 0.0, 2.0]);
        assert_eq!(rows[2][1..], [3.0, 0.0]);
        // 2e-10 is kept (only differences below 1e-10 vanish).
        assert!(rows[2][0] > 1e-10 && rows[2][0] < 3e-10);
        assert_eq!(shift_to_minimum(1.0 + 5e-11, 1.0, 1e-10), 0.0);
    }

    #[test]
    fn hypervolume_of_known_sets() {
        let r = [4.0, 4.0];
        assert_eq!(hypervolume_2d(&[], r), 0.0);
        assert_eq!(hypervolume_2d(&[[1.0, 3.0]], r), 3.0);
        // Two overlapping boxes: 3 + 6 − 2.
        assert_eq!(hypervolume_2d(&[[2.0, 1.0], [1.0, 3.0]], r), 7.0);
        // Dominated points, duplicates, points outside the box and NaN change nothing.
        let noisy = [[2.0, 1.0], [3.0, 3.0], [1.0, 3.0], [2.0, 1.0], [5.0, 0.0], [0.0, 4.0], [f64::NAN, 0.0]];
        assert_eq!(hypervolume_2d(&noisy, r), 7.0);
    }

    #[test]
    fn hypervolume_converges_on_zdt1_front() {
        // ZDT1 front f₂ = 1 − √f₁ with reference (1, 1): HV = ∫₀¹ √x dx = 2/3. Samples
        // underestimate it by at most the staircase error ~1/n.
        let n = 2000;
        let front: Vec<[f64; 2]> = (0..=n)
            .map(|i| {
                let f1 = i as f64 / n as f64;
                [f1, 1.0 - f1.sqrt()]
            })
            .collect();
        let hv = hypervolume_2d(&front, [1.0, 1.0]);
        assert!(hv < 2.0 / 3.0 && 2.0 / 3.0 - hv < 1e-3, "hv {hv}");
        // Order does not matter.
        let mut reversed = front.clone();
        reversed.reverse();
        assert_eq!(hypervolume_2d(&reversed, [1.0, 1.0]), hv);
    }
}
