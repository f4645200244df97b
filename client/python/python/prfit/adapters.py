"""Optimizer adapters for prfit models (docs/interfaces.md §6, docs/model.md §9.5).

Every adapter is built on a :class:`prfit.Problem` (bounds, names, what to minimize, which
constraints, evaluation counters): pass one, or an evaluator (e.g. :class:`prfit.Client`) and a
model plus the problem's keyword arguments (``task``, ``objective``, ``constraints``,
``unreached``), e.g. ``PymooProblem(client, "6-RUS:G6P4", objective="fval")``. Each adapter hands
the optimizer whole populations, so that every population is **one batch** of the evaluator.

None of the optimizer libraries is a dependency of :mod:`prfit`; each adapter imports its library
only when it needs it and raises an :class:`ImportError` naming the package to install.

========== ======================================================== ==============================
library    adapter                                                  batch
========== ======================================================== ==============================
pymoo      :class:`PymooProblem` (``elementwise=False``)            one per population
pygmo      :class:`PygmoUDP` (``batch_fitness``), :func:`pygmo_bfe` one per population
Optuna     :func:`optuna_batch` (ask/tell), :func:`optuna_objective` ``n`` trials / one trial
nevergrad  :func:`nevergrad_optimizer`, :func:`nevergrad_step`      ``num_workers`` candidates
SciPy      :func:`scipy_objective` (``vectorized=True``)            one per generation
cma        :func:`cma_strategy`, :func:`cma_step`                   one per ``ask``
pyswarms   :func:`pyswarms_global_best`                             one per iteration
========== ======================================================== ==============================

The optimizers of one value (SciPy, cma, pyswarms) minimize :meth:`prfit.Problem.loss` and take
no constraints: build their problem with ``constraints="none"`` (``fval`` already carries the
penalty of the first violated constraint, docs/model.md §5.2).
"""

from __future__ import annotations

import importlib
from typing import Any, Callable

import numpy as np

from ._client import Model, Result
from .problem import UNREACHED, Evaluator, Problem, constraint_indices, constraint_matrix

__all__ = [
    "UNREACHED",
    "PygmoUDP",
    "as_problem",
    "cma_step",
    "cma_strategy",
    "constraint_indices",
    "constraint_matrix",
    "create_optuna_study",
    "nevergrad_optimizer",
    "nevergrad_step",
    "optuna_batch",
    "optuna_constraints",
    "optuna_directions",
    "optuna_objective",
    "pygmo_bfe",
    "pygmo_problem",
    "pymoo_problem",
    "pyswarms_global_best",
    "scipy_bounds",
    "scipy_objective",
]

#: Keyword arguments of :class:`prfit.Problem` the adapters accept next to an evaluator and a model.
_PROBLEM_OPTIONS = ("task", "objective", "constraints", "unreached")


def _require(module: str, feature: str) -> Any:
    """Imports ``module`` or raises an ImportError saying what to install."""
    try:
        return importlib.import_module(module)
    except ImportError as e:
        package = module.split(".")[0]
        raise ImportError(f"{feature} needs the optional package {package!r}: pip install {package}") from e


def as_problem(source: Problem | Evaluator, model: str | Model | None = None, **options: Any) -> Problem:
    """``source`` if it is a :class:`prfit.Problem` (then without ``model`` and options), else
    ``Problem(source, model, **options)``."""
    if isinstance(source, Problem):
        if model is not None or options:
            raise TypeError("pass either a prfit.Problem or an evaluator and a model with the problem's options")
        return source
    if model is None:
        raise TypeError("an evaluator needs a model (a structure name or a prfit.Model)")
    unknown = sorted(set(options) - set(_PROBLEM_OPTIONS))
    if unknown:
        raise TypeError(f"unknown problem options {unknown}; the options are {list(_PROBLEM_OPTIONS)}")
    return Problem(source, model, **options)


