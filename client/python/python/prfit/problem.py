"""The optimization problem of one prfit model (docs/interfaces.md §6, docs/model.md §9.5).

A :class:`Problem` is built from the layout of a model (``prfit layout --json``, docs/interfaces.md
§3): the search box ``lower``/``upper`` of the normalized parameters, their ``names``, and the
objective and constraint names. It evaluates batches of particles through any *evaluator* with the
method surface of :class:`prfit.Client`::

    evaluator.load_model(structure, task) -> prfit.Model
    evaluator.evaluate(model, X) -> prfit.Result

and counts what it evaluated. Every optimizer adapter of :mod:`prfit.adapters` is built on it.

What the optimizer minimizes (``objective``):

* ``"fval"`` (default) — the scalar fitness; an invalid particle carries the penalty of its first
  violated check there (docs/model.md §5.2);
* ``"objectives"`` — all normalized objectives of the model (``Result.objectives``, to minimize;
  invalid particles carry the penalty there too);
* a list of objective names — those normalized objectives, in the order given.

Which constraints the optimizer sees (``constraints``): the raw constraint values ``G`` of
docs/model.md §5.4, feasible when ``≤ 0`` (the convention of pymoo, pygmo, Optuna and nevergrad):

* ``"all"`` (default), ``"hard"`` (those the layout marks hard), ``"none"``, or a list of names.

``G = NaN`` on the wire means *not reached* (a check of higher priority failed first); the problem
replaces it by ``unreached`` (default ``1e6``, i.e. violated).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any, NamedTuple, Protocol, Union

import numpy as np

from ._client import Model, Result

__all__ = ["UNREACHED", "Evaluation", "Evaluator", "Problem", "constraint_indices", "constraint_matrix"]

#: Value substituted for a constraint that was not reached (NaN on the wire).
UNREACHED = 1e6

ObjectiveSpec = Union[str, Sequence[str]]
ConstraintSpec = Union[str, Sequence[str]]


class Evaluator(Protocol):
    """What a :class:`Problem` needs from an evaluator (:class:`prfit.Client` has it)."""

    def load_model(self, structure: str, task: str = "hrc") -> Model:
        """The model of ``structure`` on ``task``."""
        ...

    def evaluate(self, model: Model, X: Any) -> Result:
        """The records of the particles ``X`` (``n × dim``)."""
        ...


class Evaluation(NamedTuple):
    """One evaluated batch, as optimizers consume it."""

    #: Values to minimize, ``(n, n_obj)`` float64 (see :attr:`Problem.objective_names`).
    F: np.ndarray
    #: Selected constraint values, ``≤ 0`` feasible, ``(n, n_constr)`` float64, NaN replaced.
    G: np.ndarray
    #: The whole records of the batch.
    result: Result


def constraint_indices(model: Model, constraints: ConstraintSpec = "all") -> np.ndarray:
    """Column indices into ``Result.constraints`` selected by ``constraints`` (see the module docs)."""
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


def _objective_indices(model: Model, objective: ObjectiveSpec) -> np.ndarray | None:
    """Columns of ``Result.objectives`` selected by ``objective``; ``None`` for ``"fval"``."""
    if isinstance(objective, str):
        if objective == "fval":
            return None
        if objective == "objectives":
            return np.arange(model.n_objectives)
        objective = [objective]
    names = list(model.objective_names)
    unknown = [o for o in objective if o not in names]
    if unknown or not objective:
        raise ValueError(
            f"objective must be 'fval', 'objectives' or a non-empty list of objective names; "
            f"unknown {unknown}, the model has {names}"
        )
    return np.array([names.index(o) for o in objective], dtype=np.intp)


class Problem:
    """A model, what to minimize and which constraints, evaluated through an evaluator.

    ``Problem(evaluator, model, task="hrc", objective="fval", constraints="all", unreached=1e6)``:
    ``model`` is a structure name (loaded with ``evaluator.load_model(model, task)``) or a
    :class:`prfit.Model`; ``objective``, ``constraints`` and ``unreached`` are described in the
    module docs.

    Every :meth:`evaluate` is one batch of the evaluator; the problem counts particles
    (:attr:`n_evaluations`) and batches (:attr:`n_batches`) and keeps the particle of the lowest
    ``fval`` seen (:attr:`best_fval`, :attr:`best_x`; the first one on ties) and the lowest ``fval``
    of every batch (:attr:`batch_best_fval`), whatever ``objective`` selects. Counting is
    thread-safe. A deep copy is the problem itself (optimizers that copy their problem, e.g. pygmo,
    keep counting on the one object); a pickled problem counts on in its new process.
    """

    def __init__(
        self,
        evaluator: Evaluator,
        model: str | Model,
        task: str = "hrc",
        objective: ObjectiveSpec = "fval",
        constraints: ConstraintSpec = "all",
        unreached: float = UNREACHED,
    ):
        self.evaluator = evaluator
        #: The model evaluated.
        self.model: Model = model if isinstance(model, Model) else evaluator.load_model(model, task)
        self._objective_index = _objective_indices(self.model, objective)
        self._constraint_index = constraint_indices(self.model, constraints)
        self.unreached = float(unreached)
        self._lock = threading.Lock()
        #: Particles evaluated.
        self.n_evaluations = 0
        #: Batches evaluated (calls of :meth:`evaluate` with at least one particle).
        self.n_batches = 0
        #: Lowest ``fval`` seen (``inf`` before the first evaluation).
        self.best_fval = float("inf")
        #: The particle of :attr:`best_fval` (a copy, ``(dim,)``), ``None`` before the first evaluation.
        self.best_x: np.ndarray | None = None
        #: Lowest ``fval`` of each batch, in order.
        self.batch_best_fval: list[float] = []

    # -- layout -----------------------------------------------------------------------------------

    @property
    def dim(self) -> int:
        """Parameters per particle."""
        return self.model.dim

    @property
    def lower(self) -> np.ndarray:
        """Lower bounds of the normalized parameters, ``(dim,)``."""
        return self.model.lower

    @property
    def upper(self) -> np.ndarray:
        """Upper bounds of the normalized parameters, ``(dim,)``."""
        return self.model.upper

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names, in column order of ``X``."""
        return self.model.parameter_names

    @property
    def objective_names(self) -> tuple[str, ...]:
        """Names of the columns of ``F``: ``("fval",)`` or the selected objective names."""
        if self._objective_index is None:
            return ("fval",)
        return tuple(self.model.objective_names[i] for i in self._objective_index)

    @property
    def constraint_names(self) -> tuple[str, ...]:
        """Names of the columns of ``G``."""
        return tuple(self.model.constraint_names[i] for i in self._constraint_index)

    @property
    def constraint_index(self) -> np.ndarray:
        """Columns of ``Result.constraints`` that make up ``G``."""
        return self._constraint_index

    @property
    def n_obj(self) -> int:
        """Number of values to minimize."""
        return len(self.objective_names)

    @property
    def n_constr(self) -> int:
        """Number of inequality constraints."""
        return len(self._constraint_index)

    # -- evaluation -------------------------------------------------------------------------------

    def evaluate(self, X: Any) -> Evaluation:
        """Evaluates the particles ``X`` (``n × dim`` array-like) as one batch of the evaluator."""
        r = self.evaluator.evaluate(self.model, X)
        if self._objective_index is None:
            f = r.fval[:, None].copy()
        else:
            f = r.objectives[:, self._objective_index]
        g = constraint_matrix(r, self._constraint_index, self.unreached)
        self._record(X, r)
        return Evaluation(f, g, r)

    def loss(self, X: Any) -> np.ndarray:
        """The single value to minimize of every particle of ``X``, ``(n,)`` (one batch).

        For optimizers of one objective; raises :class:`ValueError` unless :attr:`n_obj` is 1.
        """
        if self.n_obj != 1:
            raise ValueError(f"loss needs one objective, the problem has {list(self.objective_names)}")
        return self.evaluate(X).F[:, 0]

    def _record(self, X: Any, r: Result) -> None:
        n = len(r)
        if n == 0:
            return
        fval = np.where(np.isnan(r.fval), np.inf, r.fval)
        i = int(np.argmin(fval))
        with self._lock:
            self.n_evaluations += n
            self.n_batches += 1
            self.batch_best_fval.append(float(fval[i]))
            if fval[i] < self.best_fval:
                self.best_fval = float(fval[i])
                self.best_x = np.array(np.asarray(X, dtype=np.float64)[i], dtype=np.float64)

    # -- copies -----------------------------------------------------------------------------------

    def __deepcopy__(self, memo: dict) -> Problem:
        return self

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["_lock"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._lock = threading.Lock()

    def __repr__(self) -> str:
        return (
            f"Problem(model={self.model.structure!r}, dim={self.dim}, objectives={list(self.objective_names)}, "
            f"constraints={len(self._constraint_index)}, evaluations={self.n_evaluations}, batches={self.n_batches})"
        )
