"""CMA-ES (``cma``, ask/tell) on the fval of a prfit model.

Each generation (``ask``) is one server batch. Example:
``python examples/cma.py --structure 6-RUS:G6P4 --budget 2000``.
"""

from __future__ import annotations

import _common  # first: this file is named after the library it imports
import prfit
from prfit.adapters import cma_step, cma_strategy

#: The problem: fval (the penalty of invalid particles included), no separate constraints.
PROBLEM = {"objective": "fval", "constraints": "none"}
#: Offspring per generation (= particles per batch).
POPULATION = 24


def optimize(problem: prfit.Problem, budget: int, seed: int) -> None:
    """Generations until the budget would be exceeded or the strategy stops."""
    es = cma_strategy(problem, popsize=POPULATION, seed=seed)
    while problem.n_evaluations + POPULATION <= budget and not es.stop():
        cma_step(es, problem)


if __name__ == "__main__":
    raise SystemExit(_common.main(optimize, PROBLEM, __doc__))
