"""What the test modules share, in one place: the repository's root, free ports, the one poll
helper, child processes whose output is collected, and starting a swarm.

Test modules import from here (and the modules beside it), never from one another; conftest.py
builds its fixtures on these. tests/test_layers.py checks both.

- recordings.py: the recordings tests share (a synthetic one, truth on disk, why two runs differ)
- runs.py: whole runs to compare (one `swarm up`, or split over router, up and robots)
- messages.py: sample messages of every wire type; messages_reference.py: the old checkers
- npm.py: the node packages some tests drive; bus_child.py: child processes for test_bus.py
- figures.py: what a test measured, kept as JSON for the page that quotes it (SWARM_FIGURES)
"""

from __future__ import annotations

import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]

_live_children: set[Child] = set()


def ctrl_c_as_from_a_terminal() -> None:
    """A child's SIGINT as a command typed at a terminal has it (a Popen preexec_fn). A
    test run started in the background by a non-interactive shell (`pytest &`, as some CI
    wrappers do) ignores SIGINT, every child inherits that, and a Python child then never
    installs its KeyboardInterrupt: the Ctrl-C tests would fail, testing nothing."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def find_free_port() -> int:
    # Bound then released: another process could take it in between, acceptable on a
    # test machine and far simpler than passing sockets around.
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(pred: Callable[[], Any], timeout: float, what: str | Callable[[], str],
             child: Child | None = None, every: float = 0.1) -> Any:
    """Call `pred` every `every` s until it returns something truthy, and return that. After
    `timeout` s the test fails naming `what` (a string, or a function giving one, for
    diagnostics read only then), with the last lines of `child`'s stderr if given."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if got := pred():
            return got
        time.sleep(every)
    said = what() if callable(what) else what
    how = "" if child is None else (f" (rc={child.proc.poll()}, stdout={child.out[-5:]}, "
                                    f"stderr={child.err[-8:]})")
    pytest.fail(f"timed out after {timeout:g} s waiting for {said}{how}")


class Child:
    """A subprocess whose stdout and stderr lines are collected by threads, so reading with a
    timeout never blocks and a chatty child never fills a pipe."""

    def __init__(self, args: list[str], env: dict[str, str] | None = None,
                 cwd: Path | None = None):
        self.args = args
        self.proc = subprocess.Popen(
            args, cwd=cwd or ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True, env={**os.environ, **(env or {})},
            preexec_fn=ctrl_c_as_from_a_terminal)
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


# --- a swarm ---------------------------------------------------------------------------------


def swarm(*args: str) -> list[str]:
    """The command line of `swarm ARGS` run by this interpreter."""
    return [sys.executable, "-m", "swarm.cli", *args]


def swarm_pids(marker: str) -> list[int]:
    """Processes of ours whose command line carries the marker (the run's port)."""
    out = subprocess.run(["pgrep", "-f", marker], capture_output=True, text=True).stdout
    return [int(p) for p in out.split() if int(p) != os.getpid()]


def up(spawn, port: int, *args: str):
    """`swarm up ARGS` listening on loopback `port`, quiet, as a child of `spawn`."""
    return spawn(swarm("up", "--listen", f"tcp/127.0.0.1:{port}", "--quiet", *args))
