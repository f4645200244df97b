"""Optimizer adapters for prfit models: pymoo, pygmo and Optuna (docs/model.md §9.5).

None of the optimizer libraries is a dependency of :mod:`prfit`; each adapter imports its library
only when it needs it and raises an :class:`ImportError` naming the package to install.

Every adapter minimizes the **normalized objectives** of the model (``Result.objectives``; invalid
particles carry the penalty there) or the scalar ``fval``, within the parameter bounds of the
model layout. Constraint values are the raw ``G`` of docs/model.md §5.4 (``≤ 0`` feasible, the
convention of pymoo, pygmo and Optuna); ``constraints`` selects them: ``"all"`` (default),
``"hard"`` (the ones the layout marks hard), ``"none"``, or a list of names. ``G = NaN`` (not
reached: a higher-priority check failed) is replaced by ``unreached`` (default ``1e6``, violated).

* :class:`PymooProblem` – a vectorized ``pymoo.core.problem.Problem`` (``elementwise=False``):
  one server batch per population.
* :class:`PygmoUDP` – a pygmo user-defined problem with ``batch_fitness``;
  :func:`pygmo_problem` wraps it into ``pygmo.problem``.
* :func:`optuna_objective` – an Optuna objective (one particle per trial), with
  :func:`optuna_constraints` for samplers' ``constraints_func`` and :func:`create_optuna_study`.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any, Callable, Union

import numpy as np

from ._client import Client, Model, Result

__all__ = [
    "PygmoUDP",
    "constraint_indices",
    "constraint_matrix",
    "create_optuna_study",
    "optuna_constraints",
    "optuna_directions",
    "optuna_objective",
    "pygmo_problem",
    "pymoo_problem",
]

ConstraintSpec = Union[str, Sequence[str]]

#: Value substituted for a constraint that was not reached (NaN on the wire).
UNREACHED = 1e6


def _require(module: str, feature: str) -> Any:
    """Imports ``module`` or raises an ImportError saying what to install."""
    try:
        return importlib.import_module(module)
    except ImportError as e:
        package = module.split(".")[0]
        raise ImportError(f"{feature} needs the optional package {package!r}: pip install {package}") from e


def constraint_indices(model: Model, constraints: ConstraintSpec = "all") -> np.ndarray:
    """Column indices into ``Result.constraints`` selected by ``constraints`` (see module docs)."""
    if isinstance(constraints, str):
        if constraints == "all":
            return np.arange(model.n_constraints)
        if constraints == "none":
            return np.arange(0)
        if constraints == "hard":
            return np.flatnonzero(model.hard_constraints)
        constraints = [constraints]
    names = list(model.constraint_names)
    unknown = [c for c in constraints if c not in names]
    if unknown:
        raise ValueError(f"unknown constraints {unknown}; the model has {names}")
    return np.array([names.index(c) for c in constraints], dtype=np.intp)


def constraint_matrix(result: Result, indices: np.ndarray, unreached: float = UNREACHED) -> np.ndarray:
    """Selected constraint columns of ``result`` as a new ``(n, len(indices))`` array, NaN → ``unreached``."""
    g = result.constraints[:, indices]
    return np.where(np.isnan(g), unreached, g)


#: The keyword arguments every adapter takes (their defaults are those of :class:`_Bound`).
_OPTIONS = ("task", "constraints", "unreached", "objectives")


class _Bound:
    """Model, selection and evaluation shared by the adapters."""

    def __init__(
        self,
        client: Client,
        model: str | Model,
        task: str = "hrc",
        constraints: ConstraintSpec = "all",
        unreached: float = UNREACHED,
        objectives: str = "objectives",
    ):
        if objectives not in ("objectives", "fval"):
            raise ValueError(f"objectives must be 'objectives' or 'fval', got {objectives!r}")
        self.client = client
        self.model = client.model(model, task)
        self.constraint_index = constraint_indices(self.model, constraints)
        self.unreached = float(unreached)
        self.objectives = objectives

    @property
    def n_obj(self) -> int:
        return 1 if self.objectives == "fval" else self.model.n_objectives

    def evaluate(self, X: Any) -> tuple[np.ndarray, np.ndarray, Result]:
        """``(F (n, n_obj), G (n, n_con), result)`` of the particles ``X``."""
        r = self.client.evaluate(self.model, X)
        f = r.fval[:, None].copy() if self.objectives == "fval" else np.ascontiguousarray(r.objectives)
        return f, constraint_matrix(r, self.constraint_index, self.unreached), r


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
        """Vectorized pymoo problem of a prfit model: one server batch per population.

        ``PymooProblem(client, model, task="hrc", constraints="all", unreached=1e6,
        objectives="objectives", **problem_kwargs)``: the other keyword arguments go to pymoo's
        ``Problem``. ``out["F"]`` are the normalized objectives
        (or ``fval`` with ``objectives="fval"``), ``out["G"]`` the selected constraint values,
        ``out["fval"]``/``out["stage"]`` are stored on the population; the last
        :class:`prfit.Result` is kept in ``last_result``.
        """

        def __init__(self, client: Client, model: str | Model, **kwargs: Any):
            options = {k: kwargs.pop(k) for k in _OPTIONS if k in kwargs}
            self._prfit = _Bound(client, model, **options)
            self.last_result: Result | None = None
            m = self._prfit.model
            super().__init__(
                n_var=m.dim,
                n_obj=self._prfit.n_obj,
                n_ieq_constr=len(self._prfit.constraint_index),
                xl=m.lower,
                xu=m.upper,
                elementwise=False,
                **kwargs,
            )

        @property
        def prfit_model(self) -> Model:
            """The prfit model."""
            return self._prfit.model

        def _evaluate(self, x: np.ndarray, out: dict, *args: Any, **kwargs: Any) -> None:
            f, g, r = self._prfit.evaluate(x)
            self.last_result = r
            out["F"] = f
            if g.shape[1]:
                out["G"] = g
            # Extra keys end up on pymoo's population (`pop.get("fval")`, `pop.get("stage")`).
            out["fval"] = r.fval.copy()
            out["stage"] = r.stage.astype(np.float64)

    _PYMOO_CLASS = PymooProblem
    return PymooProblem


def pymoo_problem(client: Client, model: str | Model, **kwargs: Any) -> Any:
    """A :class:`PymooProblem` (see there for the keyword arguments)."""
    return _pymoo_class()(client, model, **kwargs)


def __getattr__(name: str) -> Any:
    # `PymooProblem` subclasses pymoo's Problem: it is created on first access (PEP 562).
    if name == "PymooProblem":
        return _pymoo_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# --------------------------------------------------------------------------------------------
# pygmo
# --------------------------------------------------------------------------------------------


class PygmoUDP:
    """pygmo user-defined problem of a prfit model (pygmo itself is needed only by
    :func:`pygmo_problem`).

    Fitness vector = objectives followed by the selected inequality constraints (``≤ 0``
    feasible); ``batch_fitness`` evaluates a whole population as one server batch. pygmo's
    multi-objective algorithms do not handle constraints: use ``constraints="none"`` there.
    Picklable (the client reconnects by service name), so it works on multiprocessing islands.

    ``PygmoUDP(client, model, task="hrc", constraints="all", unreached=1e6,
    objectives="objectives")``: the keyword arguments of :class:`PymooProblem`.
    """

    def __init__(self, client: Client, model: str | Model, **options: Any):
        self._prfit = _Bound(client, model, **options)

    @property
    def prfit_model(self) -> Model:
        """The prfit model."""
        return self._prfit.model

    def fitness(self, x: Any) -> np.ndarray:
        """Objectives and constraints of one decision vector."""
        return self.batch_fitness(x)

    def batch_fitness(self, dvs: Any) -> np.ndarray:
        """Fitness of ``n`` decision vectors given flattened (``n·dim``); returned flattened."""
        x = np.asarray(dvs, dtype=np.float64).reshape(-1, self._prfit.model.dim)
        f, g, _ = self._prfit.evaluate(x)
        return np.hstack([f, g]).reshape(-1)

    def has_batch_fitness(self) -> bool:
        """``batch_fitness`` is available."""
        return True

    def get_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Parameter bounds of the layout."""
        return self._prfit.model.lower.copy(), self._prfit.model.upper.copy()

    def get_nobj(self) -> int:
        """Number of objectives."""
        return self._prfit.n_obj

    def get_nic(self) -> int:
        """Number of inequality constraints."""
        return len(self._prfit.constraint_index)

    def get_nec(self) -> int:
        """Number of equality constraints (none)."""
        return 0

    def get_name(self) -> str:
        """Problem name."""
        return f"prfit {self._prfit.model.description}"


