"""`prfit.ray` on a two-node Ray cluster on this machine (`ray.cluster_utils.Cluster`;
docs/interfaces.md §6): `RayEvaluator` == `LocalEvaluator` == the server on the same X, a dead
actor's chunk evaluated again, and `python -m prfit.ray synth` equal to the local `prfit synth`
byte for byte, also when a worker node is removed mid-run."""

from __future__ import annotations

import filecmp
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import prfit
import pytest
import ray
from conftest import wait_for
from prfit.adapters import PygmoUDP
from prfit.ray import RayEvaluator, chunk_bounds
from ray.cluster_utils import Cluster
from test_local import bits, mixed_particles, wheel_command

#: Object store per node, bytes (small: the machine is shared).
STORE = 80 * 1024 * 1024
#: The distributed run: 3 structures at a small budget, in-process evaluation.
SYNTH_FLAGS = [
    "--structures", "6-RUS:G6P4,6-RUS:G8P4,6-RRRS:G6P4",
    "--particles", "24",
    "--iterations", "6",
    "--seed", "5",
    "--in-process",
]


@pytest.fixture(scope="module")
def cluster():
    """A head without CPUs (the driver's node) and two worker nodes of one CPU each."""
    c = Cluster(
        initialize_head=True,
        head_node_args={"num_cpus": 0, "object_store_memory": STORE, "include_dashboard": False},
    )
    workers = [c.add_node(num_cpus=1, object_store_memory=STORE) for _ in range(2)]
    c.wait_for_nodes()
    ray.init(address=c.address, log_to_driver=False)
    c.workers = workers
    yield c
    ray.shutdown()
    c.shutdown()


def test_chunks_are_proportional_and_cover_the_batch():
    assert chunk_bounds(10, [1, 1]) == [(0, 5), (5, 10)]
    assert chunk_bounds(10, [3, 1]) == [(0, 8), (8, 10)]
    assert chunk_bounds(2, [1, 1, 1]) == [(0, 1), (1, 2), (2, 2)]
    b = chunk_bounds(1001, [7, 5, 3])
    assert b[0][0] == 0 and b[-1][1] == 1001 and all(p[1] == q[0] for p, q in zip(b, b[1:]))


def test_ray_evaluator_equals_local_and_server(cluster, client):
    structure = "6-RUS:G6P4"
    with RayEvaluator(structure) as ev:
        assert ev.actors == 2 and ev.threads == 2
        x = mixed_particles(ev.model(), n=61)
        got = ev.evaluate(x)
        local = prfit.LocalEvaluator(structure).evaluate(x)
        served = client.evaluate(client.load_model(structure), x)
        assert isinstance(got, prfit.Result) and got.model.model_id == served.model.model_id
        np.testing.assert_array_equal(bits(got.records), bits(local.records))
        np.testing.assert_array_equal(bits(got.records), bits(served.records))
        # The adapters take it as their evaluator (the Client methods they call).
        f = PygmoUDP(ev, structure).batch_fitness(x.ravel())
        np.testing.assert_array_equal(f, PygmoUDP(client, structure).batch_fitness(x.ravel()))
        with pytest.raises(prfit.InvalidInput):
            ev.evaluate(np.zeros((3, ev.model().dim + 2)))
        with pytest.raises(prfit.InvalidInput):
            ev.model("6-RUS:G8P4")
    with pytest.raises(prfit.ModelError):
        RayEvaluator("6-XYZ:G1P1")


def test_a_dead_actors_chunk_is_evaluated_again(cluster):
    structure = "6-RUS:G8P4"
    with RayEvaluator(structure) as ev:
        x = mixed_particles(ev.model(), n=40, seed=3)
        want = prfit.LocalEvaluator(structure).evaluate(x)
        dead = ev._slots[0]
        ray.kill(dead.handle, no_restart=True)
        got = ev.evaluate(x)
        np.testing.assert_array_equal(bits(got.records), bits(want.records))
        assert dead not in ev._slots and ev.actors == 2, "replaced on the node it left free"


# ------------------------------------------------------------------------------------------------
# python -m prfit.ray synth
# ------------------------------------------------------------------------------------------------

#: summary.json entries that are times (they differ between any two runs).
TIMES = {"wall_s", "eval_cpu_time_s"}


def without_wall_times(v):
    if isinstance(v, dict):
        return {k: without_wall_times(x) for k, x in v.items() if k not in TIMES}
    if isinstance(v, list):
        return [without_wall_times(x) for x in v]
    return v


def assert_same_results(got: Path, want: Path) -> None:
    """CSV, Parquet and SVG byte for byte, summary.json apart from wall times."""
    compared = 0
    for f in sorted(want.rglob("*")):
        if f.suffix not in (".csv", ".parquet", ".svg"):
            continue
        g = got / f.relative_to(want)
        assert g.is_file(), f"{g} missing"
        assert filecmp.cmp(f, g, shallow=False), f"{f.relative_to(want)} differs"
        compared += 1
    assert compared >= 6, f"only {compared} result files"
    s_want = json.loads((want / "summary.json").read_text())
    s_got = json.loads((got / "summary.json").read_text())
    assert without_wall_times(s_got) == without_wall_times(s_want)


@pytest.fixture(scope="module")
def local_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("local") / "results"
    run = subprocess.run([wheel_command("prfit"), "synth", *SYNTH_FLAGS, "--out", str(out)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    return out


def ray_synth(cluster, out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "prfit.ray", "synth", "--address", cluster.address, *SYNTH_FLAGS, "--out", str(out)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_distributed_synth_equals_local(cluster, local_run, tmp_path):
    out = tmp_path / "results"
    proc = ray_synth(cluster, out)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert err.count(" done on node ") == 3, err
    assert_same_results(out, local_run)


def test_distributed_synth_survives_a_lost_node(cluster, local_run, tmp_path):
    out = tmp_path / "results"
    proc = ray_synth(cluster, out)
    lines: list[str] = []
    try:
        # Remove a worker once the tasks run (the driver has announced them).
        assert proc.stderr is not None
        while not any(" tasks on " in ln for ln in lines):
            line = proc.stderr.readline()
            assert line, "".join(lines)
            lines.append(line)
        time.sleep(1.0)
        lost = cluster.workers[1]
        cluster.remove_node(lost)
        _, err = proc.communicate(timeout=300)
        err = "".join(lines) + err
        print(err)  # the driver's progress lines (shown with pytest -rP)
        assert proc.returncode == 0, err
        assert err.count(" done on node ") == 3, err
        assert_same_results(out, local_run)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    # The remaining worker serves on.
    assert wait_for(lambda: sum(1 for n in ray.nodes() if n["Alive"]) == 2, 30, 0.2)


@pytest.mark.parametrize(
    "args",
    [["bogus"], ["synth", "--shard", "1/2"], ["synth", "--structures", "6-XYZ:G1P1"], ["synth", "--particles", "x"]],
)
def test_distributed_synth_usage_errors_exit_2(args):
    run = subprocess.run([sys.executable, "-m", "prfit.ray", *args], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stderr
    assert run.stderr.strip(), "a message on stderr"
