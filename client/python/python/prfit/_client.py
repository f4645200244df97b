"""Python client of the prfit evaluation service (docs/model.md §9.5, docs/interfaces.md §4)."""

from __future__ import annotations

import json
import os
import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, NamedTuple, Union

import numpy as np

from . import _native
from ._errors import DeadlineExceeded, InvalidInput

__all__ = ["STAGE_NAMES", "BatchInfo", "Client", "Model", "PendingResult", "Result", "as_rows", "stage_name"]

#: Stage names by code (docs/model.md §5.2): ``STAGE_NAMES[code]``; code 0 is ``"valid"``.
STAGE_NAMES: tuple[str, ...] = tuple(_native.STAGE_NAMES)

#: Fixed leading entries of every record: ``fval, stage_code, assembly_mode, eval_us``.
_FIXED = 4


def stage_name(code: int) -> str:
    """Name of a stage code (docs/model.md §5.2); ``"unknown(<code>)"`` outside the table."""
    return STAGE_NAMES[code] if 0 <= code < len(STAGE_NAMES) else f"unknown({code})"


def as_rows(X: Any, dim: int | None = None) -> np.ndarray:
    """``X`` as a 2-D C-contiguous aligned float64 array (``n × d``), converting at most once.

    A C-contiguous aligned float64 ndarray is returned as is (the client then reads it in place and
    copies it once, into shared memory); any other array-like (lists, other dtypes, Fortran order,
    strided views) is converted by one ``numpy`` copy. Raises :class:`prfit.InvalidInput`
    (a ``ValueError``) unless ``X`` is 2-D with ``dim`` columns.
    """
    a = np.asarray(X, dtype=np.float64)
    if a.ndim != 2:
        raise InvalidInput(f"X must be a 2-D array (n particles × d parameters), got shape {a.shape}")
    if dim is not None and a.shape[1] != dim:
        raise InvalidInput(f"X has {a.shape[1]} columns, the model has dimension {dim}")
    flags = a.flags
    if not (flags.c_contiguous and flags.aligned):
        a = np.ascontiguousarray(a)
    return a


@dataclass(frozen=True, eq=False)
class Model:
    """A model loaded on the server (reply of ``load_model``, schema/README.md §5)."""

    #: Model identifier (FNV-1a-64 of ``description``; stable across server restarts).
    model_id: int
    #: Canonical model description.
    description: str
    #: Requested structure (e.g. ``"6-RUS:G6P4"``, ``"null:17"``).
    structure: str
    #: ``"hrc"`` or the text of a task TOML file.
    task: str
    #: Parameters per particle.
    dim: int
    #: ``float64`` per result record (``4 + 2·n_objectives + n_constraints``).
    record_width: int
    #: Names of the record entries (``fval``, ``stage_code``, …, ``obj_norm:<o>``, ``g:<c>``).
    record_fields: tuple[str, ...]
    #: ``prfit layout --json`` object (docs/interfaces.md §3).
    layout: dict[str, Any] = field(repr=False)
    #: Model options of the request.
    options: Mapping[str, Any] = field(default_factory=dict, repr=False)

    @property
    def model_id_hex(self) -> str:
        """The identifier as 16 lower-case hex digits (its JSON spelling)."""
        return f"{self.model_id:016x}"

    @cached_property
    def objective_names(self) -> tuple[str, ...]:
        """Objective names in record order."""
        return tuple(f[len("obj_norm:") :] for f in self.record_fields if f.startswith("obj_norm:"))

    @cached_property
    def constraint_names(self) -> tuple[str, ...]:
        """Constraint names in record order."""
        return tuple(f[len("g:") :] for f in self.record_fields if f.startswith("g:"))

    @property
    def n_objectives(self) -> int:
        """Number of objectives."""
        return len(self.objective_names)

    @property
    def n_constraints(self) -> int:
        """Number of constraint values."""
        return len(self.constraint_names)

    @cached_property
    def parameter_names(self) -> tuple[str, ...]:
        """Parameter names in column order of ``X``."""
        return tuple(p["name"] for p in self.layout.get("parameters", []))

    @cached_property
    def lower(self) -> np.ndarray:
        """Lower bounds of the normalized parameters (``dim``,)."""
        return np.array([p["lower"] for p in self.layout.get("parameters", [])], dtype=np.float64)

    @cached_property
    def upper(self) -> np.ndarray:
        """Upper bounds of the normalized parameters (``dim``,)."""
        return np.array([p["upper"] for p in self.layout.get("parameters", [])], dtype=np.float64)

    @cached_property
    def hard_constraints(self) -> np.ndarray:
        """Boolean mask over :attr:`constraint_names`: constraints the layout marks as hard."""
        hard = {c.get("name"): bool(c.get("hard", False)) for c in self.layout.get("constraints", [])}
        return np.array([hard.get(n, False) for n in self.constraint_names], dtype=bool)

    @property
    def _record_json(self) -> str:
        return json.dumps(
            {
                "width": self.record_width,
                "n_objectives": self.n_objectives,
                "n_constraints": self.n_constraints,
                "fields": list(self.record_fields),
            }
        )


