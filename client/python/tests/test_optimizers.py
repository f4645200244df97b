"""Every optimizer example (`examples/<name>.py`, docs/interfaces.md §6) against a real server on a
real structure: each runs as a subprocess with a small budget and must batch (server `stats`: more
than one particle per batch, and exactly the evaluations and batches it reports), improve on the best
`fval` of its first batch, print a best `fval` that the client reproduces for the printed best X,
and print the same output again for the same seed. `run_tests.sh` installs every library, pinned.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import prfit
import pytest

EXAMPLES_DIR = Path(__file__).resolve().parents[1] / "examples"
EXAMPLES = ("pymoo", "pygmo", "optuna", "nevergrad", "scipy_de", "cma", "pyswarms")
STRUCTURE = "6-RUS:G6P4"
BUDGET = 240
LAST_LINE = re.compile(r"best fval (\S+) after (\d+) evaluations in (\d+) batches")


@pytest.fixture(scope="module")
def real(server):
    """A client of the shared server and the real model."""
    c = server.client(deadline=900.0)
    try:
        model = c.load_model(STRUCTURE, "hrc")
    except prfit.ModelError as e:
        pytest.fail(f"the server cannot load {STRUCTURE}: {e}", pytrace=False)
    yield c, model
    c.close()


def run_example(name: str, service: str, cwd: Path, budget: int = BUDGET, seed: int = 1) -> list[str]:
    """Output lines of one example run in ``cwd`` (pyswarms writes ./report.log); fails the test
    on a non-zero exit."""
    args = [sys.executable, str(EXAMPLES_DIR / f"{name}.py"), "--service", service, "--structure", STRUCTURE]
    args += ["--budget", str(budget), "--seed", str(seed)]
    proc = subprocess.run(args, check=False, capture_output=True, text=True, timeout=900, cwd=cwd)
    if proc.returncode != 0:
        pytest.fail(f"{name}.py exited with {proc.returncode}:\n{proc.stderr[-3000:]}", pytrace=False)
    return proc.stdout.splitlines()


def value(lines: list[str], prefix: str) -> str:
    """The rest of the one line that starts with ``prefix``."""
    found = [line[len(prefix) :] for line in lines if line.startswith(prefix)]
    assert len(found) == 1, f"expected one line starting with {prefix!r} in {lines}"
    return found[0]


@pytest.mark.parametrize("name", EXAMPLES)
def test_example_batches_improves_and_reproduces(name, server, real, tmp_path):
    client, model = real
    before = client.stats()
    lines = run_example(name, server.service, tmp_path)
    after = client.stats()

    m = LAST_LINE.fullmatch(lines[-1])
    assert m, f"last line of {name}.py is {lines[-1]!r}"
    best, n, b = float(m.group(1)), int(m.group(2)), int(m.group(3))
    # (a) Real batching: the server saw exactly what the example reports, several particles a batch.
    assert (after["particles"] - before["particles"], after["batches"] - before["batches"]) == (n, b)
    assert b >= 2 and n / b > 1, f"{n} evaluations in {b} batches"
    assert n <= BUDGET
    # (b) Improvement over the best of the first batch.
    first = float(value(lines, "first batch best fval "))
    assert best < first, f"{name}: best fval {best!r} is no better than the first batch's {first!r}"
    # (c) The printed best equals a direct evaluation of the printed best X.
    x = np.array([float(v) for v in value(lines, "best x ").split(",")])
    assert x.shape == (model.dim,)
    assert client.evaluate(model, x[None, :]).fval[0] == best


@pytest.mark.parametrize("name", ["cma", "optuna"])
def test_example_is_deterministic(name, server, real, tmp_path):
    budget = 72
    assert run_example(name, server.service, tmp_path, budget) == run_example(name, server.service, tmp_path, budget)


def test_example_rejects_bad_input(server):
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES_DIR / "cma.py"), "--service", server.service, "--structure", "no-such-structure"],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "error:" in proc.stderr, proc.stderr
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES_DIR / "cma.py"), "--budget", "3"],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "--budget must be at least" in proc.stderr, proc.stderr
