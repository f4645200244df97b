//! Multi-objective particle swarm optimization of `prfit synth` (docs/model.md §5.8): the MOPSO of
//! Coello Coello, Pulido and Lechuga (2004) with an external repository and an adaptive grid.
//!
//! The optimizer is driven ask/tell: [`Mopso::positions`] are the positions to evaluate next
//! (one batch), [`Mopso::tell`] takes their fitness and moves the swarm. The complete state is
//! plain data (serde) so a run can be checkpointed between iterations and resumed bit for bit;
//! every random number comes from one SplitMix64 stream seeded by the caller.

mod grid;
mod repository;

use prfit_core::math::SplitMix64;
use prfit_core::pareto::dominates;
use serde::{Deserialize, Serialize};

use grid::Grid;
use repository::Repository;

/// Parameters of the swarm (docs/model.md §5.8); [`Default`] gives the reference values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MopsoSettings {
    /// Swarm size, also the repository capacity (`--particles`).
    pub particles: usize,
    /// Inertia weight `w` of the velocity update.
    pub inertia: f64,
    /// Cognitive coefficient `c1` (pull towards the personal best).
    pub c1: f64,
    /// Social coefficient `c2` (pull towards the leader).
    pub c2: f64,
    /// Hypercube divisions per objective of the adaptive grid.
    pub grid_divisions: usize,
    /// Velocity limit per coordinate as a fraction of its range `upper − lower`.
    pub max_velocity_fraction: f64,
    /// Uniform mutation rate `u` of the reference scheme (see [`Mopso::tell`]): the fraction
    /// of the swarm's second third re-drawn uniformly in the bounds every iteration;
    /// `None` = `1/d` (docs/model.md §5.8).
    pub mutation_rate: Option<f64>,
    /// Planned iterations `T` (`--iterations`): the swarm's last third is re-drawn with the
    /// decaying fraction `(1 − t/T)^(5d)`; 0 disables that part.
    pub iterations: u32,
}

impl Default for MopsoSettings {
    /// 50 particles, `w = 0.4`, `c1 = c2 = 2`, 20 grid divisions, velocity ≤ 5 % of the range,
    /// mutation rate `1/d` (docs/model.md §5.8).
    fn default() -> Self {
        Self {
            particles: 50,
            inertia: 0.4,
            c1: 2.0,
            c2: 2.0,
            grid_divisions: 20,
            max_velocity_fraction: 0.05,
            mutation_rate: None,
            iterations: 0,
        }
    }
}

/// Invalid input of [`Mopso::new`], [`Mopso::tell`] or a deserialized state.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MopsoError {
    /// `lower` and `upper` differ in length.
    #[error("bounds: {lower} lower and {upper} upper values")]
    BoundsLength {
        /// Length of `lower`.
        lower: usize,
        /// Length of `upper`.
        upper: usize,
    },
    /// No parameters to optimize.
    #[error("the search space has no dimension")]
    NoDimensions,
    /// A bound pair is non-finite, inverted or spans more than the `f64` range.
    #[error("bounds of parameter {index}: [{lower}, {upper}] is not a finite interval")]
    InvalidBounds {
        /// Parameter index.
        index: usize,
        /// Its lower bound.
        lower: f64,
        /// Its upper bound.
        upper: f64,
    },
    /// `particles == 0`.
    #[error("the swarm needs at least one particle")]
    NoParticles,
    /// `n_objectives == 0`.
    #[error("at least one objective is required")]
    NoObjectives,
    /// A setting outside its domain (negative or non-finite coefficient, zero divisions,
    /// mutation rate outside [0, 1], swarm too large).
    #[error("invalid MOPSO setting {name} = {value}")]
    InvalidSetting {
        /// Setting name.
        name: &'static str,
        /// Offending value.
        value: f64,
    },
    /// [`Mopso::tell`] got a fitness slice of the wrong length.
    #[error("fitness has {actual} values, expected {expected} (particles × objectives)")]
    FitnessLength {
        /// `n_particles · n_objectives`.
        expected: usize,
        /// Length received.
        actual: usize,
    },
    /// [`Mopso::tell`] got a NaN or infinite fitness value.
    #[error("fitness of particle {particle}, objective {objective} is not finite ({value})")]
    NonFiniteFitness {
        /// Particle index.
        particle: usize,
        /// Objective index.
        objective: usize,
        /// The value.
        value: f64,
    },
    /// A deserialized state whose parts do not fit together.
    #[error("inconsistent MOPSO state: {0}")]
    InconsistentState(&'static str),
}

