"""NSGA-II (pymoo) on the normalized objectives and raw constraints of a prfit model.

One server batch per generation (``elementwise=False``). Example:
``python examples/pymoo.py --structure 6-RUS:G6P4 --budget 2000``.
"""

from __future__ import annotations

import _common  # first: this file is named after the library it imports
import prfit
from prfit.adapters import PymooProblem
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.optimize import minimize

#: The problem: every normalized objective, every constraint (constrained domination).
PROBLEM = {"objective": "objectives", "constraints": "all"}
#: Individuals per generation (= particles per batch).
POPULATION = 24


def optimize(problem: prfit.Problem, budget: int, seed: int) -> None:
    """``budget // POPULATION`` generations of NSGA-II (the first one is the initial population)."""
    generations = max(1, budget // POPULATION)
    minimize(PymooProblem(problem), NSGA2(pop_size=POPULATION), ("n_gen", generations), seed=seed, verbose=False)


if __name__ == "__main__":
    raise SystemExit(_common.main(optimize, PROBLEM, __doc__))
