"""``python -m prfit.ray synth --address ADDR [prfit synth flags]``: ``prfit synth`` on a Ray
cluster (docs/interfaces.md §6).

The driver resolves the structure list as ``prfit synth`` does and runs one Ray task per
structure: ``prfit synth FLAGS --shard K/N --out <temporary folder>`` with ``N`` = the number of
structures (``--shard`` deals the list out round robin, so shard ``K`` is the ``K``-th structure),
on whichever node has the CPUs. The tasks are submitted most expensive first (the cost per
structure is measured on the driver: the wall time of a fixed sample of particles, in-process), so
the nodes finish together (longest-processing-time-first list scheduling). Each task returns its
results folder as a tar archive through the object store (no shared file system); the driver
writes them to temporary folders and runs ``prfit synth merge --out DIR``, so the results equal
the local ``prfit synth`` with the same flags. A task whose node is lost is run again elsewhere
(Ray's ``max_retries``); the result is unchanged (per-structure seeding). A line on stderr reports
each finished structure.

Own flags: ``--address ADDR`` (``ray.init`` address; default: the running cluster or a local
one), ``--cpus N`` (CPUs a task reserves; default: the smallest node's, so a node runs one
structure at a time), ``--retries N`` (runs of a task after a lost node; default 3).
``--out DIR`` and ``--force`` go to the merge; every other flag goes to each task's
``prfit synth`` (run in a temporary folder of its node; a ``--task`` file given by a relative path
is read on the driver and written at that path there, an absolute one must exist on every node).
"""

from __future__ import annotations

import io
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
import numpy as np
import ray

from .. import _native
from .._errors import PrfitError
from .._local import LocalEvaluator
from . import cpu_nodes

__all__ = ["main", "measured_costs", "prfit_command"]

#: Particles of the cost sample per structure.
COST_SAMPLE = 16


def prfit_command() -> str:
    """The ``prfit`` command of this Python environment (the wheel's console script next to the
    interpreter), else the one on ``PATH``."""
    here = Path(sys.executable).with_name("prfit")
    if here.is_file():
        return str(here)
    found = shutil.which("prfit")
    if found is None:
        raise FileNotFoundError("no `prfit` command next to the Python interpreter or on PATH (pip install prfit)")
    return found


def _task_source(task: str) -> str:
    """``hrc`` or the text of the task file ``task`` (as ``prfit synth --task`` reads it)."""
    return task if task == "hrc" else Path(task).read_text()


def measured_costs(structures: list[str], task: str) -> list[float]:
    """Wall time, s, of evaluating a fixed sample of :data:`COST_SAMPLE` particles (uniform in the
    bounds, seed 0) of each structure in this process on one thread."""
    source = _task_source(task)
    costs = []
    for s in structures:
        ev = LocalEvaluator(s, source, threads=1)
        m = ev.model()
        x = np.random.default_rng(0).uniform(m.lower, m.upper, size=(COST_SAMPLE, m.dim))
        t = time.perf_counter()
        ev.evaluate(x)
        costs.append(time.perf_counter() - t)
    return costs


@ray.remote
def _synth_shard(flags: list[str], files: dict[str, str], k: int, n: int) -> tuple[bytes, str]:
    """Runs shard ``k``/``n`` of ``prfit synth FLAGS`` on this node in a temporary folder that
    holds ``files`` (relative path → text: the task file, as the driver read it); returns the
    results folder as a tar archive and the node's id. A failed run raises with its stderr."""
    with tempfile.TemporaryDirectory(prefix="prfit-shard-") as tmp:
        for rel, text in files.items():
            path = Path(tmp, rel)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
        out = os.path.join(tmp, "out")
        argv = [prfit_command(), "synth", *flags, "--shard", f"{k}/{n}", "--out", out, "--quiet"]
        run = subprocess.run(argv, cwd=tmp, stdin=subprocess.DEVNULL, capture_output=True, text=True)
        if run.returncode != 0:
            raise RuntimeError(f"prfit synth --shard {k}/{n} exited with {run.returncode}: {run.stderr.strip()}")
        buf = io.BytesIO()
        with tarfile.open(fileobj=buf, mode="w") as tar:
            tar.add(out, arcname=".")
        return buf.getvalue(), ray.get_runtime_context().get_node_id()


