"""Four concurrent client processes — two Rust, two Python — on one server each get exactly their own
results under load, bit for bit (docs/model.md §9.2: responses go to the requesting client only).

Every client evaluates its own seeded particle sets of a real structure and of ``null:17``, in many
small batches alternating between the two models, for several rounds, all starting at the same
instant once all are connected. The Rust clients are the example ``eval_loop`` of ``prfit-client``;
the Python clients run this file as a script (``worker`` mode, same command line and output
format). Expected records:
``prfit eval --json`` in-process for the real structure, the null-model formula for ``null:17``.

Binaries: ``$PRFIT_EVAL_LOOP_BIN``, else ``examples/eval_loop`` next to the server binary (built with
``cargo build --release -p prfit-client --example eval_loop`` when missing), and the CLI of
``test_client.py`` (``$PRFIT_CLI_BIN``).
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import prfit
import pytest
from conftest import REPO, server_binary
from test_client import assert_bitwise, cli_binary, expected_records, run_cli, without_eval_us

REAL = "6-RUS:G6P4"
NULL = "null:17"
#: Particles per client and model, batch size and rounds: 20 × (2 + 8) = 200 batches per client.
N_REAL, N_NULL, BATCH, ROUNDS = 16, 64, 8, 20
#: Longest wait for the clients to connect and load their models, s.
READY_TIMEOUT = 60.0


def eval_loop_binary() -> Path:
    """The Rust example client, built in the server's target directory if missing."""
    env = os.environ.get("PRFIT_EVAL_LOOP_BIN")
    if env:
        return Path(env)
    profile_dir = server_binary().parent
    path = profile_dir / "examples" / "eval_loop"
    if not path.is_file():
        cmd = ["cargo", "build", "-p", "prfit-client", "--example", "eval_loop"]
        if profile_dir.name == "release":
            cmd.append("--release")
        env = dict(os.environ, CARGO_TARGET_DIR=str(profile_dir.parent))
        proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=1200, check=False)
        if proc.returncode != 0 or not path.is_file():
            pytest.fail(f"cannot build {path} ({' '.join(cmd)}):\n{proc.stderr[-2000:]}", pytrace=False)
    return path


def reap(proc: subprocess.Popen) -> None:
    """Kills ``proc`` if it still runs, and waits for it."""
    if proc.poll() is None:
        proc.kill()
    proc.wait()


def write_csv(path: Path, X: np.ndarray) -> Path:
    path.write_text("".join(",".join(repr(float(v)) for v in row) + "\n" for row in X))
    return path


def parse_output(text: str, widths: list[int], counts: list[int]) -> tuple[list[list[np.ndarray]], tuple[int, int]]:
    """Records per round and model from the worker output, and its (first send, last response)."""
    rows: dict[tuple[int, int, int], np.ndarray] = {}
    span = None
    for line in text.splitlines():
        if line.startswith("#"):
            t0, t1 = line[1:].split()
            span = (int(t0), int(t1))
            continue
        m, r, i, *bits = line.split()
        rows[int(m), int(r), int(i)] = np.array([int(b, 16) for b in bits], dtype=np.uint64).view(np.float64)
    assert span is not None, "no timing line"
    assert len(rows) == ROUNDS * sum(counts), f"{len(rows)} records"
    records = [
        [np.vstack([rows[m, r, i] for i in range(counts[m])]).reshape(counts[m], widths[m]) for m in range(len(counts))]
        for r in range(ROUNDS)
    ]
    return records, span


