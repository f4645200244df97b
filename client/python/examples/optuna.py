"""Multi-objective Optuna (NSGA-II sampler) with batched ask/tell and constraints.

Each round asks a whole population of trials, evaluates them as one server batch and tells the
normalized objectives; the raw constraints are set on every trial (``Trial.set_constraint``, which
Optuna 5 reads in place of a sampler's ``constraints_func``). Example:
``python examples/optuna.py --structure 6-RUS:G6P4 --budget 2000``.
"""

from __future__ import annotations

import _common  # first: this file is named after the library it imports
import optuna
import prfit
from prfit.adapters import create_optuna_study, optuna_batch

#: The problem: every normalized objective, every constraint.
PROBLEM = {"objective": "objectives", "constraints": "all"}
#: Trials per round (= the sampler's population = particles per batch).
POPULATION = 24


def optimize(problem: prfit.Problem, budget: int, seed: int) -> None:
    """``budget // POPULATION`` rounds of ``POPULATION`` trials."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = create_optuna_study(problem, sampler=optuna.samplers.NSGAIISampler(population_size=POPULATION, seed=seed))
    for _ in range(max(1, budget // POPULATION)):
        optuna_batch(study, problem, POPULATION)


if __name__ == "__main__":
    raise SystemExit(_common.main(optimize, PROBLEM, __doc__))