def pygmo_problem(client: Client, model: str | Model, **kwargs: Any) -> Any:
    """``pygmo.problem(PygmoUDP(client, model, **kwargs))``."""
    pg = _require("pygmo", "prfit.adapters.pygmo_problem")
    return pg.problem(PygmoUDP(client, model, **kwargs))


# --------------------------------------------------------------------------------------------
# Optuna
# --------------------------------------------------------------------------------------------


def optuna_objective(
    client: Client,
    model: str | Model,
    task: str = "hrc",
    objectives: str = "fval",
    constraints: ConstraintSpec = "all",
    unreached: float = UNREACHED,
) -> Callable[[Any], float | tuple[float, ...]]:
    """An Optuna objective ``f(trial)`` evaluating one particle per trial.

    Parameters are suggested with ``trial.suggest_float(name, lower, upper)`` in layout order.
    Returns ``fval`` (``objectives="fval"``, one direction) or the tuple of normalized objectives
    (``objectives="objectives"``, see :func:`optuna_directions`). User attributes: ``stage``,
    ``fval`` and ``constraints`` (for :func:`optuna_constraints`); with Optuna >= 5 the
    constraints are also set by name with ``trial.set_constraint``. Needs no Optuna import itself.
    """
    bound = _Bound(client, model, task, constraints, unreached, objectives)
    m = bound.model
    params = list(zip(m.parameter_names, m.lower.tolist(), m.upper.tolist()))
    names = [m.constraint_names[i] for i in bound.constraint_index]

    def objective(trial: Any) -> float | tuple[float, ...]:
        x = np.array([[trial.suggest_float(name, lo, hi) for name, lo, hi in params]], dtype=np.float64)
        f, g, r = bound.evaluate(x)
        values = [float(v) for v in g[0]]
        trial.set_user_attr("stage", r.stage_names[0])
        trial.set_user_attr("fval", float(r.fval[0]))
        trial.set_user_attr("constraints", values)
        if hasattr(trial, "set_constraint"):  # Optuna >= 5: constraints live on the trial
            for name, v in zip(names, values):
                trial.set_constraint(name, v)
        return float(f[0, 0]) if objectives == "fval" else tuple(float(v) for v in f[0])

    return objective


