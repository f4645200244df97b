//! Multi-objective particle swarm optimization of `prfit synth` (docs/model.md §5.8): the MOPSO of
//! Coello Coello, Pulido and Lechuga (2004) with an external repository and an adaptive grid.
//!
//! The optimizer is driven ask/tell: [`Mopso::positions`] are the positions to evaluate next
//! (one batch), [`Mopso::tell`] takes their fitness and moves the swarm. The complete state is
//! plain data (serde) so a run can be checkpointed between iterations and resumed bit for bit;
//! every random number comes from one SplitMix64 stream seeded by the caller.
//!
//! Beyond the reference, each switchable (docs/model.md §5.8): [`Init::Feasible`] starts from the
//! least-penalty part of an oversampled scrambled Halton sample, and [`Dominance::Constrained`]
//! compares candidates by constrained domination on their [`Violation`] instead of the penalty
//! carried in their objectives. [`Guidance::Feasible`] keeps a swarm that has found valid
//! designs near them: an infeasible personal best is replaced by the particle's feasible leader,
//! and particles with a feasible personal best move in finer steps. [`Guidance::Restart`] adds
//! restarts: a swarm without feasible designs whose least penalty has stopped falling is re-drawn.

mod grid;
mod halton;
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
    /// How the initial swarm is drawn (`--init`).
    pub init: Init,
    /// Samples per particle of [`Init::Feasible`] (≥ 1): the first batch has
    /// `oversample · particles` positions.
    pub oversample: usize,
    /// How personal bests and the repository compare candidates (`--dominance`).
    pub dominance: Dominance,
    /// How feasible repository members steer the swarm (`--guidance`).
    pub guidance: Guidance,
    /// Velocity limit per coordinate, as a fraction of its range, of a particle whose personal
    /// best is feasible under [`Guidance::Feasible`] (the others keep `max_velocity_fraction`).
    pub feasible_velocity_fraction: f64,
    /// Iterations without progress of the repository's least penalty (a fall by at least
    /// [`RESTART_PROGRESS`] of it) after which [`Guidance::Restart`] re-draws a swarm that has
    /// no feasible design (≥ 1).
    pub restart_after: u32,
}

/// The relative fall of the least penalty that counts as progress for [`Guidance::Restart`]:
/// 1 % (within the band `ref_installation_space`, 2e9 + 1e9·sat(d_out), about 2 cm of the
/// distance outside the installation space; docs/model.md §5.2, §5.8).
pub const RESTART_PROGRESS: f64 = 0.01;

/// The initial swarm (`--init`, docs/model.md §5.8).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Init {
    /// The reference: positions uniform in the bounds.
    #[default]
    Uniform,
    /// A scrambled Halton sample of `oversample · particles` positions, all evaluated as the first
    /// batch (all of them enter the repository); the `particles` of least penalty (smallest
    /// [`Violation`] key of the swarm's [`Dominance`]) become the swarm, in sample order.
    Feasible,
}

/// How two evaluated positions are compared (`--dominance`, docs/model.md §5.8).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Dominance {
    /// The reference: Pareto dominance of the fitness vectors, in which an invalid particle
    /// carries its penalty in every objective.
    #[default]
    Penalty,
    /// Constrained domination (Deb 2000, as NSGA-II's): a feasible position dominates an
    /// infeasible one; of two infeasible ones the smaller total violation dominates, at equal
    /// violation the smaller penalty; of two feasible ones Pareto dominance of the fitness.
    Constrained,
}

/// How far an evaluated position is from feasibility, the key of [`Dominance::Constrained`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Violation {
    /// Total constraint violation (≥ 0, 0 = feasible; finite).
    pub total: f64,
    /// The scalar penalty (`fval`, docs/model.md §5.2; finite): the tie-break among infeasible
    /// positions and the key of [`Init::Feasible`].
    pub penalty: f64,
}

impl Violation {
    /// A feasible position of penalty 0 (unconstrained problems).
    pub const FEASIBLE: Violation = Violation { total: 0.0, penalty: 0.0 };

    /// Whether the position is feasible.
    pub fn is_feasible(&self) -> bool {
        self.total <= 0.0
    }
}