def _split(kwargs: dict[str, Any]) -> dict[str, Any]:
    """Removes the problem options from ``kwargs`` and returns them."""
    return {k: kwargs.pop(k) for k in _PROBLEM_OPTIONS if k in kwargs}


def _single_objective(problem: Problem, optimizer: str, constraints: bool = False) -> Problem:
    """``problem`` if ``optimizer`` can handle it (one objective; constraints only if supported)."""
    if problem.n_obj != 1:
        raise ValueError(
            f"{optimizer} minimizes one value; the problem has objectives {list(problem.objective_names)} "
            "(build it with objective='fval' or one objective name)"
        )
    if problem.n_constr and not constraints:
        raise ValueError(
            f"{optimizer} takes no constraints here; the problem has {list(problem.constraint_names)} "
            "(build it with constraints='none': fval already carries the penalty, docs/model.md §5.2)"
        )
    return problem


# --------------------------------------------------------------------------------------------
# pymoo
# --------------------------------------------------------------------------------------------

_PYMOO_CLASS: type | None = None


def _pymoo_class() -> type:
    global _PYMOO_CLASS
    if _PYMOO_CLASS is not None:
        return _PYMOO_CLASS
    problem_mod = _require("pymoo.core.problem", "prfit.adapters.PymooProblem")

    class PymooProblem(problem_mod.Problem):
        """Vectorized pymoo problem (``elementwise=False``): one batch per population.

        ``PymooProblem(problem)`` or ``PymooProblem(evaluator, model, **options)`` with the options
        of :class:`prfit.Problem` (here ``objective="objectives"`` by default); the other keyword
        arguments go to pymoo's ``Problem``. ``out["F"]`` and ``out["G"]`` are the problem's ``F``
        and ``G``; ``out["fval"]``/``out["stage"]`` end up on the population
        (``pop.get("fval")``); the last :class:`prfit.Result` is kept in ``last_result``.
        """

        def __init__(self, source: Problem | Evaluator, model: str | Model | None = None, **kwargs: Any):
            options = _split(kwargs)
            if not isinstance(source, Problem):
                options.setdefault("objective", "objectives")
            self.prfit_problem = as_problem(source, model, **options)
            self.last_result: Result | None = None
            p = self.prfit_problem
            super().__init__(
                n_var=p.dim,
                n_obj=p.n_obj,
                n_ieq_constr=p.n_constr,
                xl=p.lower,
                xu=p.upper,
                elementwise=False,
                **kwargs,
            )

        @property
        def prfit_model(self) -> Model:
            """The prfit model."""
            return self.prfit_problem.model

        def _evaluate(self, x: np.ndarray, out: dict, *args: Any, **kwargs: Any) -> None:
            f, g, r = self.prfit_problem.evaluate(x)
            self.last_result = r
            out["F"] = f
            if g.shape[1]:
                out["G"] = g
            out["fval"] = r.fval.copy()
            out["stage"] = r.stage.astype(np.float64)

    _PYMOO_CLASS = PymooProblem
    return PymooProblem


def pymoo_problem(source: Problem | Evaluator, model: str | Model | None = None, **kwargs: Any) -> Any:
    """A :class:`PymooProblem` (see there for the arguments)."""
    return _pymoo_class()(source, model, **kwargs)


def __getattr__(name: str) -> Any:
    # `PymooProblem` subclasses pymoo's Problem: it is created on first access (PEP 562).
    if name == "PymooProblem":
        return _pymoo_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# --------------------------------------------------------------------------------------------
# pygmo
# --------------------------------------------------------------------------------------------