def optuna_constraints(trial: Any) -> list[float]:
    """``constraints_func`` for Optuna < 5 samplers: the constraint values stored by the objective."""
    return list(trial.user_attrs.get("constraints", []))


def optuna_directions(model: Model, objectives: str = "fval") -> list[str]:
    """Study directions matching :func:`optuna_objective` (all ``"minimize"``)."""
    return ["minimize"] * (1 if objectives == "fval" else model.n_objectives)


def create_optuna_study(
    client: Client,
    model: str | Model,
    task: str = "hrc",
    objectives: str = "fval",
    constrained: bool = True,
    **study_kwargs: Any,
) -> Any:
    """``optuna.create_study`` with matching directions. Before Optuna 5, ``constrained`` selects a
    sampler using :func:`optuna_constraints` (TPE for one objective, NSGA-II for several); from
    Optuna 5 on, samplers read the constraints the objective sets on each trial."""
    optuna = _require("optuna", "prfit.adapters.create_optuna_study")
    m = client.model(model, task)
    legacy = not hasattr(optuna.trial.Trial, "set_constraint")
    if constrained and legacy and "sampler" not in study_kwargs:
        sampler_cls = optuna.samplers.TPESampler if objectives == "fval" else optuna.samplers.NSGAIISampler
        study_kwargs["sampler"] = sampler_cls(constraints_func=optuna_constraints)
    return optuna.create_study(directions=optuna_directions(m, objectives), **study_kwargs)
