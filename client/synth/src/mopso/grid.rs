//! The adaptive hypercube grid over the repository's objective space (docs/model.md §5.8, Coello
//! Coello et al. 2004): leaders come from sparse hypercubes, deletions from crowded ones.

use prfit_core::math::SplitMix64;

/// Quality numerator of a hypercube in the leader roulette (`x / members`, Coello's `x = 10`).
const LEADER_QUALITY: f64 = 10.0;

/// The occupied hypercubes of a grid spanning the per-objective minimum..maximum of a set of
/// fitness rows, `divisions` cells per objective. Built from scratch whenever the repository
/// changes; hypercubes are ordered lexicographically by their cell coordinates, members by
/// index, so every selection is deterministic for a given random stream.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Grid {
    /// Member indices grouped by hypercube.
    members: Vec<usize>,
    /// `members[offsets[c]..offsets[c + 1]]` are the members of hypercube `c`.
    offsets: Vec<usize>,
}

impl Grid {
    /// Grid of the `fitness.len() / n_objectives` rows of `fitness` (row-major, finite).
    /// An objective without spread (all members equal) puts every member into cell 0.
    pub(super) fn build(fitness: &[f64], n_objectives: usize, divisions: usize) -> Self {
        let m = n_objectives.max(1);
        let rows = fitness.len() / m;
        let mut low = vec![f64::INFINITY; m];
        let mut high = vec![f64::NEG_INFINITY; m];
        for row in fitness.chunks_exact(m) {
            for ((lo, hi), &f) in low.iter_mut().zip(high.iter_mut()).zip(row) {
                *lo = lo.min(f);
                *hi = hi.max(f);
            }
        }
        let cells: Vec<usize> = fitness
            .chunks_exact(m)
            .flat_map(|row| row.iter().zip(low.iter().zip(&high)).map(|(&f, (&lo, &hi))| (f, lo, hi)))
            .map(|(f, lo, hi)| cell_index(f, lo, hi, divisions))
            .collect();
        let cell = |i: usize| &cells[i * m..(i + 1) * m];
        let mut members: Vec<usize> = (0..rows).collect();
        // Stable sort: members of one hypercube stay in index order.
        members.sort_by(|&a, &b| cell(a).cmp(cell(b)));
        let mut offsets = Vec::with_capacity(rows + 1);
        for (k, &i) in members.iter().enumerate() {
            if k == 0 || cell(i) != cell(members[k - 1]) {
                offsets.push(k);
            }
        }
        offsets.push(rows);
        Self { members, offsets }
    }

