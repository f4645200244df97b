"""SciPy ``differential_evolution(vectorized=True)`` on the fval of a prfit model.

The whole population of a generation is one call of the objective, i.e. one server batch. Example:
``python examples/scipy_de.py --structure 6-RUS:G6P4 --budget 2000``.
"""

from __future__ import annotations

import _common  # first: this file is named after the library it imports
import prfit
from prfit.adapters import scipy_bounds, scipy_objective
from scipy.optimize import differential_evolution

#: The problem: fval (the penalty of invalid particles included), no separate constraints.
PROBLEM = {"objective": "fval", "constraints": "none"}
#: Population size as a multiple of the dimension (SciPy's ``popsize``).
POPSIZE = 2


def optimize(problem: prfit.Problem, budget: int, seed: int) -> None:
    """The initial population and as many generations as the budget holds (no polishing: that
    would evaluate one particle at a time)."""
    population = POPSIZE * problem.dim
    differential_evolution(
        scipy_objective(problem),
        scipy_bounds(problem),
        popsize=POPSIZE,
        maxiter=max(0, budget // population - 1),
        tol=0.0,
        polish=False,
        vectorized=True,
        updating="deferred",
        rng=seed,
    )


if __name__ == "__main__":
    raise SystemExit(_common.main(optimize, PROBLEM, __doc__))
