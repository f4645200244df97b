"""In-process evaluation without a server: :class:`LocalEvaluator` (docs/interfaces.md §6)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any, Optional

import numpy as np

from . import _native
from ._client import Model, ModelLike, Result, as_rows, model_from_reply
from ._errors import InvalidInput

__all__ = ["LocalEvaluator", "split_call"]


def split_call(model_or_X: Any, X: Any) -> tuple[Optional[ModelLike], Any]:
    """The ``(model, X)`` of ``evaluate(X)`` (``model`` None: the evaluator's own model) or
    ``evaluate(model, X)`` (the :class:`prfit.Client` spelling the optimizer adapters use)."""
    if X is None:
        if isinstance(model_or_X, (str, Model)):
            raise TypeError("evaluate(model, X) needs the particles X")
        return None, model_or_X
    return model_or_X, X


class LocalEvaluator:
    """Evaluation of ``structure`` on ``task`` inside this process (docs/interfaces.md §6).

    The model is the one ``prfit-server`` would load for ``Client.load_model(structure, task)``,
    compiled once here; batches run on a rayon pool with the GIL released: ``threads=None`` uses
    the process-wide pool (all cores), ``threads=n`` a private pool of ``n`` threads (0: all
    cores). Results are :class:`prfit.Result` objects whose records equal the server's bit for bit
    (except ``eval_us``, a time), so the optimizer adapters take a ``LocalEvaluator`` where they
    take a client: it has the methods of :class:`prfit.Client` they call (``model``,
    ``load_model``, ``evaluate(model, X)``).

    Errors are those of the client: an unknown structure or a bad task raises
    :class:`prfit.ModelError`, ``X`` of the wrong width :class:`prfit.InvalidInput`; non-finite rows
    give stage ``invalid_input``. Picklable (the copy compiles the model anew), so it can be sent
    to worker processes.
    """

    def __init__(self, structure: str, task: str = "hrc", threads: int | None = None):
        if threads is not None and (not isinstance(threads, int) or threads < 0):
            raise InvalidInput(f"threads must be None or an integer >= 0, got {threads!r}")
        self._threads_arg = threads
        self._native: dict[tuple[str, str, str], _native.NativeLocal] = {}
        self._ids: dict[int, tuple[Model, _native.NativeLocal]] = {}
        self._default = self.load_model(structure, task)

    # -- models ----------------------------------------------------------------------------------

    @property
    def structure(self) -> str:
        """The structure of the evaluator's own model."""
        return self._default.structure

    @property
    def task(self) -> str:
        """The task of the evaluator's own model (``"hrc"`` or a task file's text)."""
        return self._default.task

    @property
    def threads(self) -> int:
        """Evaluation threads."""
        return self._ids[self._default.model_id][1].threads

    def load_model(self, structure: str, task: str = "hrc", options: Mapping[str, Any] | None = None) -> Model:
        """Compiles (or finds among those compiled here) the model of ``structure`` on ``task``."""
        opts = dict(options or {})
        key = (structure, task, json.dumps(opts, sort_keys=True))
        native = self._native.get(key)
        if native is None:
            native = _native.NativeLocal(structure, task, key[2], self._threads_arg)
            self._native[key] = native
        info = native.info()
        cached = self._ids.get(info[0])
        if cached is not None:
            return cached[0]
        model = model_from_reply(structure, task, opts, info)
        self._ids[model.model_id] = (model, native)
        return model

    def model(self, structure_or_model: ModelLike | None = None, task: str | None = None) -> Model:
        """The evaluator's own model (no argument), or ``structure_or_model`` compiled here."""
        if structure_or_model is None:
            return self._default
        if isinstance(structure_or_model, Model):
            m = structure_or_model
            cached = self._ids.get(m.model_id)
            return cached[0] if cached is not None else self.load_model(m.structure, m.task, m.options)
        if not isinstance(structure_or_model, str):
            raise TypeError(f"expected a structure name or a prfit.Model, got {type(structure_or_model)!r}")
        return self.load_model(structure_or_model, self.task if task is None else task)

    def layout(self, structure: str | None = None, task: str | None = None) -> dict[str, Any]:
        """``prfit layout --json`` object of the model (docs/interfaces.md §3)."""
        return self.model(structure, task).layout

    # -- evaluation ------------------------------------------------------------------------------

    def evaluate(self, model_or_X: Any, X: Any = None, task: str | None = None) -> Result:
        """Evaluates the particles ``X`` (``n × dim`` array-like of normalized parameters):
        ``evaluate(X)`` with the evaluator's own model, or ``evaluate(model, X)`` as
        :meth:`prfit.Client.evaluate`. ``batch_id`` is 0; ``compute_ns`` is the wall time."""
        model, X = split_call(model_or_X, X)
        m = self.model(model, task)
        x = as_rows(X, m.dim)
        out = np.empty((x.shape[0], m.record_width), dtype=np.float64)
        if x.shape[0] == 0:
            return Result(m, out)
        ns = self._ids[m.model_id][1].evaluate_into(x, out)
        return Result(m, out, 0, ns)

    # -- life cycle ------------------------------------------------------------------------------

    def close(self) -> None:
        """Nothing to release (the models live as long as the evaluator); for ``Client`` parity."""

    def __enter__(self) -> LocalEvaluator:  # noqa: PYI034
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"LocalEvaluator({self.structure!r}, threads={self.threads})"

    def __reduce__(self) -> tuple[Any, ...]:
        return (LocalEvaluator, (self.structure, self.task, self._threads_arg))
