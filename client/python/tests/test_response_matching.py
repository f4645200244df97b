"""Responses are matched to their request (schema/README.md §6), with Python client processes.

A client process killed (SIGKILL, SIGTERM) or timed out while the server computes its batch leaves
a pending response behind, which iceoryx2 delivers to the next client taking the same connection
slot. The next client process must discard it and return exactly its own records: equal bit for bit
(except ``eval_us``) to those a client of the test process gets once nothing is pending any more.
Real structure ``6-RUS:G6P4`` only (no ``null:`` model, so no ``--null-model`` needed).
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import prfit
import pytest
from conftest import REPO

STRUCTURE = "6-RUS:G6P4"
#: Particles of the abandoned batch (valid ones, slow) and of the next client's batch.
ORPHAN_PARTICLES, OWN_PARTICLES = 256, 64
#: Pause between "about to send" and killing the first client: its request is on its way, s.
SEND_GRACE = 0.4

#: The first client: loads the model, creates the ready file, sends one long batch.
FIRST = """
import sys, pathlib, numpy as np, prfit
service, x_path, ready, deadline = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
with prfit.Client(service, deadline) as c:
    model = c.load_model("6-RUS:G6P4")
    x = np.load(x_path)
    pathlib.Path(ready).touch()
    try:
        c.evaluate(model, x)
    except prfit.DeadlineExceeded as e:
        print(f"deadline exceeded: {e}", file=sys.stderr)
        sys.exit(3)
"""

#: The next client: evaluates its particles, saves the records, prints its discarded count.
NEXT = """
import sys, numpy as np, prfit
service, x_path, out_path = sys.argv[1], sys.argv[2], sys.argv[3]
with prfit.Client(service, 120.0) as c:
    r = c.evaluate(c.load_model("6-RUS:G6P4"), np.load(x_path))
    np.save(out_path, r.records)
    print(c.discarded_responses)
"""


def valid_particles() -> np.ndarray:
    """The valid particles of 6-RUS:G6P4 from the shared test data (``server/core/src/fixtures/valid.rs``)."""
    text = (REPO / "server" / "core" / "src" / "fixtures" / "valid.rs").read_text()
    start = text.index(f'structure: "{STRUCTURE}"')
    block = text[start : text.index("ValidSet {", start)]
    rows = [
        [float(v) for v in re.findall(r"-?\d+\.\d+(?:e-?\d+)?", body)]
        for body in re.findall(r"&\[([^\[\]]+)\]", block)
    ]
    assert rows and len({len(r) for r in rows}) == 1, "valid particles of 6-RUS:G6P4"
    return np.array(rows)


def cycled(rows: np.ndarray, n: int) -> np.ndarray:
    return rows[np.arange(n) % len(rows)]


def own_particles() -> np.ndarray:
    """The valid particles perturbed by ±0.05 steps: a mix of stages, some invalid."""
    x = cycled(valid_particles(), OWN_PARTICLES)
    i, j = np.indices(x.shape)
    return x + 0.05 * (((i * 7 + j * 3) % 5) - 2)


def without_eval_us(records: np.ndarray) -> np.ndarray:
    return np.delete(records, 3, axis=1).view(np.uint64)


def start_long_batch(server, tmp_path: Path, deadline: float) -> subprocess.Popen:
    """A client process sending ``ORPHAN_PARTICLES`` valid particles; returns once it sends."""
    x = tmp_path / "valid.npy"
    np.save(x, cycled(valid_particles(), ORPHAN_PARTICLES))
    ready = tmp_path / "ready"
    proc = subprocess.Popen(
        [sys.executable, "-c", FIRST, server.service, str(x), str(ready), str(deadline)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    end = time.monotonic() + 60
    while not ready.exists():
        assert proc.poll() is None, f"the first client exited early: {proc.stderr.read().decode()}"
        assert time.monotonic() < end, "the first client did not get ready"
        time.sleep(0.005)
    time.sleep(SEND_GRACE)
    return proc


def next_client_gets_its_own_records(server, tmp_path: Path, orphan_expected: bool = True) -> None:
    x_path, out_path = tmp_path / "own.npy", tmp_path / "records.npy"
    x = own_particles()
    np.save(x_path, x)
    run = subprocess.run(
        [sys.executable, "-c", NEXT, server.service, str(x_path), str(out_path)],
        stdin=subprocess.DEVNULL,
        capture_output=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr.decode()
    discarded = int(run.stdout.decode().split()[-1])
    got = np.load(out_path)
    # Reference: a client of the test process, after the orphan is gone.
    with server.client(deadline=120.0) as c:
        want = c.evaluate(c.load_model(STRUCTURE), x).records
    assert (want[:, 1] != 0).any(), "test data: some particles must be invalid"
    assert got.shape == want.shape
    assert np.array_equal(without_eval_us(got), without_eval_us(want)), "the next client got other records"
    if orphan_expected:
        assert discarded >= 1, "the orphaned response must have reached the next client and been discarded"


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["sigkill", "sigterm"])
def test_orphan_of_a_killed_client_is_discarded(whole_batch_server, tmp_path, sig):
    first = start_long_batch(whole_batch_server, tmp_path, deadline=120.0)
    first.send_signal(sig)
    assert first.wait(timeout=30) == -sig
    first.stderr.close()
    next_client_gets_its_own_records(whole_batch_server, tmp_path)


def test_orphan_of_a_timed_out_client_is_discarded(whole_batch_server, tmp_path):
    first = start_long_batch(whole_batch_server, tmp_path, deadline=0.2)
    _, stderr = first.communicate(timeout=60)
    assert first.returncode == 3, stderr.decode()
    # The server checks the deadline before every particle: it answers the batch `cancelled` at
    # its deadline, about when the client gives up, so the answer is dropped or (if it comes
    # late) discarded by the next client; either way that client gets exactly its own records.
    next_client_gets_its_own_records(whole_batch_server, tmp_path, orphan_expected=False)

