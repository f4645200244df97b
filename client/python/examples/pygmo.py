"""Generational particle swarm (pygmo ``pso_gen``) on the fval of a prfit model.

The user-defined problem has ``batch_fitness``; the algorithm and the initial population evaluate
through a batch evaluator (``member_bfe``), one server batch per generation. Example:
``python examples/pygmo.py --structure 6-RUS:G6P4 --budget 2000``.
"""

from __future__ import annotations

import _common  # first: this file is named after the library it imports
import prfit
import pygmo as pg
from prfit.adapters import pygmo_bfe, pygmo_problem

#: The problem: fval (the penalty of invalid particles included), no separate constraints.
PROBLEM = {"objective": "fval", "constraints": "none"}
#: Particles of the swarm (= particles per batch).
POPULATION = 24


def optimize(problem: prfit.Problem, budget: int, seed: int) -> None:
    """An initial population and ``budget // POPULATION - 1`` generations."""
    bfe = pygmo_bfe()
    prob = pygmo_problem(problem)
    pop = pg.population(prob, size=POPULATION, b=bfe, seed=seed)
    algo = pg.pso_gen(gen=max(0, budget // POPULATION - 1), seed=seed)
    algo.set_bfe(bfe)
    pg.algorithm(algo).evolve(pop)


if __name__ == "__main__":
    raise SystemExit(_common.main(optimize, PROBLEM, __doc__))
