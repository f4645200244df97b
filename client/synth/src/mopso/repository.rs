//! The external repository (archive) of non-dominated positions (docs/model.md §5.8).

use prfit_core::math::SplitMix64;
use prfit_core::pareto::dominates;
use serde::{Deserialize, Serialize};

use super::grid::Grid;

/// Non-dominated `(position, fitness)` pairs, row-major, in insertion order.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(super) struct Repository {
    /// `len × dimension` positions.
    pub(super) positions: Vec<f64>,
    /// `len × n_objectives` fitness values (minimized).
    pub(super) fitness: Vec<f64>,
}

impl Repository {
    /// Number of members, given the objective count.
    pub(super) fn len(&self, n_objectives: usize) -> usize {
        self.fitness.len() / n_objectives.max(1)
    }

    /// Merges a swarm's evaluated positions: the members of `repository ∪ swarm` that no other
    /// one dominates stay (old members first, then new ones in particle order), an exact
    /// duplicate of an earlier position is skipped, and while more than `capacity` remain, a
    /// random member of a most crowded hypercube of the (rebuilt) grid is deleted.
    pub(super) fn update(
        &mut self,
        positions: &[f64],
        fitness: &[f64],
        (dimension, n_objectives): (usize, usize),
        (capacity, divisions): (usize, usize),
        rng: &mut SplitMix64,
    ) {
        let (d, m) = (dimension, n_objectives);
        let mut cand_x = std::mem::take(&mut self.positions);
        let mut cand_f = std::mem::take(&mut self.fitness);
        for (x, f) in positions.chunks_exact(d).zip(fitness.chunks_exact(m)) {
            if !cand_x.chunks_exact(d).any(|y| y == x) {
                cand_x.extend_from_slice(x);
                cand_f.extend_from_slice(f);
            }
        }
        let rows: Vec<&[f64]> = cand_f.chunks_exact(m).collect();
        for (i, f) in rows.iter().enumerate() {
            if !rows.iter().any(|g| dominates(g, f)) {
                self.positions.extend_from_slice(&cand_x[i * d..(i + 1) * d]);
                self.fitness.extend_from_slice(f);
            }
        }
        while self.len(m) > capacity {
            let grid = Grid::build(&self.fitness, m, divisions);
            let Some(victim) = grid.select_crowded(rng) else { break };
            self.positions.drain(victim * d..(victim + 1) * d);
            self.fitness.drain(victim * m..(victim + 1) * m);
        }
    }

    /// `(position, fitness)` of every member.
    pub(super) fn members(
        &self,
        dimension: usize,
        n_objectives: usize,
    ) -> impl Iterator<Item = (&[f64], &[f64])> {
        self.positions.chunks_exact(dimension.max(1)).zip(self.fitness.chunks_exact(n_objectives.max(1)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_non_dominated_union_within_capacity() {
        let mut repo = Repository::default();
        let mut rng = SplitMix64::new(5);
        // 1-D positions; fitness (x, 1 − x) except the dominated third particle.
        repo.update(&[0.0, 1.0, 2.0], &[0.0, 1.0, 1.0, 0.0, 2.0, 2.0], (1, 2), (10, 20), &mut rng);
        assert_eq!(repo.positions, [0.0, 1.0]);
        // A new point dominating member 1 replaces it; a duplicate position is skipped.
        repo.update(&[3.0, 0.0], &[0.5, -1.0, 0.0, 1.0], (1, 2), (10, 20), &mut rng);
        assert_eq!(repo.positions, [0.0, 3.0]);
        assert_eq!(repo.fitness, [0.0, 1.0, 0.5, -1.0]);
        // Over capacity: trimmed to it.
        let x: Vec<f64> = (0..8).map(|k| 10.0 + k as f64).collect();
        let f: Vec<f64> = (0..8).flat_map(|k| [1.0 + k as f64, -2.0 - k as f64]).collect();
        repo.update(&x, &f, (1, 2), (4, 20), &mut rng);
        assert_eq!(repo.len(2), 4);
        let rows: Vec<&[f64]> = repo.fitness.chunks_exact(2).collect();
        assert!(rows.iter().all(|a| !rows.iter().any(|b| dominates(b, a))));
    }
}
