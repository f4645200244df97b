"""prfit: Python client of the prfit evaluation server (docs/model.md §9.5, docs/interfaces.md §4).

The package is a wheel built from the workspace's Rust client (iceoryx2 shared memory)::

    import numpy as np, prfit

    with prfit.Client() as client:              # service: $PRFIT_SERVICE or "prfit"
        model = client.load_model("null:17")    # or e.g. "6-RUS:G6P4" on task "hrc"
        result = client.evaluate(model, np.random.rand(64, model.dim))
        print(result.fval, result.stage_names[:3])

Without a server, :class:`prfit.LocalEvaluator` evaluates in this process (same results);
:mod:`prfit.ray` spreads evaluation and ``prfit synth`` over a Ray cluster. Optimizer adapters
(pymoo, pygmo, Optuna) are in :mod:`prfit.adapters`; they take a client or an evaluator.
"""

from . import _native
from ._client import STAGE_NAMES, BatchInfo, Client, Model, Result, as_rows, stage_name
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
    "InvalidInput",
    "IpcError",
    "LocalEvaluator",
    "Model",
    "ModelError",
    "PrfitError",
    "ProtocolError",
    "Result",
    "ServerError",
    "ServerUnavailable",
    "__version__",
    "as_rows",
    "stage_name",
]