/// `FromStr`/`Display` with the lowercase names of a flag's values.
macro_rules! flag_values {
    ($type:ty { $($variant:ident => $name:literal),+ }) => {
        impl std::str::FromStr for $type {
            type Err = String;

            fn from_str(s: &str) -> Result<Self, String> {
                match s {
                    $($name => Ok(<$type>::$variant),)+
                    _ => Err(format!("`{s}` is not one of {}", [$($name),+].join(", "))),
                }
            }
        }

        impl std::fmt::Display for $type {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(match self { $(<$type>::$variant => $name,)+ })
            }
        }
    };
}

/// How feasible positions steer the swarm (`--guidance`, docs/model.md §5.8).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Guidance {
    /// The reference: personal bests change only by the [`Dominance`] rule, every particle moves
    /// with the same velocity limit.
    #[default]
    Reference,
    /// Once the repository holds feasible members: a particle whose personal best is infeasible
    /// takes its leader as personal best when the leader is feasible, and a particle whose
    /// personal best is feasible moves with the velocity limit
    /// [`MopsoSettings::feasible_velocity_fraction`] (a valid region is thin: the reference's
    /// 5 % of every range per step leaves it again most of the time).
    Feasible,
    /// [`Guidance::Feasible`] with restarts (docs/model.md §5.8): while the repository holds no
    /// feasible member, a swarm whose least repository penalty has not fallen by
    /// [`RESTART_PROGRESS`] of it for [`MopsoSettings::restart_after`] iterations is stagnant at
    /// its band; it is re-drawn
    /// uniformly in the bounds with zero velocities, and its next evaluation starts afresh
    /// (personal bests and repository of the new positions only). A swarm with a feasible
    /// design is never restarted.
    Restart,
}

impl Guidance {
    /// Whether feasible repository members steer the swarm ([`Guidance::Feasible`] and
    /// [`Guidance::Restart`]).
    fn keeps_feasible(self) -> bool {
        matches!(self, Guidance::Feasible | Guidance::Restart)
    }
}

flag_values!(Init { Uniform => "uniform", Feasible => "feasible" });
flag_values!(Guidance { Reference => "reference", Feasible => "feasible", Restart => "restart" });
flag_values!(Dominance { Penalty => "penalty", Constrained => "constrained" });

impl Dominance {
    /// Whether `(fa, va)` dominates `(fb, vb)` (fitness minimized).
    pub fn dominates(self, (fa, va): (&[f64], &Violation), (fb, vb): (&[f64], &Violation)) -> bool {
        match self {
            Dominance::Penalty => dominates(fa, fb),
            Dominance::Constrained => match (va.is_feasible(), vb.is_feasible()) {
                (true, true) => dominates(fa, fb),
                (true, false) => true,
                (false, true) => false,
                (false, false) => va.total < vb.total || (va.total == vb.total && va.penalty < vb.penalty),
            },
        }
    }

    /// The order of [`Init::Feasible`]: by penalty ([`Dominance::Penalty`]) or by total violation,
    /// then penalty ([`Dominance::Constrained`]); `Less` = better.
    fn init_order(self, a: &Violation, b: &Violation) -> std::cmp::Ordering {
        match self {
            Dominance::Penalty => a.penalty.total_cmp(&b.penalty),
            Dominance::Constrained => a.total.total_cmp(&b.total).then(a.penalty.total_cmp(&b.penalty)),
        }
    }
}

