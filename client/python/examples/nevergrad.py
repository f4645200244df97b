"""nevergrad (``TwoPointsDE``) on the fval of a prfit model, ask/tell with ``num_workers`` = batch.

Each step asks ``num_workers`` candidates and evaluates them as one server batch. Example:
``python examples/nevergrad.py --structure 6-RUS:G6P4 --budget 2000``.
"""

from __future__ import annotations

import _common  # first: this file is named after the library it imports
import prfit
from prfit.adapters import nevergrad_optimizer, nevergrad_step

#: The problem: fval (the penalty of invalid particles included), no separate constraints.
PROBLEM = {"objective": "fval", "constraints": "none"}
#: Candidates in flight (= particles per batch).
WORKERS = 24


def optimize(problem: prfit.Problem, budget: int, seed: int) -> None:
    """Steps of ``WORKERS`` candidates until the budget is spent (the last step may be smaller)."""
    optimizer = nevergrad_optimizer(problem, budget=budget, num_workers=WORKERS, seed=seed)
    while problem.n_evaluations < budget:
        nevergrad_step(optimizer, problem, min(WORKERS, budget - problem.n_evaluations))


if __name__ == "__main__":
    raise SystemExit(_common.main(optimize, PROBLEM, __doc__))
