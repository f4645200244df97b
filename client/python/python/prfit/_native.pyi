"""Type stub of the extension module ``prfit._native`` (client/python/src/lib.rs).

Use the wrappers in :mod:`prfit` (``prfit.Client``); this module is their backend.
"""

import numpy as np
import numpy.typing as npt

#: Stage names by code (docs/model.md §5.2).
STAGE_NAMES: tuple[str, ...]
#: Wire protocol version (schema/README.md §7).
PROTOCOL_VERSION: int
#: iceoryx2 version of the transport.
ICEORYX2_VERSION: str
#: Default service prefix (``"prfit"``).
DEFAULT_SERVICE: str
#: Environment variable with the service prefix (``"PRFIT_SERVICE"``).
SERVICE_ENV: str
#: Default per-call deadline, s (600).
DEFAULT_DEADLINE_S: float
__version__: str

class NativeClient:
    """Connection to one prfit-server; calls release the GIL and are serialized by a mutex."""

    def __init__(
        self, service: str | None = None, deadline: float = 600.0, connect_timeout: float | None = None
    ) -> None: ...
    @property
    def service(self) -> str: ...
    @property
    def deadline(self) -> float: ...
    @deadline.setter
    def deadline(self, deadline: float) -> None: ...
    @property
    def closed(self) -> bool: ...
    @property
    def discarded_responses(self) -> int:
        """Responses discarded because they answered another request (schema/README.md §6)."""
    def close(self) -> None: ...
    def forget_after_fork(self) -> None:
        """Disowns the connection in a forked child (leaks, never drops, the parent's ports)."""
    def control(self, command: str) -> str:
        """JSON command text → JSON reply text; a failed command raises."""
    def load_model(self, structure: str, task: str, options: str) -> tuple[int, str, int, str, str]:
        """→ ``(model_id, description, dim, record_json, layout_json)``."""
    def unload_model(self, model_id: int) -> bool: ...
    def evaluate_detail(self, model_id: int, params: list[float]) -> str: ...
    def evaluate_into(self, model_id: int, x: npt.NDArray[np.float64], out: npt.NDArray[np.float64]) -> tuple[int, int]:
        """``x`` (n × d) and ``out`` (n × record_width): C-contiguous float64; → ``(batch_id, compute_ns)``."""

def records_json(record: str, records: npt.NDArray[np.float64]) -> str:
    """Records (n × width) → JSON array of ``prfit eval --json`` objects."""

class NativeLocal:
    """A model compiled in this process with its rayon pool (``prfit.LocalEvaluator``); calls
    release the GIL."""

    def __init__(self, structure: str, task: str = "hrc", options: str = "{}", threads: int | None = None) -> None: ...
    @property
    def threads(self) -> int: ...
    def info(self) -> tuple[int, str, int, str, str]:
        """→ ``(model_id, description, dim, record_json, layout_json)`` as ``load_model``."""
    def evaluate_into(self, x: npt.NDArray[np.float64], out: npt.NDArray[np.float64]) -> int:
        """``x`` (n × d) and ``out`` (n × record_width): C-contiguous float64; → wall time, ns."""

def run_cli(program: str, args: list[str]) -> int:
    """Runs the ``prfit`` command line ``args`` (``program``: the command's path); → exit status."""

def run_server(args: list[str]) -> int:
    """Runs the ``prfit-server`` command line ``args`` until SIGINT/SIGTERM; → exit status."""

def synth_structures(flags: list[str]) -> list[str]:
    """The structures ``prfit synth FLAGS`` runs, in list order; bad flags raise ``InvalidInput``."""