def model_from_reply(
    structure: str, task: str, options: Mapping[str, Any], reply: tuple[int, str, int, str, str]
) -> Model:
    """The :class:`Model` of a ``load_model`` reply ``(model_id, description, dim, record_json,
    layout_json)`` (as ``NativeClient.load_model`` and ``NativeLocal.info`` return it)."""
    mid, description, dim, record, layout = reply
    rec = json.loads(record)
    return Model(
        model_id=mid,
        description=description,
        structure=structure,
        task=task,
        dim=dim,
        record_width=int(rec["width"]),
        record_fields=tuple(rec["fields"]),
        layout=json.loads(layout),
        options=dict(options),
    )


class BatchInfo(NamedTuple):
    """Summary of one evaluated batch."""

    #: Batch identifier chosen by the client.
    batch_id: int
    #: Records written.
    n_particles: int
    #: Server time from receipt to the last record, ns.
    compute_ns: int


class Result:
    """Records of one batch (schema/README.md §4) with numpy column views.

    ``records`` is the ``n × record_width`` float64 array; the attributes below are views into it
    (``stage`` is an integer copy). NaN stands for JSON ``null`` (not reached / no mode).
    """

    def __init__(self, model: Model, records: np.ndarray, batch_id: int = 0, compute_ns: int = 0):
        self.model = model
        self.records = records
        self.batch_id = batch_id
        self.compute_ns = compute_ns

    def __len__(self) -> int:
        return self.records.shape[0]

    def __repr__(self) -> str:
        return f"Result(model={self.model.description!r}, n={len(self)}, valid={int(self.valid.sum())})"

    @property
    def fval(self) -> np.ndarray:
        """Scalar fitness per particle (penalty for invalid ones), ``(n,)``."""
        return self.records[:, 0]

    @cached_property
    def stage(self) -> np.ndarray:
        """Stage code per particle (docs/model.md §5.2; 0 = valid), ``(n,)`` int64."""
        return self.records[:, 1].astype(np.int64)

    @property
    def stage_names(self) -> list[str]:
        """Stage name per particle."""
        return [stage_name(int(c)) for c in self.stage]

    @property
    def valid(self) -> np.ndarray:
        """``stage == 0`` per particle."""
        return self.stage == 0

    @property
    def assembly_mode(self) -> np.ndarray:
        """Index of the chosen assembly mode, NaN = none, ``(n,)`` float64."""
        return self.records[:, 2]

    @property
    def eval_us(self) -> np.ndarray:
        """Evaluation time per particle, µs (not reproducible), ``(n,)``."""
        return self.records[:, 3]

    @property
    def objectives(self) -> np.ndarray:
        """Normalized objectives (to minimize), ``(n, n_objectives)``."""
        k = self.model.n_objectives
        return self.records[:, _FIXED : _FIXED + k]

    @property
    def physical(self) -> np.ndarray:
        """Physical objective values (SI units, NaN = not reached), ``(n, n_objectives)``."""
        k = self.model.n_objectives
        return self.records[:, _FIXED + k : _FIXED + 2 * k]

    @property
    def constraints(self) -> np.ndarray:
        """Raw constraint values (≤ 0 feasible, NaN = not reached), ``(n, n_constraints)``."""
        return self.records[:, _FIXED + 2 * self.model.n_objectives :]

    @property
    def objective_names(self) -> tuple[str, ...]:
        """Column names of :attr:`objectives` and :attr:`physical`."""
        return self.model.objective_names

    @property
    def constraint_names(self) -> tuple[str, ...]:
        """Column names of :attr:`constraints`."""
        return self.model.constraint_names

    def to_json(self) -> str:
        """The particles as the JSON array of ``prfit eval --json`` (docs/interfaces.md §3)."""
        return _native.records_json(self.model._record_json, self.records)

    def to_dicts(self) -> list[dict[str, Any]]:
        """The particles as ``prfit eval --json`` objects (docs/interfaces.md §3; ``null`` → ``None``)."""
        return json.loads(self.to_json())