class PygmoUDP:
    """pygmo user-defined problem (pygmo itself is needed only by :func:`pygmo_problem`).

    ``PygmoUDP(problem)`` or ``PygmoUDP(evaluator, model, **options)`` (options of
    :class:`prfit.Problem`, here ``objective="objectives"`` by default). Fitness vector = ``F``
    followed by ``G`` (``≤ 0`` feasible). ``batch_fitness`` evaluates the decision vectors pygmo
    hands over as one batch: algorithms with ``set_bfe`` use it through :func:`pygmo_bfe`.
    pygmo's multi-objective algorithms take no constraints: use ``constraints="none"`` there.
    Picklable (a client reconnects by service name), so it works on multiprocessing islands.
    """

    def __init__(self, source: Problem | Evaluator, model: str | Model | None = None, **options: Any):
        if not isinstance(source, Problem):
            options.setdefault("objective", "objectives")
        self.prfit_problem = as_problem(source, model, **options)

    @property
    def prfit_model(self) -> Model:
        """The prfit model."""
        return self.prfit_problem.model

    def fitness(self, x: Any) -> np.ndarray:
        """Objectives and constraints of one decision vector (a batch of one)."""
        return self.batch_fitness(x)

    def batch_fitness(self, dvs: Any) -> np.ndarray:
        """Fitness of ``n`` decision vectors given flattened (``n·dim``), returned flattened."""
        x = np.asarray(dvs, dtype=np.float64).reshape(-1, self.prfit_problem.dim)
        f, g, _ = self.prfit_problem.evaluate(x)
        return np.hstack([f, g]).reshape(-1)

    def has_batch_fitness(self) -> bool:
        """``batch_fitness`` is available."""
        return True

    def get_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Parameter bounds of the layout."""
        return self.prfit_problem.lower.copy(), self.prfit_problem.upper.copy()

    def get_nobj(self) -> int:
        """Number of objectives."""
        return self.prfit_problem.n_obj

    def get_nic(self) -> int:
        """Number of inequality constraints."""
        return self.prfit_problem.n_constr

    def get_nec(self) -> int:
        """Number of equality constraints (none)."""
        return 0

    def get_name(self) -> str:
        """Problem name."""
        return f"prfit {self.prfit_problem.model.description}"


def pygmo_problem(source: Problem | Evaluator, model: str | Model | None = None, **options: Any) -> Any:
    """``pygmo.problem(PygmoUDP(source, model, **options))``."""
    pg = _require("pygmo", "prfit.adapters.pygmo_problem")
    return pg.problem(PygmoUDP(source, model, **options))


def pygmo_bfe() -> Any:
    """A ``pygmo.bfe`` that hands each batch to ``batch_fitness`` (``member_bfe``): one batch of
    the evaluator per call, e.g. ``algo.set_bfe(pygmo_bfe())`` and
    ``pygmo.population(prob, size, b=pygmo_bfe())``."""
    pg = _require("pygmo", "prfit.adapters.pygmo_bfe")
    return pg.bfe(pg.member_bfe())


# --------------------------------------------------------------------------------------------
# Optuna (>= 5: constraints are set on the trial with `Trial.set_constraint`)
# --------------------------------------------------------------------------------------------


def _optuna_record(trial: Any, problem: Problem, f: np.ndarray, g: np.ndarray, r: Result, i: int) -> Any:
    """Stores particle ``i`` of a batch on ``trial``; returns the value(s) to tell Optuna."""
    values = [float(v) for v in g[i]]
    trial.set_user_attr("stage", r.stage_names[i])
    trial.set_user_attr("fval", float(r.fval[i]))
    trial.set_user_attr("constraints", values)
    if hasattr(trial, "set_constraint"):
        for name, v in zip(problem.constraint_names, values):
            trial.set_constraint(name, v)
    return float(f[i, 0]) if problem.n_obj == 1 else [float(v) for v in f[i]]


def optuna_objective(
    source: Problem | Evaluator, model: str | Model | None = None, **options: Any
) -> Callable[[Any], float | tuple[float, ...]]:
    """An Optuna objective ``f(trial)`` evaluating one particle per trial (a batch of one; for
    batches use :func:`optuna_batch`).

    Parameters are suggested with ``trial.suggest_float(name, lower, upper)`` in layout order.
    Returns the problem's single value (default ``objective="fval"``) or the tuple of its
    objectives (see :func:`optuna_directions`). User attributes: ``stage``, ``fval`` and
    ``constraints``; the constraints are also set by name with ``trial.set_constraint``.
    """
    problem = as_problem(source, model, **options)
    params = list(zip(problem.names, problem.lower.tolist(), problem.upper.tolist()))

    def objective(trial: Any) -> float | tuple[float, ...]:
        x = np.array([[trial.suggest_float(name, lo, hi) for name, lo, hi in params]], dtype=np.float64)
        f, g, r = problem.evaluate(x)
        v = _optuna_record(trial, problem, f, g, r, 0)
        return v if isinstance(v, float) else tuple(v)

    return objective


def optuna_batch(study: Any, problem: Problem, n: int) -> list[Any]:
    """Asks ``study`` for ``n`` trials, evaluates them as **one batch** and tells the results
    (values, user attributes and constraints as :func:`optuna_objective`); returns the frozen
    trials. The parameters come from ``study.ask`` with fixed float distributions over the layout
    bounds (``trial.params`` keyed by parameter name)."""
    optuna = _require("optuna", "prfit.adapters.optuna_batch")
    distributions = {
        name: optuna.distributions.FloatDistribution(lo, hi)
        for name, lo, hi in zip(problem.names, problem.lower.tolist(), problem.upper.tolist())
    }
    trials = [study.ask(distributions) for _ in range(n)]
    x = np.array([[t.params[name] for name in problem.names] for t in trials], dtype=np.float64)
    f, g, r = problem.evaluate(x)
    return [study.tell(t, _optuna_record(t, problem, f, g, r, i)) for i, t in enumerate(trials)]


def optuna_constraints(trial: Any) -> list[float]:
    """A sampler's ``constraints_func`` (deprecated since Optuna 5, which reads the constraints the
    adapters set with ``set_constraint``): the constraint values stored on the trial."""
    return list(trial.user_attrs.get("constraints", []))


def optuna_directions(problem: Problem) -> list[str]:
    """Study directions matching the problem's values (all ``"minimize"``)."""
    return ["minimize"] * problem.n_obj


