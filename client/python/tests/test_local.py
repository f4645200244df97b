"""`prfit.LocalEvaluator` against a real server, and the wheel's `prfit` / `prfit-server`
commands against the cargo-built binaries (docs/interfaces.md §6)."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import prfit
import pytest
from conftest import REPO, wait_for

#: The structures with committed valid particles (server/core/src/fixtures/valid.rs).
STRUCTURES = ("6-RUS:G6P4", "6-RUS:G8P4")


def valid_particles(structure: str) -> np.ndarray:
    """The committed valid particles of ``structure`` (``server/core/src/fixtures/valid.rs``)."""
    text = (REPO / "server" / "core" / "src" / "fixtures" / "valid.rs").read_text()
    start = text.index(f'structure: "{structure}"')
    end = text.find("ValidSet {", start)
    block = text[start : end if end >= 0 else len(text)]
    rows = [
        [float(v) for v in re.findall(r"-?\d+\.\d+(?:e-?\d+)?", body)]
        for body in re.findall(r"&\[([^\[\]]+)\]", block)
    ]
    assert rows and len({len(r) for r in rows}) == 1, f"valid particles of {structure}"
    return np.array(rows)


def mixed_particles(model: prfit.Model, n: int = 48, seed: int = 7) -> np.ndarray:
    """Seeded uniform particles in the bounds, the committed valid ones and a non-finite row."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(model.lower, model.upper, size=(n, model.dim))
    valid = valid_particles(model.structure)
    x = np.vstack([valid, x, valid])
    x[len(valid) + 1, 2] = np.nan
    return x


def bits(records: np.ndarray) -> np.ndarray:
    """Records without ``eval_us`` (a time) as raw bits: equal bits = bit-identical values."""
    return np.delete(records, 3, axis=1).view(np.uint64)


@pytest.mark.parametrize("structure", STRUCTURES)
def test_local_equals_the_server_bit_for_bit(client, structure):
    local = prfit.LocalEvaluator(structure, threads=2)
    served = client.load_model(structure)
    m = local.model()
    assert (m.model_id, m.description, m.dim, m.record_fields) == (
        served.model_id,
        served.description,
        served.dim,
        served.record_fields,
    )
    assert m.layout == served.layout
    x = mixed_particles(m)
    want = client.evaluate(served, x)
    got = local.evaluate(x)
    assert isinstance(got, prfit.Result) and got.records.shape == want.records.shape
    np.testing.assert_array_equal(bits(got.records), bits(want.records))
    assert got.valid[: len(valid_particles(structure))].all(), "the committed particles are valid"
    assert got.stage_names[len(valid_particles(structure)) + 1] == "invalid_input"
    # The Client spelling the adapters use, and a private pool of another size.
    again = prfit.LocalEvaluator(structure, threads=1).evaluate(structure, x)
    np.testing.assert_array_equal(bits(again.records), bits(want.records))


def test_local_errors_are_the_clients(client, tmp_path):
    local = prfit.LocalEvaluator("6-RUS:G6P4")
    m = local.model()
    with pytest.raises(prfit.InvalidInput):
        client.evaluate(client.load_model("6-RUS:G6P4"), np.zeros((2, m.dim + 1)))
    with pytest.raises(prfit.InvalidInput):
        local.evaluate(np.zeros((2, m.dim + 1)))
    bad_task = "[task]\nbogus = 1\n"
    for structure, task in (("6-XYZ:G1P1", "hrc"), ("6-RUS:G6P4", bad_task)):
        with pytest.raises(prfit.ModelError):
            client.load_model(structure, task)
        with pytest.raises(prfit.ModelError):
            prfit.LocalEvaluator(structure, task)
    with pytest.raises(prfit.InvalidInput):
        prfit.LocalEvaluator("6-RUS:G6P4", threads=-1)
    assert len(local.evaluate(np.empty((0, m.dim)))) == 0


def test_local_evaluator_pickles_and_releases_the_gil():
    import pickle
    import threading

    local = prfit.LocalEvaluator("6-RUS:G6P4", threads=1)
    copy = pickle.loads(pickle.dumps(local))
    x = np.tile(valid_particles("6-RUS:G6P4"), (8, 1))
    assert copy.model().model_id == local.model().model_id
    ticks = []
    done = threading.Event()

    def tick():
        while not done.is_set():
            ticks.append(1)
            done.wait(0.001)

    t = threading.Thread(target=tick)
    t.start()
    try:
        r = copy.evaluate(x)
    finally:
        done.set()
        t.join()
    np.testing.assert_array_equal(bits(r.records), bits(local.evaluate(x).records))
    assert len(ticks) > 1, "another Python thread ran during the evaluation"


# ------------------------------------------------------------------------------------------------
# The wheel's commands
# ------------------------------------------------------------------------------------------------


def wheel_command(name: str) -> str:
    """The console script ``name`` of the environment running the tests."""
    path = Path(sys.executable).with_name(name)
    assert path.is_file(), f"{name} is not installed next to {sys.executable} (the wheel's entry point)"
    return str(path)


def cargo_cli() -> Path:
    return Path(os.environ.get("PRFIT_CLI_BIN") or REPO / "target" / "release" / "prfit")


@pytest.mark.parametrize(
    "args",
    [
        ["layout", "--structure", "6-RUS:G6P4"],
        ["layout", "--structure", "6-RUS:G6P4", "--json"],
        ["layout", "--structure", "6-XYZ:G1P1"],
        ["synth", "--bogus"],
    ],
)
def test_prfit_command_equals_the_cargo_binary(args):
    native = cargo_cli()
    assert native.is_file(), f"{native}: build it with `cargo build --release -p prfit-cli`"
    want = subprocess.run([str(native), *args], capture_output=True, text=True)
    got = subprocess.run([wheel_command("prfit"), *args], capture_output=True, text=True)
    assert (got.returncode, got.stdout, got.stderr) == (want.returncode, want.stdout, want.stderr)
    assert want.returncode == (0 if args[-1] in ("6-RUS:G6P4", "--json") else 2)


def test_prfit_server_command_serves_and_stops_on_sigterm(tmp_path):
    service = f"prfit-pytest-entry-{uuid.uuid4().hex[:10]}"
    log = tmp_path / "server.log"
    with open(log, "wb") as err:
        proc = subprocess.Popen(
            [wheel_command("prfit-server"), "--service", service, "--threads", "1"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
    try:
        with prfit.Client(service, 60.0, connect_timeout=60.0) as c:
            info = c.server_info()
            assert info["pid"] == proc.pid, "the console script runs the server in its own process"
            m = c.load_model("6-RUS:G6P4")
            r = c.evaluate(m, valid_particles("6-RUS:G6P4"))
            assert r.valid.all()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_prfit_synth_command_ends_with_130_on_ctrl_c(tmp_path):
    """Ctrl-C (SIGINT) ends the wheel's `prfit synth` as the native one: artifacts of the done
    iterations, checkpoint kept, exit status 130."""
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [wheel_command("prfit"), "synth", "--structures", "6-RUS:G6P4", "--particles", "8",
         "--iterations", "100000", "--in-process", "--out", str(out)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert wait_for(lambda: (out / "checkpoint").exists() or proc.poll() is not None, 120, 0.1)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 130, err
        assert "interrupted" in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    shutil.rmtree(out, ignore_errors=True)
