"""End-to-end tests of the Python client against real `prfit-server` processes."""

from __future__ import annotations

import json
import math
import os
import pickle
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import prfit
import pytest
from conftest import REPO

NULL_WIDTH = 9
EVAL_US = 3


def null_record(row) -> list:
    """The `null:<d>` record of docs/model.md §9.3 / server `NullModel`, sums in index order."""
    sum_sq = sum_abs = max_abs = 0.0
    mx = -math.inf
    for x in (float(v) for v in row):
        sum_sq += x * x
        sum_abs += abs(x)
        max_abs = max(max_abs, abs(x))
        mx = max(mx, x)
    return [sum_sq, 0.0, 0.0, 0.0, sum_sq, sum_abs, math.sqrt(sum_sq), max_abs, mx - 1.0]


def expected_records(X) -> np.ndarray:
    return np.array([null_record(r) for r in np.asarray(X, dtype=np.float64)], dtype=np.float64)


def assert_bitwise(records: np.ndarray, expected: np.ndarray) -> None:
    """Equal bit patterns in every column but `eval_us`."""
    keep = [j for j in range(records.shape[1]) if j != EVAL_US]
    a = np.ascontiguousarray(records[:, keep]).view(np.uint64)
    b = np.ascontiguousarray(expected[:, keep]).view(np.uint64)
    assert a.shape == b.shape
    bad = np.argwhere(a != b)
    assert bad.size == 0, (
        f"first mismatch at {bad[0]}: {records[:, keep][tuple(bad[0])]!r} vs {expected[:, keep][tuple(bad[0])]!r}"
    )


def params(n: int, d: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, d))


def fnv1a64(text: str) -> int:
    h = 0xCBF29CE484222325
    for b in text.encode():
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


# ---------------------------------------------------------------------------------------------
# round trip, result views, model
# ---------------------------------------------------------------------------------------------


def test_null_model_round_trip_is_bit_exact(client, null17):
    X = params(64, 17, 1)
    X[0] = 0.0
    X[1, :5] = [-0.0, 1e-310, -1e300, 3.5, 5e-324]
    X[2] = np.linspace(-1, 1, 17)
    r = client.evaluate(null17, X)
    assert r.records.shape == (64, NULL_WIDTH)
    assert_bitwise(r.records, expected_records(X))

    assert r.fval.shape == (64,) and r.stage.shape == (64,) and r.stage.dtype == np.int64
    assert (r.stage == 0).all() and r.valid.all()
    assert r.stage_names == ["valid"] * 64
    assert (r.assembly_mode == 0.0).all()
    assert r.eval_us.shape == (64,) and np.isfinite(r.eval_us).all() and (r.eval_us >= 0).all()
    assert r.objectives.shape == (64, 2) and r.physical.shape == (64, 2) and r.constraints.shape == (64, 1)
    assert r.objective_names == ("sum_sq", "sum_abs")
    assert r.constraint_names == ("max_minus_one",)
    np.testing.assert_array_equal(r.objectives[:, 0], r.fval)
    assert r.batch_id > 0 and r.compute_ns > 0 and len(r) == 64

    dicts = r.to_dicts()
    assert len(dicts) == 64
    e = expected_records(X[3:4])[0]
    d = dicts[3]
    assert d["fval"] == e[0] and d["stage"] == "valid" and d["assembly_mode"] == 0
    assert d["objectives"] == {"sum_sq": e[4], "sum_abs": e[5]}
    assert d["physical"] == {"sum_sq": e[6], "sum_abs": e[7]}
    assert d["constraints"] == {"max_minus_one": e[8]}
    assert d["eval_us"] == r.eval_us[3]
    assert json.loads(r.to_json()) == dicts