def create_optuna_study(source: Problem | Evaluator, model: str | Model | None = None, **kwargs: Any) -> Any:
    """``optuna.create_study`` with the directions of the problem; the problem options
    (``task``, ``objective``, ``constraints``, ``unreached``) build the problem, the other
    keyword arguments (``sampler``, ``storage``, …) go to ``create_study``."""
    optuna = _require("optuna", "prfit.adapters.create_optuna_study")
    problem = as_problem(source, model, **_split(kwargs))
    return optuna.create_study(directions=optuna_directions(problem), **kwargs)


# --------------------------------------------------------------------------------------------
# nevergrad
# --------------------------------------------------------------------------------------------


def nevergrad_optimizer(
    problem: Problem, budget: int, num_workers: int, optimizer: str = "TwoPointsDE", seed: int | None = None
) -> Any:
    """A nevergrad optimizer (registry name ``optimizer``) over the layout box
    (``ng.p.Array`` with the bounds, started at the box centre) for ``budget`` evaluations with
    ``num_workers`` candidates in flight: :func:`nevergrad_step` evaluates them as one batch.
    ``seed`` seeds the parametrization's random state (the optimizer's only randomness). The
    default, ``TwoPointsDE``, is nevergrad's differential evolution for many workers; ``NGOpt``
    picks metamodel-based optimizers at some budgets, which fail with numpy 2.4 in nevergrad
    1.0.12 (a worker thread raises and the optimizer hangs)."""
    _single_objective(problem, "nevergrad", constraints=True)
    ng = _require("nevergrad", "prfit.adapters.nevergrad_optimizer")
    param = ng.p.Array(init=(problem.lower + problem.upper) / 2, lower=problem.lower, upper=problem.upper)
    if seed is not None:
        param.random_state = np.random.RandomState(seed)
    return ng.optimizers.registry[optimizer](parametrization=param, budget=budget, num_workers=num_workers)


