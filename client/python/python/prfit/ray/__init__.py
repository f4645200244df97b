"""prfit on a Ray cluster (docs/interfaces.md §6): :class:`RayEvaluator` spreads the batches of
one model over one actor per node; ``python -m prfit.ray synth --address ADDR [prfit synth
flags]`` runs ``prfit synth`` as one Ray task per structure and merges the artifacts on the driver
(:mod:`prfit.ray.synth`).

Every node needs the ``prfit`` wheel (``pip install prfit[ray]``); no shared file system is
assumed: particles, records and artifacts travel through Ray's object store.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import ray
from ray.exceptions import RayActorError, RayTaskError
from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

from .._client import Model, Result, as_rows
from .._errors import InvalidInput, ServerUnavailable
from .._local import LocalEvaluator, split_call

__all__ = ["RayEvaluator", "chunk_bounds", "cpu_nodes"]


class _EvaluatorActor:
    """One node's evaluator: a :class:`prfit.LocalEvaluator` on ``threads`` threads, the model
    compiled once when the actor starts."""

    def __init__(self, structure: str, task: str, threads: int):
        self._evaluator = LocalEvaluator(structure, task, threads)

    def model(self) -> Model:
        return self._evaluator.model()

    def records(self, x: np.ndarray) -> np.ndarray:
        return self._evaluator.evaluate(x).records


_Actor = ray.remote(_EvaluatorActor)


def cpu_nodes() -> list[tuple[str, int]]:
    """``(node_id, CPUs)`` of every alive node of the connected cluster with at least one CPU."""
    nodes = []
    for n in ray.nodes():
        cpus = int(n.get("Resources", {}).get("CPU", 0))
        if n.get("Alive") and cpus >= 1:
            nodes.append((n["NodeID"], cpus))
    return nodes


def chunk_bounds(n: int, weights: list[int]) -> list[tuple[int, int]]:
    """Splits ``n`` rows into consecutive chunks proportional to ``weights`` (largest remainder;
    the sizes add up to ``n``): ``[(start, stop), ...]``, one per weight, in order."""
    total = sum(weights)
    exact = [n * w / total for w in weights]
    sizes = [int(e) for e in exact]
    by_remainder = sorted(range(len(weights)), key=lambda i: (sizes[i] - exact[i], i))
    for i in by_remainder[: n - sum(sizes)]:
        sizes[i] += 1
    bounds, start = [], 0
    for s in sizes:
        bounds.append((start, start + s))
        start += s
    return bounds


class _Slot:
    """An actor with the node it runs on and its threads."""

    def __init__(self, node_id: str, threads: int, handle: Any):
        self.node_id = node_id
        self.threads = threads
        self.handle = handle


class RayEvaluator:
    """Evaluation of ``structure`` on ``task`` across a Ray cluster (docs/interfaces.md §6).

    Connects to ``address`` (``ray.init(address)``; ``None``: the running cluster or a local one)
    unless Ray is initialized, and starts one actor per alive node with CPUs (at most ``actors``),
    each holding the compiled model and evaluating on all of its node's CPUs. :meth:`evaluate`
    splits a batch into consecutive chunks proportional to the actors' CPUs and reassembles the
    records in order; they equal :class:`prfit.LocalEvaluator`'s bit for bit (except ``eval_us``,
    a time). When an actor dies (its node is lost) its chunk is evaluated again by another actor,
    so no record is lost or duplicated, and the actor is replaced on an alive node without one if
    there is such a node. Results are :class:`prfit.Result` objects (``batch_id`` 0,
    ``compute_ns`` the wall time); the optimizer adapters take a ``RayEvaluator`` where they take
    a client (``model``, ``evaluate(model, X)``).
    """

    def __init__(self, structure: str, task: str = "hrc", address: str | None = None, actors: int | None = None):
        if actors is not None and (not isinstance(actors, int) or actors < 1):
            raise InvalidInput(f"actors must be None or an integer >= 1, got {actors!r}")
        if not ray.is_initialized():
            ray.init(address=address, log_to_driver=False)
        self._structure, self._task, self._max_actors = structure, task, actors
        # Compiled here once as well: bad input raises the client's exceptions (ModelError), not
        # an actor's death, and the model's metadata is at hand.
        self._model: Model = LocalEvaluator(structure, task, threads=1).model()
        nodes = cpu_nodes()[:actors]
        if not nodes:
            raise ServerUnavailable("the Ray cluster has no alive node with CPUs")
        self._slots = [self._start(node_id, cpus) for node_id, cpus in nodes]
        models = self._get([s.handle.model.remote() for s in self._slots])
        if any(m.model_id != self._model.model_id for m in models):
            raise InvalidInput("the actors compiled different models (different prfit versions on the nodes?)")

    # -- actors ----------------------------------------------------------------------------------

    def _start(self, node_id: str, cpus: int) -> _Slot:
        handle = _Actor.options(
            num_cpus=cpus,
            scheduling_strategy=NodeAffinitySchedulingStrategy(node_id, soft=False),
        ).remote(self._structure, self._task, cpus)
        return _Slot(node_id, cpus, handle)

    @staticmethod
    def _get(refs: list[Any]) -> list[Any]:
        """``ray.get`` that raises the actor's own exception (``ModelError``, ...) unwrapped."""
        try:
            return ray.get(refs)
        except RayTaskError as e:
            raise e.cause from None

    def _replace(self, dead: _Slot) -> None:
        """Drops ``dead`` and starts an actor on an alive node that has none (if any)."""
        self._slots = [s for s in self._slots if s is not dead]
        ray.kill(dead.handle, no_restart=True)
        used = {s.node_id for s in self._slots}
        if self._max_actors is not None and len(self._slots) >= self._max_actors:
            return
        for node_id, cpus in cpu_nodes():
            if node_id not in used:
                self._slots.append(self._start(node_id, cpus))
                return

    @property
    def actors(self) -> int:
        """Actors in use."""
        return len(self._slots)

    @property
    def threads(self) -> int:
        """Evaluation threads of all actors."""
        return sum(s.threads for s in self._slots)

    # -- models (the Client methods the adapters call) ------------------------------------------

    @property
    def structure(self) -> str:
        """The structure of the evaluator's model."""
        return self._structure

    @property
    def task(self) -> str:
        """The task of the evaluator's model."""
        return self._task

    def model(self, structure_or_model: Any = None, task: str | None = None) -> Model:
        """The evaluator's model; ``structure_or_model`` (a structure name or a :class:`Model`)
        must name it: a ``RayEvaluator`` serves one model."""
        m = self._model
        if structure_or_model is None or structure_or_model is m:
            return m
        if isinstance(structure_or_model, Model):
            same = structure_or_model.model_id == m.model_id
        else:
            names = {m.structure, m.description.split("\n", 1)[0]}
            same = structure_or_model in names and (task is None or task == m.task)
        if not same:
            raise InvalidInput(f"this RayEvaluator serves {m.description.split(chr(10))[0]!r} only")
        return m

    def load_model(self, structure: str, task: str = "hrc", options: Any = None) -> Model:
        """The evaluator's model if ``structure`` and ``task`` name it (see :meth:`model`)."""
        if options:
            raise InvalidInput("fitness models take no options")
        return self.model(structure, task)

    def layout(self, structure: str | None = None, task: str | None = None) -> dict[str, Any]:
        """``prfit layout --json`` object of the model (docs/interfaces.md §3)."""
        return self.model(structure, task).layout

    # -- evaluation ------------------------------------------------------------------------------

    def evaluate(self, model_or_X: Any, X: Any = None, task: str | None = None) -> Result:
        """Evaluates the particles ``X`` (``n × dim``): ``evaluate(X)`` or ``evaluate(model, X)``
        as :meth:`prfit.Client.evaluate`. Raises :class:`prfit.ServerUnavailable` when no actor is
        left."""
        model, X = split_call(model_or_X, X)
        m = self.model(model, task)
        x = as_rows(X, m.dim)
        out = np.empty((x.shape[0], m.record_width), dtype=np.float64)
        if x.shape[0] == 0:
            return Result(m, out)
        start = time.perf_counter_ns()
        slots = list(self._slots)
        chunks = [(a, b) for a, b in chunk_bounds(x.shape[0], [s.threads for s in slots]) if b > a]
        # Every actor may fail once per batch and be replaced once; beyond that the cluster is
        # failing faster than it recovers.
        failures_left = 2 * len(slots)
        pending = {}
        for (a, b), slot in zip(chunks, slots):
            pending[slot.handle.records.remote(x[a:b])] = (a, b, slot)
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            ref = ready[0]
            a, b, slot = pending.pop(ref)
            try:
                out[a:b] = ray.get(ref)
            except RayTaskError as e:
                # The actor raised (a bug or a resource failure): report it as the local call would.
                for r in pending:
                    ray.cancel(r)
                raise e.cause from None
            except RayActorError as e:
                if slot in self._slots:
                    self._replace(slot)
                failures_left -= 1
                if not self._slots or failures_left < 0:
                    for r in pending:
                        ray.cancel(r)
                    raise ServerUnavailable(f"the Ray actors of the evaluator keep failing: {e}") from None
                # The least loaded actor takes the chunk again.
                load = {id(s): 0 for s in self._slots}
                for _, _, s in pending.values():
                    if id(s) in load:
                        load[id(s)] += 1
                other = min(self._slots, key=lambda s: (load[id(s)], -s.threads))
                pending[other.handle.records.remote(x[a:b])] = (a, b, other)
        return Result(m, out, 0, time.perf_counter_ns() - start)

    # -- life cycle ------------------------------------------------------------------------------

    def close(self) -> None:
        """Ends the actors."""
        for s in self._slots:
            ray.kill(s.handle, no_restart=True)
        self._slots = []

    def __enter__(self) -> RayEvaluator:  # noqa: PYI034
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"RayEvaluator({self._structure!r}, actors={self.actors}, threads={self.threads})"