/// One multi-objective particle swarm (docs/model.md §5.8): `n` particles in the box
/// `[lower, upper] ⊂ ℝᵈ`, `m` objectives to minimize, a repository of at most `n`
/// non-dominated positions. The value is the complete optimizer state (checkpoints); a
/// deserialized state is validated.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self")]
pub struct Mopso {
    settings: MopsoSettings,
    lower: Vec<f64>,
    upper: Vec<f64>,
    n_objectives: usize,
    iteration: u32,
    rng_state: u64,
    /// `n × d` positions to evaluate next.
    positions: Vec<f64>,
    /// `n × d` velocities that produced `positions`.
    velocities: Vec<f64>,
    /// `n × d` personal best positions (meaningful once `iteration > 0`).
    pbest_positions: Vec<f64>,
    /// `n × m` personal best fitness; empty before the first [`Mopso::tell`].
    pbest_fitness: Vec<f64>,
    repository: Repository,
}

// The derives with `remote = "Self"` generate the inherent `Mopso::serialize` and
// `Mopso::deserialize`; the trait impls wrap them, validating a deserialized state.
impl Serialize for Mopso {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        Mopso::serialize(self, serializer)
    }
}

impl<'de> Deserialize<'de> for Mopso {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let mopso = Mopso::deserialize(deserializer)?;
        mopso.check_state().map_err(serde::de::Error::custom)?;
        Ok(mopso)
    }
}

impl Mopso {
    /// A swarm with positions uniform in `[lower, upper]` and zero velocities; the random
    /// stream is `SplitMix64::new(seed)` (docs/model.md §5.8). `lower_j = upper_j` fixes parameter j.
    pub fn new(
        settings: MopsoSettings,
        lower: &[f64],
        upper: &[f64],
        n_objectives: usize,
        seed: u64,
    ) -> Result<Self, MopsoError> {
        check_problem(&settings, lower, upper, n_objectives)?;
        let n = settings.particles;
        let d = lower.len();
        let mut rng = SplitMix64::new(seed);
        let positions: Vec<f64> = (0..n * d).map(|k| rng.uniform(lower[k % d], upper[k % d])).collect();
        Ok(Self {
            settings,
            lower: lower.to_vec(),
            upper: upper.to_vec(),
            n_objectives,
            iteration: 0,
            rng_state: rng.state(),
            velocities: vec![0.0; n * d],
            pbest_positions: positions.clone(),
            positions,
            pbest_fitness: Vec::new(),
            repository: Repository::default(),
        })
    }

    /// The positions to evaluate next, `n × d` row-major.
    pub fn positions(&self) -> &[f64] {
        &self.positions
    }

    /// The velocities of the last move, `n × d` row-major (zero before the first move).
    pub fn velocities(&self) -> &[f64] {
        &self.velocities
    }

    /// The settings the swarm was created with.
    pub fn settings(&self) -> &MopsoSettings {
        &self.settings
    }

    /// Lower bounds of the search box (length d).
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Upper bounds of the search box (length d).
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// Number of [`Mopso::tell`] calls so far (0 = the initial swarm is pending).
    pub fn iteration(&self) -> u32 {
        self.iteration
    }

    /// Parameter count d.
    pub fn dimension(&self) -> usize {
        self.lower.len()
    }

    /// Objective count m.
    pub fn n_objectives(&self) -> usize {
        self.n_objectives
    }

    /// Swarm size n (also the repository capacity).
    pub fn n_particles(&self) -> usize {
        self.settings.particles
    }

    /// `(position, fitness)` of every repository member: the non-dominated set found so far
    /// (at most n members, empty before the first [`Mopso::tell`]).
    pub fn repository(&self) -> impl Iterator<Item = (&[f64], &[f64])> {
        self.repository.members(self.dimension(), self.n_objectives)
    }

    /// Number of repository members.
    pub fn repository_len(&self) -> usize {
        self.repository.len(self.n_objectives)
    }

