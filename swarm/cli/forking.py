"""Robot processes forked from the command that starts them, instead of started afresh.

A robot process spends most of its start-up importing (Python, numpy, zenoh, msgspec, our
kernel: about 0.2 s of CPU each), and `swarm up` starts all of them at once on cores shared
with the router, the world and the supervisor. Forked from a launcher that has imported
all of that once, each robot starts with it in place and shares those pages with its
siblings until it writes them. A child is still a process of its own, in a session of its
own, with the command line the spawned one had (`ps`, `pgrep -f "robot --id 3"`), its own
Zenoh session opened after the fork, and the launcher's child (os.waitpid), ending with it.

Forking is only safe from a process with one thread that has opened no Zenoh session
(zenoh's runtime starts its threads with the first session, and a fork copies none of
them); `usable()` says whether that holds, and the launcher spawns as before otherwise.
`SWARM_FORK=0` turns it off.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
import traceback

from swarm.stop_signals import SIGNALS

# what a robot process imports (agents/host.py and what it pulls in), loaded once here
WARM = ("agents.host", "swarm.bus")
PR_SET_PDEATHSIG = 1


def usable() -> bool:
    bus = sys.modules.get("swarm.bus")
    return (os.environ.get("SWARM_FORK", "1") != "0" and sys.platform == "linux"
            and hasattr(os, "fork") and not getattr(bus, "sessions_opened", 0)
            and threading.active_count() == 1)


class Forked:
    """A forked child, as much of subprocess.Popen as the launcher uses of one."""

    def __init__(self, pid: int, args: list[str]):
        self.pid, self.args = pid, args
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:  # reaped elsewhere: it has ended, how is unknown
                self.returncode = 255
            else:
                if pid:
                    self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() >= deadline:
                raise subprocess.TimeoutExpired(self.args, timeout)
            time.sleep(0.01)
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def warm() -> None:
    """Import what a robot process imports, once, before the first fork."""
    import importlib

    for name in WARM:
        importlib.import_module(name)


def fork(argv: list[str], env: dict[str, str] | None = None, main=None) -> Forked:
    """Start `python -m swarm.cli <argv>` as a forked child: the same process a spawn
    would give (its command line, a session of its own, stdin and stdout on /dev/null,
    stderr shared, SIGTERM when the launcher dies), without its imports. `main` (tests):
    run main(argv) instead of swarm.cli's."""
    if main is None:
        warm()
    title = " ".join([sys.executable, "-m", "swarm.cli", *argv])
    parent = os.getpid()
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid:
        return Forked(pid, ["swarm", *argv])
    code = 1
    try:
        _become_child(parent, title, env or {})
        if main is None:
            from swarm.cli import main
        code = main(argv)
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 1
    except BaseException:  # noqa: BLE001 - what a spawned process would print, then exit 1
        traceback.print_exc()
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


def _become_child(parent: int, title: str, env: dict[str, str]) -> None:
    for sig in (*SIGNALS, signal.SIGCHLD):  # the launcher's handlers are not ours
        signal.signal(sig, signal.SIG_DFL)
    os.setsid()
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass
    if os.getppid() != parent:  # the launcher ended before the line above
        os._exit(1)
    null = os.open(os.devnull, os.O_RDWR)
    os.dup2(null, 0)
    os.dup2(null, 1)
    os.close(null)
    os.environ.update(env)
    try:
        import setproctitle

        setproctitle.setproctitle(title)
    except ImportError:
        pass
