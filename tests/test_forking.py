"""Robot processes forked from the launcher (swarm/cli/forking.py): a child is the process
a spawn gives, its exit and its signals seen as subprocess.Popen shows them."""

import os
import signal
import subprocess
import sys
import threading

import pytest

from swarm.cli import forking

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="forking is Linux's")


def test_a_forked_robot_command_exits_as_a_spawned_one():
    """`swarm robot` naming a robot the scenario has not: the one-line error, exit 2."""
    child = forking.fork(["robot", "--id", "9", "--n", "3", "--connect", "tcp/127.0.0.1:1"])
    assert child.wait(60) == 2 and child.poll() == 2
    ok = forking.fork(["robot", "--help"])
    assert ok.wait(60) == 0


def _report(path):
    def main(argv):
        with open(path, "w") as f:
            f.write(f"{os.environ.get('SWARM_TEST_X')} {os.getsid(0) == os.getpid()} "
                    f"{os.getppid()} {' '.join(argv)}")
        return 7
    return main


def test_the_child_has_its_session_its_environment_and_its_command(tmp_path):
    out = tmp_path / "child.txt"
    child = forking.fork(["robot", "--id", "4"], {"SWARM_TEST_X": "yes"}, main=_report(out))
    assert child.wait(60) == 7
    env, leader, ppid, argv = out.read_text().split(" ", 3)
    assert (env, leader, int(ppid), argv) == ("yes", "True", os.getpid(), "robot --id 4")
    assert "SWARM_TEST_X" not in os.environ  # set in the child only


def test_wait_times_out_and_signals_end_the_child():
    child = forking.fork(["robot"], main=lambda argv: signal.pause())
    with pytest.raises(subprocess.TimeoutExpired):
        child.wait(0.2)
    assert child.poll() is None
    child.terminate()  # the launcher's handlers are not the child's: SIGTERM ends it
    assert child.wait(60) == -signal.SIGTERM
    child.kill()  # an ended child: nothing to signal, no error
    assert child.returncode == -signal.SIGTERM


def test_not_usable_with_a_second_thread_or_a_session(monkeypatch):
    monkeypatch.delenv("SWARM_FORK", raising=False)
    assert forking.usable()
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        assert not forking.usable()
    finally:
        stop.set()
        t.join()
    monkeypatch.setenv("SWARM_FORK", "0")
    assert not forking.usable()
    monkeypatch.delenv("SWARM_FORK")
    from swarm import bus

    monkeypatch.setattr(bus, "sessions_opened", 1)
    assert not forking.usable()
