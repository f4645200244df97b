#!/usr/bin/env python3
"""Per-batch time of ``prfit.ray.RayEvaluator`` against ``prfit.LocalEvaluator`` (docs/interfaces.md
§6) on a Ray cluster of ``--nodes`` worker nodes of one CPU each, started on this machine
(``ray.cluster_utils.Cluster``), for batches of 64 and 1024 valid-and-random particles::

    python client/python/bench/bench_ray.py --nodes 2 --repeat 5
    python client/python/bench/bench_ray.py --nodes 2 --synth --structures 6-RUS:G6P4,6-RUS:G8P4

With ``--synth`` it times ``python -m prfit.ray synth`` of the ``--structures`` (24 particles × 6
iterations, in-process evaluation) on the cluster instead. Otherwise it prints the median wall time per batch of each evaluator, ms, and the difference (the Ray overhead:
object store, actor calls, the split and the reassembly) against a local pool with as many threads
as the actors have together.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import prfit
import ray
from prfit.ray import RayEvaluator
from ray.cluster_utils import Cluster


def median_ms(evaluate, x: np.ndarray, repeat: int) -> float:
    evaluate(x)  # warm-up
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        evaluate(x)
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1e3


def synth(address: str, structures: str, nodes: int) -> None:
    flags = ["--structures", structures, "--particles", "24", "--iterations", "6", "--in-process"]
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "prfit.ray", "synth", "--address", address, *flags, "--out", f"{tmp}/out"],
            check=True,
            stdout=subprocess.DEVNULL,
        )
        wall = time.perf_counter() - t
    print(f"prfit.ray synth of {len(structures.split(','))} structures on {nodes} worker nodes: {wall:.1f} s")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--structure", default="6-RUS:G6P4")
    p.add_argument("--nodes", type=int, default=2)
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--synth", action="store_true", help="time the distributed prfit synth")
    p.add_argument("--structures", default="6-RUS:G6P4,6-RUS:G8P4,6-RRRS:G6P4,6-RUS:G2P4")
    a = p.parse_args()
    store = 80 * 1024 * 1024
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0, "object_store_memory": store})
    for _ in range(a.nodes):
        cluster.add_node(num_cpus=1, object_store_memory=store)
    cluster.wait_for_nodes()
    ray.init(address=cluster.address, log_to_driver=False)
    try:
        if a.synth:
            synth(cluster.address, a.structures, a.nodes)
            return
        local = prfit.LocalEvaluator(a.structure, threads=a.nodes)
        m = local.model()
        rng = np.random.default_rng(0)
        with RayEvaluator(a.structure) as remote:
            for n in (64, 1024):
                x = rng.uniform(m.lower, m.upper, size=(n, m.dim))
                t_local = median_ms(local.evaluate, x, a.repeat)
                t_ray = median_ms(remote.evaluate, x, a.repeat)
                print(
                    f"{n:5d} particles: local {t_local:8.1f} ms ({a.nodes} threads), "
                    f"ray {t_ray:8.1f} ms ({remote.actors} actors), overhead {t_ray - t_local:+8.1f} ms"
                )
    finally:
        ray.shutdown()
        cluster.shutdown()


if __name__ == "__main__":
    main()