ModelLike = Union[str, Model]


class PendingResult:
    """A batch sent by :meth:`Client.submit`; :meth:`result` returns its :class:`Result`."""

    def __init__(self, model: Model, native: Any):
        self._model = model
        self._native = native
        self._result: Result | None = None

    @property
    def batch_id(self) -> int:
        """The ``batch_id`` of the request (echoed by its response)."""
        return self._native.batch_id

    def done(self) -> bool:
        """Whether the result is here (collects it if it has arrived; never blocks)."""
        return self._collect(0.0)

    def result(self, timeout: float | None = None) -> Result:
        """The records, waiting up to ``timeout`` s (``None``: until the request's deadline).

        Raises :class:`prfit.DeadlineExceeded` (a ``TimeoutError``) if they do not arrive in time
        (with ``timeout``, the request stays in flight: call again) or if the server cancelled
        the batch; the other errors of :meth:`Client.evaluate` likewise. Repeated calls return
        the same :class:`Result`.
        """
        if not self._collect(timeout):
            raise DeadlineExceeded(f"batch {self.batch_id}: no result within {timeout} s")
        assert self._result is not None
        return self._result

    def _collect(self, timeout: float | None) -> bool:
        if self._result is None:
            got = self._native.result(timeout)
            if got is None:
                return False
            records, batch_id, compute_ns = got
            self._result = Result(self._model, records.reshape(-1, self._model.record_width), batch_id, compute_ns)
        return True

    def __repr__(self) -> str:
        state = "done" if self._result is not None else "in flight"
        return f"PendingResult(batch_id={self.batch_id}, {state})"


