#!/usr/bin/env python3
"""Adapter overhead: evaluations per second of every optimizer example through its adapter
against raw ``Client.evaluate`` on the same batches (docs/interfaces.md §6).

Each example's ``optimize`` runs on a :class:`prfit.Problem` whose evaluator passes every batch
on to the client and keeps a copy of it; the same batches are then evaluated again with
``Client.evaluate`` alone. "adapter" is evaluations per second of the whole optimizer run
(optimizer, adapter and evaluation), "raw" evaluations per second of the replay, "outside" the
share of the run spent outside ``Client.evaluate`` (the optimizer's own work and the adapter). Needs the
installed ``prfit`` wheel and the optimizer libraries, and a server: a running one
(``--service``) or one this script starts (``--spawn PATH/TO/prfit-server``)::

    python client/python/bench/bench_adapters.py --spawn target/release/prfit-server --threads 2
    python client/python/bench/bench_adapters.py --spawn target/release/prfit-server --structure null:13
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import os
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import prfit

EXAMPLES_DIR = Path(__file__).resolve().parents[1] / "examples"
#: Example → the library it optimizes with (imported before the clock starts: the adapters
#: import their library on first use).
LIBRARIES = {
    "pymoo": "pymoo.algorithms.moo.nsga2",
    "pygmo": "pygmo",
    "optuna": "optuna",
    "nevergrad": "nevergrad",
    "scipy_de": "scipy.optimize",
    "cma": "cma",
    "pyswarms": "pyswarms",
}


class Recorder:
    """An evaluator passing batches on to a client and keeping a copy of each."""

    def __init__(self, client: prfit.Client):
        self.client = client
        self.batches: list[np.ndarray] = []
        #: Time spent in ``Client.evaluate``, s.
        self.seconds = 0.0

    def load_model(self, structure: str, task: str = "hrc") -> prfit.Model:
        return self.client.load_model(structure, task)

    def evaluate(self, model: prfit.Model, X: Any) -> prfit.Result:
        self.batches.append(np.array(X, dtype=np.float64))
        t = time.perf_counter()
        r = self.client.evaluate(model, X)
        self.seconds += time.perf_counter() - t
        return r


def load_example(name: str) -> Any:
    """The example module ``examples/<name>.py`` (under a name of its own)."""
    if str(EXAMPLES_DIR) not in sys.path:
        sys.path.append(str(EXAMPLES_DIR))
    spec = importlib.util.spec_from_file_location(f"prfit_example_{name}", EXAMPLES_DIR / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def measure(client: prfit.Client, name: str, structure: str, budget: int, seed: int) -> dict[str, Any]:
    example = load_example(name)
    importlib.import_module(LIBRARIES[name])
    recorder = Recorder(client)
    problem = prfit.Problem(recorder, structure, **example.PROBLEM)
    t = time.perf_counter()
    example.optimize(problem, budget, seed)
    adapter_s = time.perf_counter() - t
    raw_s = 0.0
    for X in recorder.batches:
        t = time.perf_counter()
        client.evaluate(problem.model, X)
        raw_s += time.perf_counter() - t
    n = problem.n_evaluations
    return {
        "optimizer": name,
        "evaluations": n,
        "batches": problem.n_batches,
        "adapter_evals_per_s": n / adapter_s,
        "raw_evals_per_s": n / raw_s,
        "overhead_percent": 100.0 * (adapter_s - raw_s) / raw_s,
        "outside_evaluate_percent": 100.0 * (adapter_s - recorder.seconds) / adapter_s,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--service", default=None, help="service of a running server (default: $PRFIT_SERVICE or prfit)")
    p.add_argument("--spawn", metavar="SERVER_BIN", default=None, help="start this prfit-server on a unique service")
    p.add_argument("--threads", type=int, default=2, help="evaluation threads of a spawned server (default 2)")
    p.add_argument("--structure", default="6-RUS:G6P4", help="structure (default 6-RUS:G6P4; null:<d> needs --spawn)")
    p.add_argument("--budget", type=int, default=480, help="evaluations per optimizer (default 480)")
    p.add_argument("--seed", type=int, default=1, help="seed (default 1)")
    p.add_argument("--optimizers", default=",".join(LIBRARIES), help="comma-separated examples (default: all)")
    p.add_argument("--json", action="store_true", help="print one JSON object per optimizer instead of a table")
    a = p.parse_args(argv)

    server = None
    service = a.service
    if a.spawn:
        service = f"prfit-bench-adapters-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        server = subprocess.Popen(
            [a.spawn, "--service", service, "--threads", str(a.threads), "--null-model"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    try:
        with prfit.Client(service, deadline=900.0, connect_timeout=30.0) as client:
            if not a.json:
                print(f"{a.structure}, budget {a.budget}, server {client.server_info().get('threads')} threads")
                print(
                    f"{'optimizer':<10} {'evals':>6} {'batches':>7} {'adapter/s':>10} {'raw/s':>10} {'overhead':>9} {'outside':>8}"
                )
            for name in a.optimizers.split(","):
                row = measure(client, name, a.structure, a.budget, a.seed)
                if a.json:
                    print(json.dumps(row))
                else:
                    print(
                        f"{name:<10} {row['evaluations']:>6} {row['batches']:>7} {row['adapter_evals_per_s']:>10.1f} "
                        f"{row['raw_evals_per_s']:>10.1f} {row['overhead_percent']:>8.1f}% "
                        f"{row['outside_evaluate_percent']:>7.1f}%"
                    )
    finally:
        if server is not None:
            server.terminate()
            server.wait(timeout=10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
