#!/usr/bin/env python3
"""Round-trip latency of the Python client: 64 × 17 batches on the ``null:17`` transport dummy
(docs/model.md §10.3 budget: p50 ≤ 30 µs).

Needs the installed ``prfit`` wheel (``client/python/run_tests.sh`` builds one into its venv) and a
server: either a running one (``--service``, default ``$PRFIT_SERVICE`` or ``prfit``) or one this
script starts and stops (``--spawn PATH/TO/prfit-server``)::

    python client/python/bench/bench_ipc.py --spawn target/release/prfit-server
    python client/python/bench/bench_ipc.py --service prfit --n 20000 --json

Prints the percentiles of ``evaluate_into`` (caller's array, no allocation) and ``evaluate`` (new
``Result`` per call) in µs, and the mean server compute share.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
import uuid

import numpy as np
import prfit


def measure(call, n: int, warmup: int) -> np.ndarray:
    """Round-trip times of ``n`` calls after ``warmup`` unmeasured ones, µs."""
    for _ in range(warmup):
        call()
    us = np.empty(n)
    clock = time.perf_counter_ns
    for i in range(n):
        t = clock()
        call()
        us[i] = (clock() - t) * 1e-3
    return us


def summary(us: np.ndarray) -> dict[str, float]:
    p50, p90, p99 = np.percentile(us, [50, 90, 99], method="inverted_cdf")
    return {"p50_us": p50, "p90_us": p90, "p99_us": p99, "max_us": us.max(), "mean_us": us.mean()}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--service", default=None, help="service name of a running server (default: $PRFIT_SERVICE or prfit)"
    )
    p.add_argument(
        "--spawn", metavar="SERVER_BIN", default=None, help="start this prfit-server on a unique service name"
    )
    p.add_argument("--threads", type=int, default=1, help="evaluation threads of a spawned server (default 1)")
    p.add_argument("--n", type=int, default=20_000, help="measured round trips per variant (default 20000)")
    p.add_argument("--warmup", type=int, default=2_000, help="unmeasured round trips first (default 2000)")
    p.add_argument("--batch", type=int, default=64, help="particles per batch (default 64)")
    p.add_argument("--dim", type=int, default=17, help="null-model dimension (default 17)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    a = p.parse_args(argv)

    server = None
    service = a.service
    if a.spawn:
        service = f"prfit-bench-py-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        server = subprocess.Popen(
            [a.spawn, "--service", service, "--threads", str(a.threads), "--null-model"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    try:
        with prfit.Client(service, deadline=60.0, connect_timeout=30.0) as client:
            model = client.load_model(f"null:{a.dim}")
            X = np.random.default_rng(1).uniform(-1.0, 1.0, (a.batch, a.dim))
            out = np.empty((a.batch, model.record_width))
            compute_ns = []

            def into() -> None:
                compute_ns.append(client.evaluate_into(model, X, out).compute_ns)

            us_into = measure(into, a.n, a.warmup)
            us_full = measure(lambda: client.evaluate(model, X), a.n, a.warmup)
            share = float(np.sum(compute_ns[a.warmup :]) * 1e-3 / us_into.sum())
            info = client.server_info()
    finally:
        if server is not None:
            server.send_signal(signal.SIGTERM)
            try:
                server.wait(timeout=10)
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait()

    report = {
        "service": info["service"],
        "server_threads": info["threads"],
        "batch": a.batch,
        "dim": a.dim,
        "round_trips": a.n,
        "evaluate_into": summary(us_into),
        "evaluate": summary(us_full),
        "compute_share": share,
    }
    if a.json:
        print(json.dumps(report))
    else:
        threads = report["server_threads"]
        print(
            f"prfit-server `{report['service']}` ({threads} thread{'' if threads == 1 else 's'}), null:{a.dim}, "
            f"{a.batch} x {a.dim} batch, {a.n} round trips after {a.warmup} warm-up"
        )
        for name in ("evaluate_into", "evaluate"):
            s = report[name]
            print(
                f"  {name:<14} p50 {s['p50_us']:7.1f} us  p90 {s['p90_us']:7.1f} us  "
                f"p99 {s['p99_us']:7.1f} us  max {s['max_us']:8.1f} us"
            )
        print(f"  server compute share (evaluate_into): {100 * share:.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
