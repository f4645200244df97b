"""prfit: Python client of the prfit evaluation server (docs/model.md §9.5, docs/interfaces.md §4).

The package is a wheel built from the workspace's Rust client (iceoryx2 shared memory)::

    import numpy as np, prfit

    with prfit.Client() as client:              # service: $PRFIT_SERVICE or "prfit"
        model = client.load_model("null:17")    # or e.g. "6-RUS:G6P4" on task "hrc"
        result = client.evaluate(model, np.random.rand(64, model.dim))
        print(result.fval, result.stage_names[:3])

:class:`prfit.Problem` is the optimization problem of one model (bounds, names, what to minimize,
which constraints, evaluation counters); the optimizer adapters built on it (pymoo, pygmo, Optuna,
nevergrad, SciPy, cma, pyswarms) are in :mod:`prfit.adapters`; they evaluate through a client or an
evaluator. Without a server, :class:`prfit.LocalEvaluator` evaluates in this process (same
results); :mod:`prfit.ray` spreads evaluation and ``prfit synth`` over a Ray cluster.
"""

from . import _native
from ._client import STAGE_NAMES, BatchInfo, Client, Model, PendingResult, Result, as_rows, stage_name
from ._errors import (
    DeadlineExceeded,
    InvalidInput,
    IpcError,
    ModelError,
    PrfitError,
    ProtocolError,
    ServerError,
    ServerUnavailable,
)
from ._local import LocalEvaluator
from .problem import Evaluation, Problem

__version__: str = _native.__version__
#: Wire protocol version of this client (schema/README.md §7).
PROTOCOL_VERSION: int = _native.PROTOCOL_VERSION
#: iceoryx2 version the client was built with (must equal the server's).
ICEORYX2_VERSION: str = _native.ICEORYX2_VERSION

__all__ = [
    "ICEORYX2_VERSION",
    "PROTOCOL_VERSION",
    "STAGE_NAMES",
    "BatchInfo",
    "Client",
    "DeadlineExceeded",
    "Evaluation",
    "InvalidInput",
    "IpcError",
    "LocalEvaluator",
    "Model",
    "ModelError",
    "PendingResult",
    "PrfitError",
    "Problem",
    "ProtocolError",
    "Result",
    "ServerError",
    "ServerUnavailable",
    "__version__",
    "as_rows",
    "stage_name",
]