impl Default for MopsoSettings {
    /// 50 particles, `w = 0.4`, `c1 = c2 = 2`, 20 grid divisions, velocity ≤ 5 % of the range,
    /// mutation rate `1/d`, uniform initial swarm, penalty dominance, the reference's guidance
    /// (1 % velocity limit for [`Guidance::Feasible`], restarts after 10 stagnant iterations for
    /// [`Guidance::Restart`]) (docs/model.md §5.8).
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
            init: Init::Uniform,
            oversample: 4,
            dominance: Dominance::Penalty,
            guidance: Guidance::Reference,
            feasible_velocity_fraction: 0.01,
            restart_after: 10,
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
    #[error("fitness has {actual} values, expected {expected} (positions × objectives)")]
    FitnessLength {
        /// Positions of the batch × objectives.
        expected: usize,
        /// Length received.
        actual: usize,
    },
    /// [`Mopso::tell_constrained`] got a violation slice of the wrong length.
    #[error("{actual} violations for {expected} positions")]
    ViolationLength {
        /// Positions of the batch.
        expected: usize,
        /// Length received.
        actual: usize,
    },
    /// [`Mopso::tell_constrained`] got a negative or non-finite violation or penalty.
    #[error("violation of position {particle} is not finite and non-negative ({value})")]
    InvalidViolation {
        /// Position index in the batch.
        particle: usize,
        /// The offending total or penalty.
        value: f64,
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
    /// `n × d` positions to evaluate next (`oversample · n × d` for the first batch of
    /// [`Init::Feasible`]).
    positions: Vec<f64>,
    /// `n × d` velocities that produced `positions`.
    velocities: Vec<f64>,
    /// `n × d` personal best positions (meaningful once `iteration > 0`).
    pbest_positions: Vec<f64>,
    /// `n × m` personal best fitness; empty before the first [`Mopso::tell`].
    pbest_fitness: Vec<f64>,
    /// `n` personal best violations; empty before the first [`Mopso::tell`].
    pbest_violation: Vec<Violation>,
    repository: Repository,
    /// The least repository penalty of [`Guidance::Restart`] at its last progress since the
    /// last (re)start (`f64::MAX` = none yet).
    best_penalty: f64,
    /// Iterations since `best_penalty` last fell.
    stall: u32,
    /// Restarts so far ([`Guidance::Restart`]).
    restarts: u32,
    /// The positions are a restart's: the next [`Mopso::tell_constrained`] sets the personal
    /// bests and the repository from them alone.
    fresh_start: bool,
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
    /// A swarm with zero velocities whose first batch is uniform in `[lower, upper]`
    /// ([`Init::Uniform`]) or a scrambled Halton sample of `oversample · n` positions
    /// ([`Init::Feasible`]); the random stream is `SplitMix64::new(seed)` (docs/model.md §5.8).
    /// `lower_j = upper_j` fixes parameter j.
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
        let positions: Vec<f64> = match settings.init {
            Init::Uniform => (0..n * d).map(|k| rng.uniform(lower[k % d], upper[k % d])).collect(),
            Init::Feasible => halton::scrambled_halton(settings.oversample * n, lower, upper, &mut rng),
        };
        Ok(Self {
            settings,
            lower: lower.to_vec(),
            upper: upper.to_vec(),
            n_objectives,
            iteration: 0,
            rng_state: rng.state(),
            velocities: vec![0.0; n * d],
            pbest_positions: positions[..n * d].to_vec(),
            positions,
            pbest_fitness: Vec::new(),
            pbest_violation: Vec::new(),
            repository: Repository::default(),
            best_penalty: f64::MAX,
            stall: 0,
            restarts: 0,
            fresh_start: false,
        })
    }

    /// The positions to evaluate next, row-major with d columns: n rows, or
    /// `oversample · n` for the first batch of [`Init::Feasible`].
    pub fn positions(&self) -> &[f64] {
        &self.positions
    }