def test_model_metadata_and_layout(client):
    m = client.load_model("null:5")
    assert m.model_id == fnv1a64("null:5")
    assert m.model_id_hex == f"{fnv1a64('null:5'):016x}" and len(m.model_id_hex) == 16
    assert m.description == "null:5" and m.structure == "null:5" and m.task == "hrc"
    assert m.dim == 5 and m.record_width == NULL_WIDTH
    assert m.record_fields[:4] == ("fval", "stage_code", "assembly_mode", "eval_us")
    assert m.objective_names == ("sum_sq", "sum_abs") and m.constraint_names == ("max_minus_one",)
    assert m.n_objectives == 2 and m.n_constraints == 1
    assert m.parameter_names == tuple(f"x{i}" for i in range(5))
    np.testing.assert_array_equal(m.lower, -np.ones(5))
    np.testing.assert_array_equal(m.upper, np.ones(5))
    assert m.hard_constraints.tolist() == [False]
    layout = client.layout("null:5")
    assert layout["structure"] == "null:5" and len(layout["parameters"]) == 5
    assert [o["name"] for o in layout["objectives"]] == ["sum_sq", "sum_abs"]
    # Evaluating by structure name reuses the cached model.
    r = client.evaluate("null:5", params(3, 5, 2))
    assert r.model.model_id == m.model_id
    # Options are part of the model identity.
    slow = client.load_model("null:5", options={"sleep_us": 1})
    assert slow.description == "null:5;sleep_us=1" and slow.model_id == fnv1a64("null:5;sleep_us=1")


def test_control_commands(client, server, null17):
    pong = client.ping()
    assert pong["protocol_version"] == prfit.PROTOCOL_VERSION and pong["time_unix_ns"] > 0
    info = client.server_info()
    assert info["service"] == server.service and info["pid"] == server.pid
    assert info["iceoryx2_version"] == prfit.ICEORYX2_VERSION
    assert "null:<d>" in client.list_structures()
    before = client.stats()["particles"]
    client.evaluate(null17, params(7, 17, 3))
    assert client.stats()["particles"] == before + 7
    assert client.control({"cmd": "ping"})["ok"] is True
    with pytest.raises(prfit.ServerError) as e:
        client.control({"cmd": "reboot"})
    assert e.value.code == -9 and e.value.status == "bad_command"
    with pytest.raises(prfit.ModelError) as e:
        client.load_model("no-such-structure")
    assert isinstance(e.value, prfit.ServerError) and e.value.status == "model_error"
    detail = client.evaluate_detail(null17, params(1, 17, 4)[0])
    assert detail["stage"] == "valid" and detail["fval"] == null_record(params(1, 17, 4)[0])[0]


def test_evaluate_into_fills_the_callers_array(client, null17):
    X = params(16, 17, 5)
    out = np.full((16, NULL_WIDTH), np.nan)
    info = client.evaluate_into(null17, X, out)
    assert isinstance(info, prfit.BatchInfo) and info.n_particles == 16 and info.batch_id > 0
    assert_bitwise(out, expected_records(X))
    # A row-slice of a bigger buffer is C-contiguous and is filled in place.
    big = np.zeros((32, NULL_WIDTH))
    client.evaluate_into(null17, X, big[8:24])
    assert_bitwise(big[8:24], expected_records(X))
    assert (big[:8] == 0).all() and (big[24:] == 0).all()
    for bad in (
        np.zeros((16, NULL_WIDTH + 1)),
        np.zeros((15, NULL_WIDTH)),
        np.zeros((16, NULL_WIDTH), dtype=np.float32),
        np.zeros((NULL_WIDTH, 16)).T,  # Fortran order
        [[0.0] * NULL_WIDTH] * 16,
    ):
        with pytest.raises(ValueError):
            client.evaluate_into(null17, X, bad)
    ro = np.zeros((16, NULL_WIDTH))
    ro.flags.writeable = False
    with pytest.raises(ValueError):
        client.evaluate_into(null17, X, ro)


# ---------------------------------------------------------------------------------------------
# input conversion (zero-copy path)
# ---------------------------------------------------------------------------------------------


