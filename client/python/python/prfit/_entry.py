"""The wheel's commands ``prfit`` and ``prfit-server`` (docs/interfaces.md §6).

Console scripts (``[project.scripts]`` of pyproject.toml) that run the native command lines in the
extension module, so that ``pip install prfit`` equips a node with both. They behave like the
cargo-built binaries: same stdout, stderr and exit status; the commands install their own signal
handlers (``prfit synth``: Ctrl-C ends the run after the iteration in progress, exit 130; the
server: SIGINT/SIGTERM stop it gracefully), and every other command ends on SIGINT as a native
process does (Python's KeyboardInterrupt handler is removed first: the GIL is released while the
command runs, so Python could not act on it).
"""

from __future__ import annotations

import os
import signal
import sys

from . import _native

__all__ = ["prfit", "prfit_server"]


def _native_signals() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def prfit() -> None:
    """``prfit [ARGS...]``: the command-line interface (docs/interfaces.md §2–§5)."""
    _native_signals()
    program = os.path.abspath(sys.argv[0]) if sys.argv and sys.argv[0] else "prfit"
    sys.exit(_native.run_cli(program, sys.argv))


def prfit_server() -> None:
    """``prfit-server [ARGS...]``: the evaluation server (docs/interfaces.md §4)."""
    _native_signals()
    sys.exit(_native.run_server(sys.argv))