    /// Number of rows of [`Mopso::positions`].
    pub fn batch_len(&self) -> usize {
        self.positions.len() / self.dimension()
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

    /// Number of restarts of [`Guidance::Restart`] so far.
    pub fn restarts(&self) -> u32 {
        self.restarts
    }

    /// Number of repository members.
    pub fn repository_len(&self) -> usize {
        self.repository.len(self.n_objectives)
    }

    /// [`Mopso::tell_constrained`] of an unconstrained problem: every position feasible with
    /// penalty 0.
    pub fn tell(&mut self, fitness: &[f64]) -> Result<(), MopsoError> {
        self.tell_constrained(fitness, &vec![Violation::FEASIBLE; self.batch_len()])
    }

    /// Takes the fitness (row-major, [`Mopso::batch_len`] rows × m, minimized, finite) and the
    /// violations (one per row) of [`Mopso::positions`], updates the personal bests and the
    /// repository, then moves the swarm to new positions (docs/model.md §5.8). The first batch
    /// of [`Init::Feasible`] enters the repository whole; its best n rows become the swarm. A
    /// stagnant swarm of [`Guidance::Restart`] is re-drawn instead of moved. On error the state
    /// is unchanged.
    pub fn tell_constrained(&mut self, fitness: &[f64], violation: &[Violation]) -> Result<(), MopsoError> {
        let (rows, d, m) = (self.batch_len(), self.dimension(), self.n_objectives);
        if fitness.len() != rows * m {
            return Err(MopsoError::FitnessLength { expected: rows * m, actual: fitness.len() });
        }
        if let Some(k) = fitness.iter().position(|f| !f.is_finite()) {
            return Err(MopsoError::NonFiniteFitness {
                particle: k / m,
                objective: k % m,
                value: fitness[k],
            });
        }
        if violation.len() != rows {
            return Err(MopsoError::ViolationLength { expected: rows, actual: violation.len() });
        }
        let bad = |v: f64| !(v >= 0.0 && v.is_finite());
        if let Some((particle, v)) =
            violation.iter().enumerate().find(|(_, v)| bad(v.total) || bad(v.penalty))
        {
            let value = if bad(v.total) { v.total } else { v.penalty };
            return Err(MopsoError::InvalidViolation { particle, value });
        }
        let mut rng = SplitMix64::new(self.rng_state);
        if self.fresh_start {
            self.pbest_fitness.clear();
            self.pbest_violation.clear();
            self.repository = Repository::default();
            self.fresh_start = false;
        }
        self.update_personal_bests(fitness, violation, &mut rng);
        self.repository.update(&self.positions, fitness, violation, (d, m), &self.settings, &mut rng);
        if self.positions.len() != self.pbest_positions.len() {
            // The oversampled first batch: the swarm is its kept rows.
            self.positions.clone_from(&self.pbest_positions);
        }
        if self.stagnant() {
            self.restart(&mut rng);
        } else {
            self.move_swarm(&mut rng);
        }
        self.rng_state = rng.state();
        self.iteration = self.iteration.saturating_add(1);
        Ok(())
    }

    /// Personal bests: the first evaluation initializes them (with [`Init::Feasible`] the n
    /// least-penalty rows of the first batch, in sample order); later a new
    /// position replaces its personal best if it dominates it, or with probability 1/2 if
    /// neither dominates (the swarm's [`Dominance`]).
    fn update_personal_bests(&mut self, fitness: &[f64], violation: &[Violation], rng: &mut SplitMix64) {
        let (n, d, m) = (self.n_particles(), self.dimension(), self.n_objectives);
        if self.pbest_fitness.is_empty() {
            let mut kept: Vec<usize> = (0..violation.len()).collect();
            if kept.len() > n {
                let order = self.settings.dominance;
                // Stable: equal keys keep the sample order.
                kept.sort_by(|&a, &b| order.init_order(&violation[a], &violation[b]));
                kept.truncate(n);
                kept.sort_unstable();
            }
            self.pbest_positions =
                kept.iter().flat_map(|&i| self.positions[i * d..(i + 1) * d].to_vec()).collect();
            self.pbest_fitness = kept.iter().flat_map(|&i| fitness[i * m..(i + 1) * m].to_vec()).collect();
            self.pbest_violation = kept.iter().map(|&i| violation[i]).collect();
            return;
        }
        let rule = self.settings.dominance;
        for (i, (new, v)) in fitness.chunks_exact(m).zip(violation).enumerate() {
            let best = (&self.pbest_fitness[i * m..(i + 1) * m], &self.pbest_violation[i]);
            let replace =
                rule.dominates((new, v), best) || (!rule.dominates(best, (new, v)) && rng.next_f64() < 0.5);
            if replace {
                self.pbest_fitness[i * m..(i + 1) * m].copy_from_slice(new);
                self.pbest_violation[i] = *v;
                self.pbest_positions[i * d..(i + 1) * d].copy_from_slice(&self.positions[i * d..(i + 1) * d]);
            }
        }
    }

    /// Whether a [`Guidance::Restart`] swarm without feasible repository members is stagnant:
    /// its least repository penalty has not fallen below `(1 − RESTART_PROGRESS)` times the
    /// reference value (the least penalty at the last progress) for
    /// [`MopsoSettings::restart_after`] iterations (updates the count; false for the other
    /// guidances).
    fn stagnant(&mut self) -> bool {
        let r = &self.repository;
        if self.settings.guidance != Guidance::Restart || r.violation.iter().any(Violation::is_feasible) {
            return false;
        }
        let best = r.violation.iter().map(|v| v.penalty).fold(f64::MAX, f64::min);
        if best < self.best_penalty * (1.0 - RESTART_PROGRESS) {
            self.best_penalty = best;
            self.stall = 0;
        } else {
            self.stall = self.stall.saturating_add(1);
        }
        self.stall >= self.settings.restart_after
    }

    /// A restart of [`Guidance::Restart`]: every particle re-drawn uniformly in the bounds with
    /// zero velocity; the next evaluation sets personal bests and repository afresh.
    fn restart(&mut self, rng: &mut SplitMix64) {
        let d = self.dimension();
        for (k, x) in self.positions.iter_mut().enumerate() {
            *x = rng.uniform(self.lower[k % d], self.upper[k % d]);
        }
        self.velocities.fill(0.0);
        self.best_penalty = f64::MAX;
        self.stall = 0;
        self.restarts = self.restarts.saturating_add(1);
        self.fresh_start = true;
    }

    /// One move of every particle: leader from the grid, [`Guidance`], velocity update limited to
    /// the velocity bound, step, mutation, clamping to the box with the velocity reversed on a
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
        let guided = s.guidance.keeps_feasible();
        for (i, (x, v)) in rows.enumerate() {
            let pick = grid.select_leader(rng);
            if let Some(h) = pick
                && guided
                && !self.pbest_violation[i].is_feasible()
                && self.repository.violation[h].is_feasible()
            {
                let r = &self.repository;
                self.pbest_positions[i * d..(i + 1) * d].copy_from_slice(&r.positions[h * d..(h + 1) * d]);
                self.pbest_fitness[i * m..(i + 1) * m].copy_from_slice(&r.fitness[h * m..(h + 1) * m]);
                self.pbest_violation[i] = r.violation[h];
            }
            let pbest = &self.pbest_positions[i * d..(i + 1) * d];
            // The repository is never empty after an update; the personal best stands in.
            let leader = pick.map_or(pbest, |h| &self.repository.positions[h * d..(h + 1) * d]);
            let fraction = if guided && self.pbest_violation[i].is_feasible() {
                s.feasible_velocity_fraction
            } else {
                s.max_velocity_fraction
            };
            for j in 0..d {
                let (lo, hi) = (self.lower[j], self.upper[j]);
                let v_max = fraction * (hi - lo);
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
        let told = self.iteration > 0;
        let first_batch = match self.settings.init {
            Init::Feasible if !told => self.settings.oversample * n,
            _ => n,
        };
        if self.positions.len() != first_batch * d
            || self.velocities.len() != n * d
            || self.pbest_positions.len() != n * d
        {
            return Err(bad("swarm arrays do not have particles × dimension entries"));
        }
        let pbests = if told { n } else { 0 };
        if self.pbest_fitness.len() != pbests * m || self.pbest_violation.len() != pbests {
            return Err(bad("personal bests do not match the iteration"));
        }
        let r = self.repository.len(m);
        if self.repository.fitness.len() != r * m
            || self.repository.positions.len() != r * d
            || self.repository.violation.len() != r
        {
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
        let violations = self.pbest_violation.iter().chain(&self.repository.violation);
        let proper = |v: f64| v >= 0.0 && v.is_finite();
        if !arrays.iter().all(|a| finite(a))
            || !self.best_penalty.is_finite()
            || !violations.into_iter().all(|v| proper(v.total) && proper(v.penalty))
        {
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
        ("feasible_velocity_fraction", s.feasible_velocity_fraction),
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
    if s.oversample == 0 {
        return Err(MopsoError::InvalidSetting { name: "oversample", value: 0.0 });
    }
    if s.restart_after == 0 {
        return Err(MopsoError::InvalidSetting { name: "restart_after", value: 0.0 });
    }
    let too_large = s
        .particles
        .checked_mul(s.oversample)
        .and_then(|rows| rows.checked_mul(lower.len().max(n_objectives)))
        .is_none_or(|k| k > isize::MAX as usize / 8);
    if too_large {
        return Err(MopsoError::InvalidSetting { name: "particles", value: s.particles as f64 });
    }
    Ok(())
}

#[cfg(test)]
mod tests;