def test_c_contiguous_input_is_not_copied_and_others_are_converted(client, null17):
    X = params(10, 17, 6)
    assert prfit.as_rows(X, 17) is X, "a C-contiguous float64 array must be passed on as is"
    ro = X.copy()
    ro.flags.writeable = False
    assert prfit.as_rows(ro, 17) is ro
    wide = params(10, 34, 7)
    variants = {
        "c_contiguous": X,
        "readonly": ro,
        "fortran": np.asfortranarray(X),
        "strided_columns": wide[:, ::2],
        "strided_rows": params(20, 17, 8)[::2],
        "transposed": np.ascontiguousarray(X.T).T,
        "float32": X.astype(np.float32),
        "int": np.arange(10 * 17).reshape(10, 17) - 80,
        "list": X.tolist(),
        "big_endian": X.astype(">f8"),
    }
    for name, v in variants.items():
        rows = prfit.as_rows(v, 17)
        assert rows.flags.c_contiguous and rows.dtype == np.float64, name
        r = client.evaluate(null17, v)
        assert_bitwise(r.records, expected_records(np.asarray(v, dtype=np.float64)))
    # The native layer itself refuses non-C-contiguous input instead of misreading it
    # (a Fortran-ordered array is "contiguous" too, but column-major).
    out = np.empty((10, NULL_WIDTH))
    with pytest.raises(ValueError):
        client._native.evaluate_into(null17.model_id, np.asfortranarray(X), out)
    with pytest.raises(ValueError):
        client._native.evaluate_into(null17.model_id, wide[:, ::2], out)


# ---------------------------------------------------------------------------------------------
# bad inputs
# ---------------------------------------------------------------------------------------------


def test_bad_inputs(client, null17):
    with pytest.raises(ValueError) as e:
        client.evaluate(null17, params(4, 16, 9))
    assert isinstance(e.value, prfit.InvalidInput) and isinstance(e.value, prfit.PrfitError)
    for bad in (np.zeros(17), np.zeros((2, 3, 17)), 1.0, [[1.0, 2.0], [3.0]]):
        with pytest.raises(ValueError):
            client.evaluate(null17, bad)
    with pytest.raises(TypeError):
        client.evaluate(42, params(1, 17, 0))
    # The server checks the dimension as well (bypassing the Python check).
    out = np.empty((2, NULL_WIDTH))
    with pytest.raises(prfit.InvalidInput) as e:
        client._native.evaluate_into(null17.model_id, params(2, 16, 0), out)
    assert e.value.status == "dimension_mismatch" and e.value.code == -7
    with pytest.raises(prfit.ServerError) as e:
        client._native.evaluate_into(0x1234, params(2, 17, 0), out)
    assert e.value.status == "unknown_model"
    # Empty batch: an empty result without a round trip.
    r = client.evaluate(null17, np.empty((0, 17)))
    assert len(r) == 0 and r.fval.shape == (0,) and r.to_dicts() == []


def test_non_finite_rows_give_stage_invalid_input(client, null17):
    X = params(5, 17, 10)
    X[1, 3] = np.nan
    X[3, 0] = np.inf
    X[4, 16] = -np.inf
    r = client.evaluate(null17, X)
    bad = [1, 3, 4]
    assert r.stage.tolist() == [0, 45, 0, 45, 45]
    assert r.stage_names[1] == "invalid_input"
    assert (r.fval[bad] == 1e14).all() and (r.objectives[bad] == 1e14).all()
    assert np.isnan(r.assembly_mode[bad]).all()
    assert np.isnan(r.physical[bad]).all() and np.isnan(r.constraints[bad]).all()
    assert_bitwise(r.records[[0, 2]], expected_records(X[[0, 2]]))
    d = r.to_dicts()[1]
    assert d["stage"] == "invalid_input" and d["assembly_mode"] is None
    assert d["physical"] == {"sum_sq": None, "sum_abs": None} and d["constraints"] == {"max_minus_one": None}


# ---------------------------------------------------------------------------------------------
# deadlines, dead servers
# ---------------------------------------------------------------------------------------------


def test_deadline_expiry_raises_timeout_within_the_deadline(fresh_server):
    c = fresh_server.client(deadline=0.4)
    slow = c.load_model("null:2", options={"sleep_us": 1_000_000})
    t = time.monotonic()
    with pytest.raises(TimeoutError) as e:
        c.evaluate(slow, [[0.1, 0.2]])
    waited = time.monotonic() - t
    assert isinstance(e.value, prfit.DeadlineExceeded) and isinstance(e.value, prfit.PrfitError)
    assert 0.35 <= waited < 1.4, f"timed out after {waited:.3f} s"
    # The client stays usable; the server finishes the abandoned batch and serves again.
    c.deadline = 20.0
    assert c.deadline == 20.0
    X = params(3, 17, 11)
    assert_bitwise(c.evaluate("null:17", X).records, expected_records(X))
    c.close()


