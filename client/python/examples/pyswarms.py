"""Global-best particle swarm (pyswarms ``GlobalBestPSO``) on the fval of a prfit model.

Each iteration evaluates the swarm as one server batch (pyswarms logs to ./report.log). Example:
``python examples/pyswarms.py --structure 6-RUS:G6P4 --budget 2000``.
"""

from __future__ import annotations

import _common  # first: this file is named after the library it imports
import numpy as np
import prfit
from prfit.adapters import pyswarms_global_best

#: The problem: fval (the penalty of invalid particles included), no separate constraints.
PROBLEM = {"objective": "fval", "constraints": "none"}
#: Particles of the swarm (= particles per batch).
PARTICLES = 24


def optimize(problem: prfit.Problem, budget: int, seed: int) -> None:
    """``budget // PARTICLES`` iterations (pyswarms draws from numpy's global random state)."""
    np.random.seed(seed)
    pso = pyswarms_global_best(problem, PARTICLES)
    pso.optimize(problem.loss, iters=max(1, budget // PARTICLES), verbose=False)


if __name__ == "__main__":
    raise SystemExit(_common.main(optimize, PROBLEM, __doc__))