def test_two_rust_and_two_python_clients_get_their_own_results(spawn, tmp_path):
    server = spawn(threads=2)
    with server.client(deadline=120.0) as c:
        try:
            real = c.load_model(REAL, "hrc")
        except prfit.ModelError as e:
            pytest.fail(f"the server cannot load the real structure {REAL}: {e}", pytrace=False)
        null = c.load_model(NULL)
    if not cli_binary().is_file():
        pytest.fail(f"CLI binary {cli_binary()} not built (cargo build --release -p prfit-cli)", pytrace=False)
    rust = eval_loop_binary()

    # Own particle sets per client: real ones uniform in the layout bounds, null ones in [-1, 1].
    clients = ["rust-a", "rust-b", "python-a", "python-b"]
    sets = []
    for k, name in enumerate(clients):
        rng = np.random.default_rng(7000 + k)
        X_real = rng.uniform(real.lower, real.upper, (N_REAL, real.dim))
        X_null = rng.uniform(-1.0, 1.0, (N_NULL, null.dim))
        sets.append(
            (write_csv(tmp_path / f"{name}-real.csv", X_real), write_csv(tmp_path / f"{name}-null.csv", X_null))
        )

    # In-process reference of every real particle (one CLI run), before the load starts.
    all_real = write_csv(tmp_path / "all-real.csv", np.vstack([np.loadtxt(r, delimiter=",") for r, _ in sets]))
    reference = without_eval_us(run_cli(["eval", "--structure", REAL, "--params-file", str(all_real), "--json"]))

    go = tmp_path / "go"
    procs = []
    with contextlib.ExitStack() as stack:
        for name, (real_csv, null_csv) in zip(clients, sets):
            common = ["--service", server.service, "--rounds", str(ROUNDS), "--batch", str(BATCH)]
            models = [f"{REAL}={real_csv}", f"{NULL}={null_csv}"]
            cmd = [str(rust)] if name.startswith("rust") else [sys.executable, __file__, "worker"]
            out = stack.enter_context(open(tmp_path / f"{name}.out", "w"))
            proc = subprocess.Popen(
                [*cmd, *common, "--ready", str(tmp_path / f"{name}.ready"), "--go", str(go), *models],
                stdout=out,
                stderr=subprocess.PIPE,
                text=True,
            )
            stack.callback(reap, proc)
            procs.append((name, proc))
        # Common start once every client is connected and has its models.
        ready = [tmp_path / f"{name}.ready" for name in clients]
        end = time.monotonic() + READY_TIMEOUT
        while not all(r.exists() for r in ready) and time.monotonic() < end and all(p.poll() is None for _, p in procs):
            time.sleep(0.01)
        go.touch()
        errors = [proc.communicate(timeout=300)[1] for _, proc in procs]
    spans = []
    for k, ((name, proc), err) in enumerate(zip(procs, errors)):
        assert proc.returncode == 0, f"{name} failed ({proc.returncode}):\n{err[-2000:]}\n{server.log()[-2000:]}"
        text = (tmp_path / f"{name}.out").read_text()
        records, span = parse_output(text, [real.record_width, null.record_width], [N_REAL, N_NULL])
        spans.append(span)
        X_null = np.loadtxt(sets[k][1], delimiter=",", ndmin=2)
        expected_real = json.dumps(reference[k * N_REAL : (k + 1) * N_REAL], sort_keys=True)
        for r, (rec_real, rec_null) in enumerate(records):
            assert_bitwise(rec_null, expected_records(X_null))
            got = json.dumps(without_eval_us(prfit.Result(real, rec_real).to_dicts()), sort_keys=True)
            assert got == expected_real, f"{name}, round {r}: real-structure records differ from prfit eval"
    # The four clients ran at the same time.
    assert max(t0 for t0, _ in spans) < min(t1 for _, t1 in spans), f"no overlap: {spans}"


def _worker(argv: list[str]) -> int:
    """Python twin of ``eval_loop``: same arguments, same output."""
    import argparse

    p = argparse.ArgumentParser(prog="test_mixed_clients.py worker")
    p.add_argument("--service", default=None)
    p.add_argument("--task", default="hrc")
    p.add_argument("--rounds", type=int, default=1)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--ready", default=None)
    p.add_argument("--go", default=None)
    p.add_argument("models", nargs="+", metavar="STRUCTURE=CSV")
    a = p.parse_args(argv)
    task = a.task if a.task == "hrc" else Path(a.task).read_text()
    with prfit.Client(a.service, deadline=120.0) as c:
        sets = []
        for spec in a.models:
            structure, _, csv = spec.partition("=")
            model = c.load_model(structure, "hrc" if structure.startswith("null:") else task)
            sets.append((model, np.loadtxt(csv, delimiter=",", ndmin=2)))
        if a.ready:
            Path(a.ready).touch()
        end = time.monotonic() + READY_TIMEOUT
        while a.go and not Path(a.go).exists():
            if time.monotonic() > end:
                raise TimeoutError(f"{a.go} did not appear")
            time.sleep(0.001)
        n_chunks = max(-(-len(X) // a.batch) for _, X in sets)
        records = [[[] for _ in sets] for _ in range(a.rounds)]
        t0 = time.time_ns()
        for round_records in records:
            for chunk in range(n_chunks):
                for (model, X), out in zip(sets, round_records):
                    rows = X[chunk * a.batch : (chunk + 1) * a.batch]
                    if len(rows):
                        out.append(c.evaluate(model, rows).records)
        t1 = time.time_ns()
    lines = []
    for r, round_records in enumerate(records):
        for m, chunks in enumerate(round_records):
            for i, rec in enumerate(np.vstack(chunks).view(np.uint64)):
                lines.append(f"{m} {r} {i} " + " ".join(f"{int(v):016x}" for v in rec))
    lines.append(f"# {t0} {t1}")
    sys.stdout.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__" and sys.argv[1:2] == ["worker"]:
    sys.exit(_worker(sys.argv[2:]))