class Client:
    """Connection to one ``prfit-server`` (docs/model.md §9.5).

    ``service`` is the service prefix (default: ``$PRFIT_SERVICE``, else ``prfit``); ``deadline``
    bounds every call in seconds (docs/model.md §9.4); the constructor waits up to ``connect_timeout`` s
    (default ``min(deadline, 30)``) for the server. Calls release the GIL while they wait. One
    client may be shared by threads (calls are serialized); use one client per thread to have
    requests in flight concurrently. Pickling a client reconnects by service name (for
    multiprocessing workers); a client inherited through ``fork()`` is unusable in the child.
    """

    def __init__(
        self,
        service: str | None = None,
        deadline: float = _native.DEFAULT_DEADLINE_S,
        *,
        connect_timeout: float | None = None,
    ):
        if service is None:
            service = os.environ.get(_native.SERVICE_ENV, "").strip() or _native.DEFAULT_SERVICE
        if connect_timeout is None:
            connect_timeout = min(float(deadline), 30.0)
        self._connect_timeout = connect_timeout
        self._native = _native.NativeClient(service, float(deadline), float(connect_timeout))
        self._models: dict[tuple[str, str, str], Model] = {}
        self._ids: dict[int, Model] = {}
        _LIVE_CLIENTS.add(self)

    # -- connection ------------------------------------------------------------------------------

    @property
    def service(self) -> str:
        """Service prefix of the server."""
        return self._native.service

    @property
    def deadline(self) -> float:
        """Per-call deadline, s."""
        return self._native.deadline

    @deadline.setter
    def deadline(self, seconds: float) -> None:
        self._native.deadline = float(seconds)

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._native.closed

    @property
    def discarded_responses(self) -> int:
        """Responses discarded because they answered another request, typically one of an earlier
        client that held the same connection slot (schema/README.md §6); 0 after :meth:`close`."""
        return self._native.discarded_responses

    def close(self) -> None:
        """Releases the connection; further calls raise :class:`prfit.InvalidInput`."""
        self._native.close()

    def __enter__(self) -> Client:  # noqa: PYI034
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Client(service={self.service!r}, deadline={self.deadline!r})"

    def __reduce__(self):
        return (_reconnect, (self.service, self.deadline, self._connect_timeout))

    def __deepcopy__(self, memo: dict) -> Client:
        # A connection is a process resource: copies of objects holding a client share it.
        return self

    # -- control plane ---------------------------------------------------------------------------

    def control(self, command: Mapping[str, Any]) -> dict[str, Any]:
        """Sends a raw control command (``{"cmd": ..., ...}``, schema/README.md §5); returns the reply."""
        return json.loads(self._native.control(json.dumps(dict(command))))

    def ping(self) -> dict[str, Any]:
        """``ping``: ``time_unix_ns``, ``protocol_version``."""
        return self.control({"cmd": "ping"})

    def server_info(self) -> dict[str, Any]:
        """``server_info``: versions, service, threads, limits, pid."""
        return self.control({"cmd": "server_info"})

    def stats(self, reset: bool = False) -> dict[str, Any]:
        """``stats``: batch/particle counters per status and stage (optionally reset afterwards)."""
        return self.control({"cmd": "stats", "reset": bool(reset)})

    def list_structures(self) -> list[str]:
        """Structure names/patterns the server accepts (``"null:<d>"`` = any d)."""
        return list(self.control({"cmd": "list_structures"})["structures"])

    def load_model(self, structure: str, task: str = "hrc", options: Mapping[str, Any] | None = None) -> Model:
        """Loads (or finds in the server cache) the model of ``structure`` on ``task``."""
        opts = dict(options or {})
        key = (structure, task, json.dumps(opts, sort_keys=True))
        model = model_from_reply(structure, task, opts, self._native.load_model(structure, task, key[2]))
        self._models[key] = model
        self._ids[model.model_id] = model
        return model

    def model(self, structure_or_model: ModelLike, task: str = "hrc") -> Model:
        """``structure_or_model`` as a :class:`Model` loaded through this client (cached)."""
        if isinstance(structure_or_model, Model):
            m = structure_or_model
            if self._ids.get(m.model_id) is m:
                return m
            # Loaded by another client (or unpickled): register it with this connection.
            return self.load_model(m.structure, m.task, m.options)
        if not isinstance(structure_or_model, str):
            raise TypeError(f"expected a structure name or a prfit.Model, got {type(structure_or_model)!r}")
        m = self._models.get((structure_or_model, task, "{}"))
        return m if m is not None else self.load_model(structure_or_model, task)

    def layout(self, structure: str, task: str = "hrc", options: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """``prfit layout --json`` object of ``structure`` on ``task`` (docs/interfaces.md §3)."""
        return self.load_model(structure, task, options).layout

    def unload_model(self, model: ModelLike, task: str = "hrc") -> bool:
        """Drops the model from the server cache; returns whether it was loaded."""
        m = self.model(model, task)
        self._ids.pop(m.model_id, None)
        self._models = {k: v for k, v in self._models.items() if v.model_id != m.model_id}
        return self._native.unload_model(m.model_id)

    # -- evaluation ------------------------------------------------------------------------------

    def evaluate(self, model: ModelLike, X: Any, task: str = "hrc") -> Result:
        """Evaluates the particles ``X`` (``n × dim`` array-like of normalized parameters).

        Non-finite rows give stage ``invalid_input`` (45); a wrong number of columns raises
        :class:`prfit.InvalidInput`. ``X`` must not be modified by other threads during the call.
        A batch the server cancelled raises :class:`prfit.DeadlineExceeded` whose ``partial`` holds
        the records of the ``finished`` leading particles.
        """
        m = self.model(model, task)
        x = as_rows(X, m.dim)
        out = np.empty((x.shape[0], m.record_width), dtype=np.float64)
        if x.shape[0] == 0:
            return Result(m, out)
        try:
            batch_id, compute_ns = self._native.evaluate_into(m.model_id, x, out)
        except DeadlineExceeded as e:
            if e.finished is not None:
                e.partial = Result(m, out[: e.finished])
            raise
        return Result(m, out, batch_id, compute_ns)

    def submit(self, model: ModelLike, X: Any, task: str = "hrc") -> PendingResult:
        """Sends the particles ``X`` and returns at once; :meth:`PendingResult.result` collects them.

        Up to two batches are in flight per client (the QoS, schema/README.md §1): while the
        server evaluates one, Python prepares and sends the next. Results are matched to their
        request, never mixed; each request has the client's deadline from submission. A third
        submission before one is collected raises :class:`prfit.InvalidInput`.
        """
        m = self.model(model, task)
        x = as_rows(X, m.dim)
        if x.shape[0] == 0:
            raise InvalidInput("X has no rows")
        return PendingResult(m, _native.submit(self._native, m.model_id, x))

    def evaluate_into(self, model: ModelLike, X: Any, out: np.ndarray, task: str = "hrc") -> BatchInfo:
        """Evaluates ``X`` into the caller's ``out`` (``n × record_width`` C-contiguous float64).

        A batch the server cancelled raises :class:`prfit.DeadlineExceeded`; the first ``finished``
        rows of ``out`` then hold the records of the particles that were evaluated.
        """
        m = self.model(model, task)
        x = as_rows(X, m.dim)
        n = x.shape[0]
        if not isinstance(out, np.ndarray) or out.dtype != np.float64 or out.shape != (n, m.record_width):
            shape = getattr(out, "shape", None)
            dtype = getattr(out, "dtype", None)
            raise InvalidInput(f"out must be a float64 array of shape ({n}, {m.record_width}), got {shape} {dtype}")
        if not (out.flags.c_contiguous and out.flags.writeable):
            raise InvalidInput("out must be C-contiguous and writeable")
        if n == 0:
            return BatchInfo(0, 0, 0)
        batch_id, compute_ns = self._native.evaluate_into(m.model_id, x, out)
        return BatchInfo(batch_id, n, compute_ns)

    def evaluate_detail(self, model: ModelLike, params: Sequence[float], task: str = "hrc") -> dict[str, Any]:
        """One particle with per-sample detail (``prfit eval --json --detail`` object)."""
        m = self.model(model, task)
        p = [float(v) for v in np.asarray(params, dtype=np.float64).reshape(-1)]
        if len(p) != m.dim:
            raise InvalidInput(f"{len(p)} parameters, the model has dimension {m.dim}")
        return json.loads(self._native.evaluate_detail(m.model_id, p))


def _reconnect(service: str, deadline: float, connect_timeout: float) -> Client:
    return Client(service, deadline, connect_timeout=connect_timeout)


#: Clients of this process, disowned in children after fork() (their shared-memory ports belong
#: to the parent; a child must connect anew, e.g. through pickling).
_LIVE_CLIENTS: weakref.WeakSet[Client] = weakref.WeakSet()


def _disown_clients_after_fork() -> None:
    for c in list(_LIVE_CLIENTS):
        c._native.forget_after_fork()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_disown_clients_after_fork)
