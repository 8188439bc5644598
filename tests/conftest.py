"""Shared fixtures: free ports, child processes that are always reaped, a router process.

Every test is bounded by pytest-timeout (pyproject: `timeout`, or a test's own
`@pytest.mark.timeout`): past it the test fails with its stack, its children are reaped by
their fixtures, and the rest of the run goes on.
"""

from __future__ import annotations

import os
import queue
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

_live_children: set[Child] = set()


def find_free_port() -> int:
    # Bound then released: another process could take it in between, acceptable on a
    # test machine and far simpler than passing sockets around.
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Child:
    """A subprocess whose stdout and stderr lines are collected by threads, so reading with a
    timeout never blocks and a chatty child never fills a pipe."""

    def __init__(self, args: list[str], env: dict[str, str] | None = None):
        self.args = args
        self.proc = subprocess.Popen(
            args, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True, env={**os.environ, **(env or {})})
        self.lines: queue.SimpleQueue[str] = queue.SimpleQueue()
        self.out: list[str] = []
        self.err: list[str] = []
        self._readers = [threading.Thread(target=self._read, args=(self.proc.stdout, True),
                                          daemon=True),
                         threading.Thread(target=self._read, args=(self.proc.stderr, False),
                                          daemon=True)]
        for t in self._readers:
            t.start()
        _live_children.add(self)

    def _read(self, stream, is_stdout: bool) -> None:
        for line in stream:
            line = line.rstrip("\n")
            (self.out if is_stdout else self.err).append(line)
            if is_stdout:
                self.lines.put(line)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def expect(self, prefix: str, timeout: float = 15.0) -> str:
        """The next stdout line starting with `prefix`; fails the test after `timeout` s."""
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            try:
                line = self.lines.get(timeout=left)
            except queue.Empty:
                break
            if line.startswith(prefix):
                return line
        pytest.fail(f"{self.args!r}: no line starting {prefix!r} within {timeout} s "
                    f"(rc={self.proc.poll()}, stdout={self.out[-5:]}, stderr={self.err[-5:]})")

    def wait(self, timeout: float = 15.0) -> int:
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{self.args!r} still running after {timeout} s")
        for t in self._readers:
            t.join(timeout=2)
        return rc

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass
        _live_children.discard(self)


@pytest.fixture
def free_port() -> int:
    return find_free_port()


@pytest.fixture
def spawn():
    """spawn(args) -> Child; every child is killed at teardown, pass or fail."""
    children: list[Child] = []

    def start(args: list[str], env: dict[str, str] | None = None) -> Child:
        child = Child([str(a) for a in args], env=env)
        children.append(child)
        return child

    yield start
    for child in children:
        child.kill()


@pytest.fixture
def start_router(spawn):
    """start_router(*extra_args) -> endpoint of a new router process on a free port."""
    def start(*extra: str) -> str:
        endpoint = f"tcp/127.0.0.1:{find_free_port()}"
        child = spawn([sys.executable, "-m", "swarm.bus", "--listen", endpoint, *extra])
        child.expect("router listening on", timeout=20)
        return endpoint
    return start


@pytest.fixture
def router(start_router) -> str:
    """A router process on a free loopback port; its endpoint."""
    return start_router()


def pytest_collection_modifyitems(config, items):
    # The suite runs on two xdist workers (pyproject addopts). Tests that measure or bound
    # wall-clock time share one group, so one worker runs them one after another and never two
    # side by side; the other worker takes the rest (lockstep runs, whose results do not depend
    # on load, and the unit tests).
    for item in items:
        if item.get_closest_marker("timing") is not None:
            item.add_marker(pytest.mark.xdist_group("timing"))
