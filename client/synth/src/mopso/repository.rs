//! The external repository (archive) of non-dominated positions (docs/model.md §5.8).

use prfit_core::math::SplitMix64;
use serde::{Deserialize, Serialize};

use super::grid::Grid;
use super::{MopsoSettings, Violation};

/// Non-dominated `(position, fitness, violation)` triples, row-major, in insertion order.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(super) struct Repository {
    /// `len × dimension` positions.
    pub(super) positions: Vec<f64>,
    /// `len × n_objectives` fitness values (minimized).
    pub(super) fitness: Vec<f64>,
    /// `len` violations.
    pub(super) violation: Vec<Violation>,
}

impl Repository {
    /// Number of members, given the objective count.
    pub(super) fn len(&self, n_objectives: usize) -> usize {
        self.fitness.len() / n_objectives.max(1)
    }

    /// Merges a swarm's evaluated positions: the members of `repository ∪ swarm` that no other
    /// one dominates (by the settings' [`super::Dominance`]) stay (old members first, then new
    /// ones in particle order), an exact duplicate of an earlier position is skipped, and while
    /// more than `particles` (the capacity) remain, a random member of a most crowded hypercube
    /// of the (rebuilt) grid is deleted.
    pub(super) fn update(
        &mut self,
        positions: &[f64],
        fitness: &[f64],
        violation: &[Violation],
        (dimension, n_objectives): (usize, usize),
        settings: &MopsoSettings,
        rng: &mut SplitMix64,
    ) {
        let (d, m) = (dimension, n_objectives);
        let (capacity, divisions, rule) = (settings.particles, settings.grid_divisions, settings.dominance);
        let mut cand_x = std::mem::take(&mut self.positions);
        let mut cand_f = std::mem::take(&mut self.fitness);
        let mut cand_v = std::mem::take(&mut self.violation);
        for ((x, f), v) in positions.chunks_exact(d).zip(fitness.chunks_exact(m)).zip(violation) {
            if !cand_x.chunks_exact(d).any(|y| y == x) {
                cand_x.extend_from_slice(x);
                cand_f.extend_from_slice(f);
                cand_v.push(*v);
            }
        }
        let rows: Vec<(&[f64], &Violation)> = cand_f.chunks_exact(m).zip(&cand_v).collect();
        for (i, &row) in rows.iter().enumerate() {
            if !rows.iter().any(|&other| rule.dominates(other, row)) {
                self.positions.extend_from_slice(&cand_x[i * d..(i + 1) * d]);
                self.fitness.extend_from_slice(row.0);
                self.violation.push(*row.1);
            }
        }
        while self.len(m) > capacity {
            let grid = Grid::build(&self.fitness, m, divisions);
            let Some(victim) = grid.select_crowded(rng) else { break };
            self.positions.drain(victim * d..(victim + 1) * d);
            self.fitness.drain(victim * m..(victim + 1) * m);
            self.violation.remove(victim);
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
    use super::super::Dominance;
    use super::*;
    use prfit_core::pareto::dominates;

    fn settings(capacity: usize, dominance: Dominance) -> MopsoSettings {
        MopsoSettings { particles: capacity, dominance, ..MopsoSettings::default() }
    }

    #[test]
    fn keeps_the_non_dominated_union_within_capacity() {
        let mut repo = Repository::default();
        let mut rng = SplitMix64::new(5);
        let ok = |n: usize| vec![Violation::FEASIBLE; n];
        let update = |repo: &mut Repository, x: &[f64], f: &[f64], capacity, rng: &mut SplitMix64| {
            repo.update(x, f, &ok(x.len()), (1, 2), &settings(capacity, Dominance::Penalty), rng);
        };
        // 1-D positions; fitness (x, 1 − x) except the dominated third particle.
        update(&mut repo, &[0.0, 1.0, 2.0], &[0.0, 1.0, 1.0, 0.0, 2.0, 2.0], 10, &mut rng);
        assert_eq!(repo.positions, [0.0, 1.0]);
        // A new point dominating member 1 replaces it; a duplicate position is skipped.
        update(&mut repo, &[3.0, 0.0], &[0.5, -1.0, 0.0, 1.0], 10, &mut rng);
        assert_eq!(repo.positions, [0.0, 3.0]);
        assert_eq!(repo.fitness, [0.0, 1.0, 0.5, -1.0]);
        // Over capacity: trimmed to it.
        let x: Vec<f64> = (0..8).map(|k| 10.0 + k as f64).collect();
        let f: Vec<f64> = (0..8).flat_map(|k| [1.0 + k as f64, -2.0 - k as f64]).collect();
        update(&mut repo, &x, &f, 4, &mut rng);
        assert_eq!(repo.len(2), 4);
        assert_eq!(repo.violation.len(), 4);
        let rows: Vec<&[f64]> = repo.fitness.chunks_exact(2).collect();
        assert!(rows.iter().all(|a| !rows.iter().any(|b| dominates(b, a))));
    }

    #[test]
    fn constrained_domination_keeps_feasible_members_first() {
        let mut rng = SplitMix64::new(5);
        let infeasible = |total, penalty| Violation { total, penalty };
        let mut repo = Repository::default();
        // Infeasible only: the smallest violation stays, the penalty breaks the tie between the
        // first two (fitness is ignored among infeasible members).
        let v = [infeasible(2.0, 5e6), infeasible(2.0, 4e6), infeasible(3.0, 1e3)];
        let constrained = settings(10, Dominance::Constrained);
        repo.update(&[0.0, 1.0, 2.0], &[0.0, 0.0, 9.0, 9.0, -1.0, -1.0], &v, (1, 2), &constrained, &mut rng);
        assert_eq!(repo.positions, [1.0]);
        // A feasible member with worse fitness removes every infeasible one; among feasible
        // members Pareto dominance decides.
        let v = [Violation::FEASIBLE, Violation::FEASIBLE, Violation::FEASIBLE];
        let f = [50.0, 50.0, 10.0, 90.0, 60.0, 60.0];
        repo.update(&[3.0, 4.0, 5.0], &f, &v, (1, 2), &constrained, &mut rng);
        assert_eq!(repo.positions, [3.0, 4.0]);
        assert!(repo.violation.iter().all(Violation::is_feasible));
        // The reference rule compares the fitness alone: the same infeasible batch keeps the
        // best fitness (−1, −1) whatever its violation.
        let mut reference = Repository::default();
        let v = [infeasible(2.0, 5e6), infeasible(2.0, 4e6), infeasible(3.0, 1e3)];
        let penalty = settings(10, Dominance::Penalty);
        reference.update(&[0.0, 1.0, 2.0], &[0.0, 0.0, 9.0, 9.0, -1.0, -1.0], &v, (1, 2), &penalty, &mut rng);
        assert_eq!(reference.positions, [2.0]);
    }
}