def test_killed_server_fails_the_pending_call_within_the_deadline(fresh_server):
    deadline = 3.0
    c = fresh_server.client(deadline=deadline)
    fast = c.load_model("null:17")
    slow = c.load_model("null:2", options={"sleep_us": 1_000_000})
    killer = threading.Timer(0.3, fresh_server.kill)
    killer.start()
    t = time.monotonic()
    with pytest.raises((TimeoutError, ConnectionError)) as e:
        c.evaluate(slow, [[0.1, 0.2]])
    waited = time.monotonic() - t
    killer.join()
    assert isinstance(e.value, prfit.PrfitError)
    assert waited < deadline + 1.5, f"failed only after {waited:.3f} s"
    print(f"pending call failed after {waited:.3f} s with {type(e.value).__name__}: {e.value}")
    # Without a server: every call fails within the deadline.
    t = time.monotonic()
    with pytest.raises((TimeoutError, ConnectionError)):
        c.evaluate(fast, params(2, 17, 12))
    assert time.monotonic() - t < deadline + 1.5
    c.close()


def test_connect_without_server_raises_connection_error():
    t = time.monotonic()
    with pytest.raises(ConnectionError) as e:
        prfit.Client(f"prfit-pytest-none-{os.getpid()}", deadline=5.0, connect_timeout=0.3)
    assert isinstance(e.value, prfit.ServerUnavailable)
    assert time.monotonic() - t < 3.0


def test_service_defaults_to_environment(server, monkeypatch):
    monkeypatch.setenv("PRFIT_SERVICE", server.service)
    with prfit.Client(deadline=20.0) as c:
        assert c.service == server.service
        assert c.ping()["protocol_version"] == prfit.PROTOCOL_VERSION
    assert c.closed
    with pytest.raises(prfit.InvalidInput):
        c.ping()


# ---------------------------------------------------------------------------------------------
# threads
# ---------------------------------------------------------------------------------------------


def test_two_threads_with_two_clients_get_their_own_results(server):
    errors = []

    def work(seed: int, d: int) -> None:
        try:
            with server.client() as c:
                m = c.load_model(f"null:{d}")
                for i in range(40):
                    X = params(8 + i % 5, d, seed * 1000 + i)
                    assert_bitwise(c.evaluate(m, X).records, expected_records(X))
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(s, d)) for s, d in ((1, 17), (2, 5))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors


def test_one_client_shared_by_threads_serializes_calls(client, null17):
    errors = []

    def work(seed: int) -> None:
        try:
            for i in range(25):
                X = params(4, 17, seed * 100 + i)
                assert_bitwise(client.evaluate(null17, X).records, expected_records(X))
        except BaseException as e:  # noqa: BLE001
            errors.append(e)

    threads = [threading.Thread(target=work, args=(s,)) for s in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors


def test_gil_is_released_while_waiting(server):
    with server.client() as c:
        slow = c.load_model("null:1", options={"sleep_us": 800_000})
        done = threading.Event()

        def call() -> None:
            c.evaluate(slow, [[0.5]])
            done.set()

        t = threading.Thread(target=call)
        t.start()
        ticks, last, max_gap = 0, time.monotonic(), 0.0
        while not done.is_set():
            now = time.monotonic()
            max_gap = max(max_gap, now - last)
            last = now
            ticks += 1
            time.sleep(0.001)
        t.join()
        assert ticks > 20, f"main thread ran only {ticks} times during a 0.8 s call"
        assert max_gap < 0.4, f"main thread was blocked for {max_gap:.3f} s"


# ---------------------------------------------------------------------------------------------
# pickling
# ---------------------------------------------------------------------------------------------


def test_pickled_client_reconnects_and_models_travel(client, null17):
    c2 = pickle.loads(pickle.dumps(client))
    assert c2 is not client and c2.service == client.service
    m2 = pickle.loads(pickle.dumps(null17))
    assert m2.model_id == null17.model_id and m2.layout == null17.layout
    X = params(3, 17, 13)
    assert_bitwise(c2.evaluate(m2, X).records, expected_records(X))
    c2.close()


def test_client_inherited_through_fork_is_disowned(server, client, null17):
    import multiprocessing

    X = params(4, 17, 15)
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()

    def child() -> None:
        try:
            client.ping()
            queue.put("inherited client still answered")
        except prfit.InvalidInput as e:
            queue.put("fork" in str(e))
        with server.client() as c:
            queue.put(c.evaluate("null:17", X).records.tolist())

    p = ctx.Process(target=child)
    p.start()
    assert queue.get(timeout=30) is True
    assert_bitwise(np.array(queue.get(timeout=30)), expected_records(X))
    p.join(30)
    assert p.exitcode == 0
    # The parent's connection is untouched by the child.
    assert client.ping()["protocol_version"] == prfit.PROTOCOL_VERSION
    assert_bitwise(client.evaluate(null17, X).records, expected_records(X))


# ---------------------------------------------------------------------------------------------
# latency (printed, never asserted)
# ---------------------------------------------------------------------------------------------


def test_null_round_trip_latency_64x17(client, null17, capsys):
    X = params(64, 17, 14)
    out = np.empty((64, NULL_WIDTH))

    def measure(f, n=2000):
        for _ in range(200):
            f()
        us = np.empty(n)
        for i in range(n):
            t = time.perf_counter_ns()
            f()
            us[i] = (time.perf_counter_ns() - t) * 1e-3
        return np.percentile(us, [50, 90, 99])

    into = measure(lambda: client.evaluate_into(null17, X, out))
    full = measure(lambda: client.evaluate(null17, X))
    with capsys.disabled():
        print(
            f"\n[latency] Python null 64x17 round trip: evaluate_into p50 {into[0]:.1f} us, p90 {into[1]:.1f} us, "
            f"p99 {into[2]:.1f} us; evaluate (new Result) p50 {full[0]:.1f} us, p90 {full[1]:.1f} us, p99 {full[2]:.1f} us"
        )


# ---------------------------------------------------------------------------------------------
# real structures (only once the server has the fitness model)
# ---------------------------------------------------------------------------------------------

REAL_STRUCTURE = "6-RUS:G6P4"


def cli_binary() -> Path:
    return Path(os.environ.get("PRFIT_CLI_BIN") or REPO / "target" / "release" / "prfit")


def run_cli(args, timeout: float = 900.0):
    proc = subprocess.run([str(cli_binary()), *args], check=False, capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        pytest.fail(f"prfit {' '.join(args[:3])} failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout)


def without_eval_us(objs):
    return [{k: v for k, v in o.items() if k != "eval_us"} for o in objs]


def test_real_model_matches_cli_bit_for_bit(server, tmp_path):
    c = server.client(deadline=900.0)
    try:
        model = c.load_model(REAL_STRUCTURE, "hrc")
    except prfit.ModelError as e:
        pytest.fail(f"the server cannot load {REAL_STRUCTURE} ({c.list_structures()}): {e}", pytrace=False)
    if not cli_binary().is_file():
        pytest.fail(f"CLI binary {cli_binary()} not built (cargo build --release -p prfit-cli)", pytrace=False)
    help_text = subprocess.run(
        [str(cli_binary()), "eval", "--help"], check=False, capture_output=True, text=True
    ).stdout
    assert "--params" in help_text, f"`prfit eval --help` lacks --params:\n{help_text}"
    assert model.dim == len(model.layout["parameters"]) == 13
    rng = np.random.default_rng(20240601)
    lo, hi = model.lower, model.upper
    X = np.vstack([(lo + hi) / 2, rng.uniform(lo, hi, (5, model.dim))])
    got = without_eval_us(c.evaluate(model, X).to_dicts())

    # One particle through --params (exact decimal round trip of Python's repr).
    one = run_cli(
        [
            "eval",
            "--structure",
            REAL_STRUCTURE,
            "--task",
            "hrc",
            "--params=" + ",".join(repr(float(v)) for v in X[0]),
            "--json",
        ]
    )
    assert without_eval_us(one) == got[:1]
    # The whole batch through --params-file.
    csv = tmp_path / "x.csv"
    csv.write_text("".join(",".join(repr(float(v)) for v in row) + "\n" for row in X))
    many = run_cli(["eval", "--structure", REAL_STRUCTURE, "--task", "hrc", "--params-file", str(csv), "--json"])
    assert without_eval_us(many) == got
    c.close()