    /// Takes the fitness (`n × m` row-major, minimized, finite) of [`Mopso::positions`],
    /// updates the personal bests and the repository, then moves the swarm to new positions
    /// (docs/model.md §5.8). On error the state is unchanged.
    pub fn tell(&mut self, fitness: &[f64]) -> Result<(), MopsoError> {
        let (n, d, m) = (self.n_particles(), self.dimension(), self.n_objectives);
        if fitness.len() != n * m {
            return Err(MopsoError::FitnessLength { expected: n * m, actual: fitness.len() });
        }
        if let Some(k) = fitness.iter().position(|f| !f.is_finite()) {
            return Err(MopsoError::NonFiniteFitness {
                particle: k / m,
                objective: k % m,
                value: fitness[k],
            });
        }
        let mut rng = SplitMix64::new(self.rng_state);
        self.update_personal_bests(fitness, &mut rng);
        let capacity = (self.settings.particles, self.settings.grid_divisions);
        self.repository.update(&self.positions, fitness, (d, m), capacity, &mut rng);
        self.move_swarm(&mut rng);
        self.rng_state = rng.state();
        self.iteration = self.iteration.saturating_add(1);
        Ok(())
    }

    /// Personal bests: the first evaluation initializes them; later a new position replaces
    /// its personal best if it dominates it, or with probability 1/2 if neither dominates.
    fn update_personal_bests(&mut self, fitness: &[f64], rng: &mut SplitMix64) {
        if self.pbest_fitness.is_empty() {
            self.pbest_positions.copy_from_slice(&self.positions);
            self.pbest_fitness = fitness.to_vec();
            return;
        }
        let (d, m) = (self.dimension(), self.n_objectives);
        for (i, new) in fitness.chunks_exact(m).enumerate() {
            let best = &self.pbest_fitness[i * m..(i + 1) * m];
            let replace = dominates(new, best) || (!dominates(best, new) && rng.next_f64() < 0.5);
            if replace {
                self.pbest_fitness[i * m..(i + 1) * m].copy_from_slice(new);
                self.pbest_positions[i * d..(i + 1) * d].copy_from_slice(&self.positions[i * d..(i + 1) * d]);
            }
        }
    }

    /// One move of every particle: leader from the grid, velocity update limited to the
    /// velocity bound, step, mutation, clamping to the box with the velocity reversed on a
    /// clamped coordinate (docs/model.md §5.8).
    ///
    /// Mutation as the reference MOPSO: the swarm is split into thirds; the first is never
    /// mutated, of the second `round(u · size)` particles (`u` = mutation rate) and of the third
    /// `round((1 − t/T)^(5d) · size)` particles are re-drawn uniformly in the bounds.
    fn move_swarm(&mut self, rng: &mut SplitMix64) {
        let (d, m) = (self.dimension(), self.n_objectives);
        let s = &self.settings;
        let grid = Grid::build(&self.repository.fitness, m, s.grid_divisions);
        let rows = self.positions.chunks_exact_mut(d).zip(self.velocities.chunks_exact_mut(d));
        for (i, (x, v)) in rows.enumerate() {
            let pbest = &self.pbest_positions[i * d..(i + 1) * d];
            // The repository is never empty after an update; the personal best stands in.
            let leader =
                grid.select_leader(rng).map_or(pbest, |h| &self.repository.positions[h * d..(h + 1) * d]);
            for j in 0..d {
                let (lo, hi) = (self.lower[j], self.upper[j]);
                let v_max = s.max_velocity_fraction * (hi - lo);
                let (r1, r2) = (rng.next_f64(), rng.next_f64());
                let vj = s.inertia * v[j] + s.c1 * r1 * (pbest[j] - x[j]) + s.c2 * r2 * (leader[j] - x[j]);
                v[j] = if vj.is_nan() { 0.0 } else { vj.clamp(-v_max, v_max) };
                x[j] += v[j];
            }
        }
        self.mutate(rng);
        for (x, v) in self.positions.chunks_exact_mut(d).zip(self.velocities.chunks_exact_mut(d)) {
            for j in 0..d {
                let (lo, hi) = (self.lower[j], self.upper[j]);
                if x[j] > hi || x[j] < lo {
                    x[j] = x[j].clamp(lo, hi);
                    v[j] = -v[j];
                }
            }
        }
    }

