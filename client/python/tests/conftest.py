"""Fixtures: real `prfit-server` processes on unique service names (killed at teardown)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import prfit
import pytest

REPO = Path(__file__).resolve().parents[3]


def server_binary() -> Path:
    """`$PRFIT_SERVER_BIN`, default `<repo>/target/release/prfit-server`."""
    return Path(os.environ.get("PRFIT_SERVER_BIN") or REPO / "target" / "release" / "prfit-server")


class Server:
    """A spawned `prfit-server --service <unique> --null-model` (the tests use the `null:<d>`
    transport dummy); stopped with SIGTERM (then SIGKILL) and reaped."""

    def __init__(self, log_dir: Path, threads: int = 2, config: str | None = None):
        binary = server_binary()
        if not binary.is_file():
            pytest.fail(
                f"prfit-server binary not found at {binary}: build it with "
                "`cargo build --release -p prfit-server` or set PRFIT_SERVER_BIN",
                pytrace=False,
            )
        self.service = f"prfit-pytest-{os.getpid()}-{uuid.uuid4().hex[:10]}"
        self.log_path = log_dir / f"{self.service}.log"
        args = [str(binary), "--service", self.service, "--threads", str(threads), "--null-model"]
        if config is not None:
            config_path = log_dir / f"{self.service}.toml"
            config_path.write_text(config)
            args += ["--config", str(config_path)]
        with open(self.log_path, "wb") as log:
            self.proc: subprocess.Popen | None = subprocess.Popen(
                args,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=log,
            )

    @property
    def pid(self) -> int:
        assert self.proc is not None
        return self.proc.pid

    def client(self, deadline: float = 30.0, connect_timeout: float = 30.0) -> prfit.Client:
        """A new client of this server (waits until it serves)."""
        return prfit.Client(self.service, deadline, connect_timeout=connect_timeout)

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def kill(self) -> None:
        """SIGKILL and reap."""
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None

    def stop(self) -> None:
        """SIGTERM, wait up to 10 s, else SIGKILL; reap."""
        if self.proc is None:
            return
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.proc = None


@pytest.fixture(scope="session")
def spawn(tmp_path_factory) -> Iterator:
    """Factory of servers; every server it started is stopped at the end of the session."""
    started: list[Server] = []
    log_dir = tmp_path_factory.mktemp("prfit-server-logs")

    def start(threads: int = 2, config: str | None = None) -> Server:
        s = Server(log_dir, threads, config)
        started.append(s)
        return s

    yield start
    for s in started:
        s.stop()


@pytest.fixture(scope="session")
def server(spawn) -> Server:
    """The server shared by the non-destructive tests."""
    return spawn()


@pytest.fixture
def fresh_server(spawn) -> Iterator[Server]:
    """A server of its own for tests that kill it or keep it busy."""
    s = spawn()
    yield s
    s.stop()


@pytest.fixture
def whole_batch_server(spawn) -> Iterator[Server]:
    """A server of its own that evaluates every batch as one chunk (config `chunk_particles`) on
    a pool of one worker, which the serving thread runs itself: it notices a vanished client only
    after the batch and serves the next request only after it, like a server without chunking, so
    the response of an abandoned batch is sent and reaches whichever client holds the slot next.
    (With more workers the pool is fed across requests and the next small batch finishes first.)"""
    s = spawn(threads=1, config="chunk_particles = 1048576\n")
    yield s
    s.stop()


@pytest.fixture(scope="session")
def client(server) -> Iterator[prfit.Client]:
    c = server.client()
    yield c
    c.close()


@pytest.fixture(scope="session")
def null17(client) -> prfit.Model:
    return client.load_model("null:17")


def wait_for(predicate, timeout: float, interval: float = 0.02) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(interval)
    return predicate()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A skipped test is a failure in this suite: a skip would hide a missing optimizer package or
    a real model that does not load (`run_tests.sh` installs everything the tests need)."""
    outcome = yield
    report = outcome.get_result()
    if report.skipped and not hasattr(report, "wasxfail"):
        report.outcome = "failed"
        report.longrepr = f"skipped tests fail this suite: {report.longrepr}"