def _split_flags(argv: list[str]) -> tuple[dict[str, str], list[str], list[str]]:
    """``(own flags, merge flags, synth flags)`` of the command line after ``synth``."""
    own_names = {"--address", "--cpus", "--retries"}
    own: dict[str, str] = {}
    merge: list[str] = []
    synth: list[str] = []
    it = iter(argv)
    for a in it:
        name, eq, value = a.partition("=")
        if name in own_names or name == "--out":
            if not eq:
                value = next(it, None)
                if value is None:
                    raise PrfitError(f"{name} needs a value")
            if name == "--out":
                merge += ["--out", value]
            else:
                own[name] = value
        elif a == "--force":
            merge.append(a)
        elif name == "--shard":
            raise PrfitError("--shard is chosen by the driver (one shard per structure)")
        else:
            synth.append(a)
    return own, merge, synth


def _flag_value(flags: list[str], name: str, default: str) -> str:
    for i, a in enumerate(flags):
        if a == name and i + 1 < len(flags):
            return flags[i + 1]
        if a.startswith(name + "="):
            return a[len(name) + 1 :]
    return default


def _positive(name: str, value: str) -> int:
    try:
        v = int(value)
    except ValueError:
        v = 0
    if v < 1 and not (name == "--retries" and value.strip() == "0"):
        raise PrfitError(f"{name} must be a positive integer, got {value!r}")
    return v


def synth(argv: list[str]) -> int:
    """The ``synth`` subcommand; returns the exit status (that of the merge, or of the first
    failed task)."""
    own, merge_flags, flags = _split_flags(argv)
    structures = _native.synth_structures(flags)
    task = _flag_value(flags, "--task", "hrc")
    costs = measured_costs(structures, task)
    # A task file given by a relative path travels with the tasks (no shared file system) and is
    # written at that path in each task's folder, so the runs record the same task label.
    files: dict[str, str] = {}
    if task != "hrc" and not os.path.isabs(task):
        if ".." in Path(task).parts:
            raise PrfitError(f"--task {task}: give the task file by a path without `..` (or an absolute one on every node)")
        files[task] = _task_source(task)
    if not ray.is_initialized():
        ray.init(address=own.get("--address"), log_to_driver=False)
    nodes = cpu_nodes()
    if not nodes:
        raise PrfitError("the Ray cluster has no alive node with CPUs")
    cpus = _positive("--cpus", own["--cpus"]) if "--cpus" in own else min(c for _, c in nodes)
    retries = _positive("--retries", own.get("--retries", "3"))
    n = len(structures)
    order = sorted(range(n), key=lambda i: (-costs[i], i))
    started = time.perf_counter()
    shard_task = _synth_shard.options(num_cpus=cpus, max_retries=retries)
    pending = {shard_task.remote(flags, files, i + 1, n): i for i in order}
    print(
        f"prfit.ray synth: {n} structures as {n} tasks on {len(nodes)} nodes ({cpus} CPUs each task)",
        file=sys.stderr,
        flush=True,
    )
    archives: dict[int, bytes] = {}
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        i = pending.pop(ready[0])
        try:
            archive, node = ray.get(ready[0])
        except ray.exceptions.RayTaskError as e:
            for ref in pending:
                ray.cancel(ref)
            print(f"prfit.ray synth: {structures[i]}: {e.cause}", file=sys.stderr, flush=True)
            return 1
        archives[i] = archive
        print(
            f"prfit.ray synth: [{len(archives)}/{n}] {structures[i]} done on node {node[:12]} "
            f"after {time.perf_counter() - started:.1f} s",
            file=sys.stderr,
            flush=True,
        )
    with tempfile.TemporaryDirectory(prefix="prfit-merge-") as tmp:
        dirs = []
        for i in range(n):
            d = os.path.join(tmp, f"shard-{i + 1}")
            with tarfile.open(fileobj=io.BytesIO(archives[i])) as tar:
                if hasattr(tarfile, "data_filter"):
                    tar.extractall(d, filter="data")
                else:  # Python < 3.11.4: the archives are the tasks' own results folders
                    tar.extractall(d)
            dirs.append(d)
        return _native.run_cli(prfit_command(), ["prfit", "synth", "merge", *merge_flags, *dirs])


USAGE = "usage: python -m prfit.ray synth [--address ADDR] [--cpus N] [--retries N] [prfit synth flags]"


def main(argv: list[str] | None = None) -> int:
    """``python -m prfit.ray``; returns the exit status (2 for a usage or input error)."""
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] != "synth":
        print(USAGE, file=sys.stderr)
        return 2
    try:
        return synth(argv[1:])
    except (PrfitError, OSError) as e:
        print(f"prfit.ray synth: {e}", file=sys.stderr)
        return 2
