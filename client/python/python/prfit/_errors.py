"""Exceptions of :mod:`prfit` (raised by the extension module as well).

Every exception derives from :class:`PrfitError`; the ones with a natural built-in meaning also
derive from it, so ``except TimeoutError`` / ``except ConnectionError`` / ``except ValueError``
work as expected. ``code`` and ``status`` carry the wire status (``schema/README.md`` §3) when
the server reported one, else ``None``.
"""

from __future__ import annotations

__all__ = [
    "DeadlineExceeded",
    "InvalidInput",
    "IpcError",
    "ModelError",
    "PrfitError",
    "ProtocolError",
    "ServerError",
    "ServerUnavailable",
]


class PrfitError(Exception):
    """Base class of every error of the prfit client."""

    def __init__(self, message: str = "", code: int | None = None, status: str | None = None):
        super().__init__(message)
        self.message = message
        self.code = code
        self.status = status


class DeadlineExceeded(PrfitError, TimeoutError):
    """No response within the deadline (the request was abandoned), the server received the batch
    only after its deadline (``deadline_expired``), or it stopped the batch when the deadline passed
    during compute (``cancelled``, schema/README.md §3).

    ``finished`` is ``None`` unless the batch was cancelled; then it is the number of leading
    particles that were evaluated: ``Client.evaluate_into`` wrote their records to the first
    ``finished`` rows of ``out``, and ``partial`` is a :class:`prfit.Result` of those records when
    the exception comes from ``Client.evaluate`` (else ``None``).
    """

    def __init__(
        self, message: str = "", code: int | None = None, status: str | None = None, finished: int | None = None
    ):
        super().__init__(message, code, status)
        self.finished = finished
        self.partial = None


class ServerUnavailable(PrfitError, ConnectionError):
    """No server on the service (not started, killed, shutting down, or gone mid-request)."""


class InvalidInput(PrfitError, ValueError):
    """Bad arguments: array shapes, dimension mismatch, oversized batch, closed client."""


class ServerError(PrfitError):
    """The server rejected a batch or a control command (``code``/``status`` say why)."""


class ModelError(ServerError):
    """``load_model`` failed: unknown structure, invalid task or options (``model_error``)."""


class ProtocolError(PrfitError):
    """The server's response violates the wire protocol."""


class IpcError(PrfitError):
    """An iceoryx2 operation failed (shared memory, ports)."""