    /// The reference's mutation of [`Mopso::move_swarm`] (before clamping).
    fn mutate(&mut self, rng: &mut SplitMix64) {
        let (n, d) = (self.n_particles(), self.dimension());
        let third = n as f64 / 3.0;
        let sizes = if third.fract() < 0.5 {
            [third.ceil(), third.round(), third.round()]
        } else {
            [third.round(), third.round(), third.floor()]
        }
        .map(|v| v as usize);
        let uniform = self.settings.mutation_rate.unwrap_or(1.0 / d as f64);
        let t = self.iteration.saturating_add(1);
        let decaying = match self.settings.iterations {
            0 => 0.0,
            total => {
                (1.0 - (f64::from(t) / f64::from(total)).min(1.0)).powi((5 * d).min(i32::MAX as usize) as i32)
            }
        };
        let mut start = sizes[0];
        for (size, rate) in [(sizes[1], uniform), (sizes[2], decaying)] {
            let size = size.min(n.saturating_sub(start));
            let count = ((rate * size as f64).round() as usize).min(size);
            // `count` distinct members of the part: a partial Fisher–Yates shuffle.
            let mut members: Vec<usize> = (start..start + size).collect();
            for k in 0..count {
                let pick = k + (rng.next_u64() % (size - k) as u64) as usize;
                members.swap(k, pick);
                let i = members[k];
                for j in 0..d {
                    self.positions[i * d + j] = rng.uniform(self.lower[j], self.upper[j]);
                }
            }
            start += size;
        }
    }

    /// Consistency of a (deserialized) state: valid problem, matching lengths, finite values.
    fn check_state(&self) -> Result<(), MopsoError> {
        check_problem(&self.settings, &self.lower, &self.upper, self.n_objectives)?;
        let (n, d, m) = (self.n_particles(), self.dimension(), self.n_objectives);
        let bad = MopsoError::InconsistentState;
        if self.positions.len() != n * d
            || self.velocities.len() != n * d
            || self.pbest_positions.len() != n * d
        {
            return Err(bad("swarm arrays do not have particles × dimension entries"));
        }
        let told = self.iteration > 0;
        if self.pbest_fitness.len() != if told { n * m } else { 0 } {
            return Err(bad("personal best fitness does not match the iteration"));
        }
        let r = self.repository.len(m);
        if self.repository.fitness.len() != r * m || self.repository.positions.len() != r * d {
            return Err(bad("repository arrays do not fit together"));
        }
        if r > n || (told && r == 0) {
            return Err(bad("repository size outside 1..=particles"));
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let arrays = [
            &self.positions,
            &self.velocities,
            &self.pbest_positions,
            &self.pbest_fitness,
            &self.repository.positions,
            &self.repository.fitness,
        ];
        if !arrays.iter().all(|a| finite(a)) {
            return Err(bad("non-finite value"));
        }
        Ok(())
    }
}

/// Validates the problem definition shared by [`Mopso::new`] and deserialization.
fn check_problem(
    settings: &MopsoSettings,
    lower: &[f64],
    upper: &[f64],
    n_objectives: usize,
) -> Result<(), MopsoError> {
    if lower.len() != upper.len() {
        return Err(MopsoError::BoundsLength { lower: lower.len(), upper: upper.len() });
    }
    if lower.is_empty() {
        return Err(MopsoError::NoDimensions);
    }
    for (index, (&lo, &hi)) in lower.iter().zip(upper).enumerate() {
        // `hi − lo` finite also rules out infinite and NaN bounds.
        if !(lo <= hi && (hi - lo).is_finite()) {
            return Err(MopsoError::InvalidBounds { index, lower: lo, upper: hi });
        }
    }
    if settings.particles == 0 {
        return Err(MopsoError::NoParticles);
    }
    if n_objectives == 0 {
        return Err(MopsoError::NoObjectives);
    }
    let s = settings;
    let coefficients = [
        ("inertia", s.inertia),
        ("c1", s.c1),
        ("c2", s.c2),
        ("max_velocity_fraction", s.max_velocity_fraction),
    ];
    for (name, value) in coefficients {
        if !(value >= 0.0 && value.is_finite()) {
            return Err(MopsoError::InvalidSetting { name, value });
        }
    }
    if let Some(rate) = s.mutation_rate
        && !(0.0..=1.0).contains(&rate)
    {
        return Err(MopsoError::InvalidSetting { name: "mutation_rate", value: rate });
    }
    if s.grid_divisions == 0 {
        return Err(MopsoError::InvalidSetting { name: "grid_divisions", value: 0.0 });
    }
    let too_large =
        s.particles.checked_mul(lower.len().max(n_objectives)).is_none_or(|k| k > isize::MAX as usize / 8);
    if too_large {
        return Err(MopsoError::InvalidSetting { name: "particles", value: s.particles as f64 });
    }
    Ok(())
}

#[cfg(test)]
mod tests;