    /// Number of occupied hypercubes.
    pub(super) fn n_cubes(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Members of hypercube `c` (ascending indices).
    pub(super) fn cube(&self, c: usize) -> &[usize] {
        &self.members[self.offsets[c]..self.offsets[c + 1]]
    }

    /// A leader: hypercube by roulette wheel with weight `10 / members`, then a uniformly random
    /// member of it (docs/model.md §5.8). `None` for an empty grid.
    pub(super) fn select_leader(&self, rng: &mut SplitMix64) -> Option<usize> {
        let weight = |c: usize| LEADER_QUALITY / self.cube(c).len() as f64;
        let total: f64 = (0..self.n_cubes()).map(weight).sum();
        let mut ticket = rng.next_f64() * total;
        let mut chosen = self.n_cubes().checked_sub(1)?;
        for c in 0..self.n_cubes() {
            ticket -= weight(c);
            if ticket < 0.0 {
                chosen = c;
                break;
            }
        }
        let cube = self.cube(chosen);
        Some(cube[random_index(rng, cube.len())])
    }

    /// A member to delete from an over-full repository: a uniformly random member of a most
    /// crowded hypercube (ties between equally crowded hypercubes broken uniformly). `None` for
    /// an empty grid.
    pub(super) fn select_crowded(&self, rng: &mut SplitMix64) -> Option<usize> {
        let crowd = (0..self.n_cubes()).map(|c| self.cube(c).len()).max()?;
        let n_crowded = (0..self.n_cubes()).filter(|&c| self.cube(c).len() == crowd).count();
        let pick = random_index(rng, n_crowded);
        let c = (0..self.n_cubes()).filter(|&c| self.cube(c).len() == crowd).nth(pick)?;
        let cube = self.cube(c);
        Some(cube[random_index(rng, cube.len())])
    }
}

/// Cell of `f` on the axis `[lo, hi]` split into `divisions` equal cells; `hi` belongs to the
/// last cell, a degenerate axis (`hi ≤ lo`) has only cell 0. Halved operands keep the span
/// finite for any finite bounds.
fn cell_index(f: f64, lo: f64, hi: f64, divisions: usize) -> usize {
    let span = 0.5 * hi - 0.5 * lo;
    if !(span > 0.0) {
        return 0;
    }
    let t = (0.5 * f - 0.5 * lo) / span;
    // `as` saturates (negative and NaN → 0); the top edge falls into the last cell.
    ((t * divisions as f64).floor() as usize).min(divisions.saturating_sub(1))
}

/// Uniform index in `0..n` (`n ≥ 1`) by the multiply-high method (no modulo bias worth
/// mentioning, one draw).
pub(super) fn random_index(rng: &mut SplitMix64, n: usize) -> usize {
    ((u128::from(rng.next_u64()) * n as u128) >> 64) as usize
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_span_the_member_range() {
        assert_eq!(cell_index(0.0, 0.0, 1.0, 20), 0);
        assert_eq!(cell_index(0.049, 0.0, 1.0, 20), 0);
        assert_eq!(cell_index(0.051, 0.0, 1.0, 20), 1);
        assert_eq!(cell_index(1.0, 0.0, 1.0, 20), 19);
        assert_eq!(cell_index(3.0, 3.0, 3.0, 20), 0, "degenerate axis");
        assert_eq!(cell_index(f64::MAX, -f64::MAX, f64::MAX, 20), 19, "huge span stays finite");
        assert_eq!(cell_index(0.0, -f64::MAX, f64::MAX, 20), 10);
    }

    #[test]
    fn hypercubes_group_members_in_cell_order() {
        // Objective 1 spans [0, 1], objective 2 [0, 2]; 2 divisions.
        let fitness = [0.9, 0.1, 0.0, 2.0, 1.0, 0.0, 0.1, 1.9, 0.2, 0.2];
        let grid = Grid::build(&fitness, 2, 2);
        // Cells: 0 → (1,0), 1 → (0,1), 2 → (1,0), 3 → (0,1), 4 → (0,0).
        assert_eq!(grid.n_cubes(), 3);
        assert_eq!(grid.cube(0), &[4]);
        assert_eq!(grid.cube(1), &[1, 3]);
        assert_eq!(grid.cube(2), &[0, 2]);
    }

    #[test]
    fn leaders_prefer_sparse_and_deletions_crowded_cubes() {
        // One isolated member (index 0) and nine in one cube.
        let mut fitness = vec![0.0, 1.0];
        for k in 0..9 {
            fitness.extend([1.0 - 1e-3 * k as f64, 1e-3 * k as f64]);
        }
        let grid = Grid::build(&fitness, 2, 20);
        assert_eq!(grid.n_cubes(), 2);
        let mut rng = SplitMix64::new(7);
        let draws = 10_000;
        let isolated = (0..draws).filter(|_| grid.select_leader(&mut rng) == Some(0)).count();
        // Expected probability (10/1) / (10/1 + 10/9) = 0.9.
        let p = isolated as f64 / draws as f64;
        assert!((p - 0.9).abs() < 0.02, "p = {p}");
        for _ in 0..100 {
            let victim = grid.select_crowded(&mut rng).unwrap();
            assert_ne!(victim, 0);
            assert!(victim < 10);
        }
    }

    #[test]
    fn degenerate_and_empty_grids() {
        let fitness = [5.0; 12];
        let grid = Grid::build(&fitness, 3, 20);
        assert_eq!(grid.n_cubes(), 1);
        assert_eq!(grid.cube(0), &[0, 1, 2, 3]);
        let mut rng = SplitMix64::new(1);
        assert!(grid.select_leader(&mut rng).is_some_and(|i| i < 4));
        assert!(grid.select_crowded(&mut rng).is_some_and(|i| i < 4));
        let empty = Grid::build(&[], 2, 20);
        assert_eq!(empty.n_cubes(), 0);
        assert_eq!(empty.select_leader(&mut rng), None);
        assert_eq!(empty.select_crowded(&mut rng), None);
    }

    #[test]
    fn random_index_is_in_range_and_covers() {
        let mut rng = SplitMix64::new(3);
        let mut seen = [false; 5];
        for _ in 0..200 {
            let i = random_index(&mut rng, 5);
            seen[i] = true;
        }
        assert!(seen.iter().all(|&s| s));
        assert_eq!(random_index(&mut rng, 1), 0);
    }
}