def nevergrad_step(optimizer: Any, problem: Problem, n: int | None = None) -> int:
    """Asks ``n`` candidates (default ``num_workers``), evaluates them as one batch and tells the
    losses (and the constraints as ``constraint_violation``, violated when ``> 0``); returns ``n``."""
    n = optimizer.num_workers if n is None else n
    candidates = [optimizer.ask() for _ in range(n)]
    f, g, _ = problem.evaluate(np.array([c.value for c in candidates], dtype=np.float64))
    for i, c in enumerate(candidates):
        if g.shape[1]:
            optimizer.tell(c, float(f[i, 0]), constraint_violation=g[i].tolist())
        else:
            optimizer.tell(c, float(f[i, 0]))
    return n


# --------------------------------------------------------------------------------------------
# SciPy
# --------------------------------------------------------------------------------------------


def scipy_objective(problem: Problem) -> Callable[[np.ndarray], np.ndarray]:
    """``func`` for ``scipy.optimize.differential_evolution(func, ..., vectorized=True)``: takes
    ``x`` of shape ``(dim, S)`` (one solution per column), returns the ``(S,)`` losses of one batch."""
    _single_objective(problem, "scipy")

    def func(x: np.ndarray) -> np.ndarray:
        return problem.loss(np.asarray(x).T)

    return func


def scipy_bounds(problem: Problem) -> Any:
    """``scipy.optimize.Bounds`` of the layout."""
    optimize = _require("scipy.optimize", "prfit.adapters.scipy_bounds")
    return optimize.Bounds(problem.lower, problem.upper)


# --------------------------------------------------------------------------------------------
# cma
# --------------------------------------------------------------------------------------------


def cma_strategy(
    problem: Problem, sigma0: float = 0.25, popsize: int | None = None, seed: int = 1, **options: Any
) -> Any:
    """A ``cma.CMAEvolutionStrategy`` started at the box centre, bounded by the layout box, with
    the initial standard deviation ``sigma0·(upper − lower)`` per parameter (``CMA_stds``) and
    quiet; ``seed`` (≠ 0) seeds it, ``popsize`` is the batch of :func:`cma_step`, further
    ``options`` are CMA options (e.g. ``maxfevals``)."""
    _single_objective(problem, "cma")
    cma = _require("cma", "prfit.adapters.cma_strategy")
    opts: dict[str, Any] = {
        "bounds": [problem.lower.tolist(), problem.upper.tolist()],
        "CMA_stds": (problem.upper - problem.lower).tolist(),
        "seed": seed,
        "verbose": -9,
    }
    if popsize is not None:
        opts["popsize"] = popsize
    opts.update(options)
    return cma.CMAEvolutionStrategy(((problem.lower + problem.upper) / 2).tolist(), sigma0, opts)


def cma_step(es: Any, problem: Problem) -> int:
    """One ``ask``/``tell`` generation of ``es`` evaluated as one batch; returns the batch size."""
    solutions = es.ask()
    es.tell(solutions, problem.loss(np.array(solutions, dtype=np.float64)).tolist())
    return len(solutions)


# --------------------------------------------------------------------------------------------
# pyswarms
# --------------------------------------------------------------------------------------------


def pyswarms_global_best(problem: Problem, n_particles: int, options: dict[str, float] | None = None) -> Any:
    """A ``pyswarms.single.GlobalBestPSO`` over the layout box; run it with
    ``optimizer.optimize(problem.loss, iters)``: one batch of ``n_particles`` per iteration.
    ``options`` default to ``c1 = c2 = 1.5, w = 0.7``; pyswarms draws from numpy's global random
    state (seed it with ``numpy.random.seed``)."""
    _single_objective(problem, "pyswarms")
    ps = _require("pyswarms", "prfit.adapters.pyswarms_global_best")
    return ps.single.GlobalBestPSO(
        n_particles=n_particles,
        dimensions=problem.dim,
        options=options or {"c1": 1.5, "c2": 1.5, "w": 0.7},
        bounds=(problem.lower.copy(), problem.upper.copy()),
    )
