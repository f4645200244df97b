"""Pipelined requests: ``Client.submit`` returns a ``PendingResult`` at once; two batches are in
flight per client and each result is its own (schema/README.md §6), equal bit for bit to a
blocking ``Client.evaluate`` of the same X."""

from __future__ import annotations

import time

import numpy as np
import prfit
import pytest


@pytest.fixture(scope="module")
def slow3(client) -> prfit.Model:
    """``null:3`` at 2 ms per particle: a batch is still computing when the next one arrives."""
    return client.load_model("null:3", options={"sleep_us": 2000})


def rows(seed: int, n: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, size=(n, 3))


def assert_same_records(got: prfit.Result, want: prfit.Result) -> None:
    keep = [k for k in range(got.records.shape[1]) if k != 3]  # all but eval_us
    assert got.records.shape == want.records.shape
    assert np.array_equal(got.records[:, keep].view(np.uint64), want.records[:, keep].view(np.uint64))


def test_two_batches_in_flight_get_their_own_records(client, slow3):
    xa, xb = rows(1, 40), rows(2, 7)
    pa = client.submit(slow3, xa)
    pb = client.submit(slow3, xb)
    assert pa.batch_id != pb.batch_id
    with pytest.raises(prfit.InvalidInput, match="in flight"):
        client.submit(slow3, xb)

    # The second first: it waits behind the first (80 ms of compute), so a short timeout expires
    # and leaves it in flight.
    with pytest.raises(prfit.DeadlineExceeded):
        pb.result(timeout=0.001)
    rb = pb.result(timeout=20)
    assert pb.done() and rb.records.shape == (7, slow3.record_width)
    ra = pa.result()
    assert ra is pa.result(), "the same Result on repeated calls"

    assert_same_records(ra, client.evaluate(slow3, xa))
    assert_same_records(rb, client.evaluate(slow3, xb))
    assert np.array_equal(ra.fval, np.sum(xa * xa, axis=1))


def test_submit_rejects_bad_input(client, slow3):
    with pytest.raises(prfit.InvalidInput):
        client.submit(slow3, np.zeros((2, 4)))
    with pytest.raises(prfit.InvalidInput):
        client.submit(slow3, np.zeros((0, 3)))
    # Nothing was left in flight: two more fit.
    p, q = client.submit(slow3, rows(3, 1)), client.submit(slow3, rows(4, 1))
    assert p.result().records.shape[0] == q.result().records.shape[0] == 1


def test_pipelining_overlaps_client_work_with_server_compute(client, slow3):
    """Two batches in flight hide the client's own work between batches behind the server's
    compute; the gain is printed (``-s``), not asserted (timings vary)."""
    batches = [rows(10 + k, 8) for k in range(8)]  # 8 × 16 ms of compute
    work = 0.010  # s of client-side work per batch (an optimizer step)

    t = time.perf_counter()
    sequential = []
    for x in batches:
        sequential.append(client.evaluate(slow3, x))
        time.sleep(work)
    t_seq = time.perf_counter() - t

    t = time.perf_counter()
    pipelined, pending = [], client.submit(slow3, batches[0])
    for x in batches[1:]:
        nxt = client.submit(slow3, x)
        pipelined.append(pending.result())
        time.sleep(work)
        pending = nxt
    pipelined.append(pending.result())
    t_pipe = time.perf_counter() - t

    for a, b in zip(pipelined, sequential):
        assert_same_records(a, b)
    print(f"\npipelining: sequential {t_seq * 1e3:.1f} ms, two in flight {t_pipe * 1e3:.1f} ms, gain {t_seq / t_pipe:.2f}x")
