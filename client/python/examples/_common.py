"""Command line shared by the optimizer examples (docs/interfaces.md §6).

Every example imports this module first: the examples are named after the libraries they import
(``pymoo.py`` imports ``pymoo``), so importing it moves the examples' folder behind the installed
packages on ``sys.path``. Every example defines ``PROBLEM`` (the :class:`prfit.Problem` options it optimizes) and
``optimize(problem, budget, seed)``, and ends with ``main(optimize, PROBLEM, __doc__)``, which
parses ``--service NAME --structure NAME --budget N [--seed S]``, connects to the server, runs the
optimizer and prints, last, ``best fval <x> after <n> evaluations in <b> batches``. Values are
printed with ``repr`` (they read back bit for bit).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Mapping
from typing import Any, Callable

import prfit

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _HERE] + [_HERE]

Optimize = Callable[[prfit.Problem, int, int], None]

#: Smallest ``--budget``: two generations of the examples' populations (24 particles). The
#: examples spend the budget in whole generations, rounded down.
MIN_BUDGET = 48


def parse_args(description: str | None, argv: list[str] | None = None) -> argparse.Namespace:
    """The example flags; exit status 2 (argparse) on bad input."""
    parser = argparse.ArgumentParser(description=(description or "").strip().splitlines()[0])
    parser.add_argument("--service", default=None, help="server service prefix (default: $PRFIT_SERVICE or prfit)")
    parser.add_argument("--structure", default="6-RUS:G6P4", help="structure to optimize (default: 6-RUS:G6P4)")
    parser.add_argument("--task", default="hrc", help="task: hrc or a task file (TOML; default: hrc)")
    parser.add_argument(
        "--budget", type=int, default=1000, help=f"evaluations at most, >= {MIN_BUDGET} (default: 1000)"
    )
    parser.add_argument("--seed", type=int, default=1, help="random seed, > 0 (default: 1)")
    args = parser.parse_args(argv)
    if args.budget < MIN_BUDGET:
        parser.error(f"--budget must be at least {MIN_BUDGET}")
    if args.seed < 1:
        parser.error("--seed must be at least 1")
    if args.task != "hrc":
        try:
            with open(args.task, encoding="utf-8") as f:
                args.task = f.read()
        except OSError as e:
            parser.error(f"--task: {e}")
    return args


def report(problem: prfit.Problem) -> None:
    """Prints the first batch's best, the best particle and, last, the summary line."""
    if problem.n_batches:
        print(f"first batch best fval {problem.batch_best_fval[0]!r}")
    if problem.best_x is not None:
        print("best x " + ",".join(repr(float(v)) for v in problem.best_x))
    print(f"best fval {problem.best_fval!r} after {problem.n_evaluations} evaluations in {problem.n_batches} batches")


def main(optimize: Optimize, options: Mapping[str, Any], description: str | None) -> int:
    """Runs ``optimize`` on the problem of the command line; returns the exit status: 0, 2 for
    bad input (e.g. an unknown structure), 1 when the server cannot be used."""
    args = parse_args(description)
    try:
        with prfit.Client(args.service) as client:
            problem = prfit.Problem(client, args.structure, task=args.task, **options)
            optimize(problem, args.budget, args.seed)
    except (prfit.ModelError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except prfit.PrfitError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    report(problem)
    return 0
