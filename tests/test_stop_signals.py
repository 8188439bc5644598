"""swarm/stop_signals.py: a stop signal's action runs off the main thread (a handler setting
an Event the main thread is inside can deadlock the process), and once per signal."""

import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import os, signal, threading
    from swarm import stop_signals

    done, seen = threading.Event(), []

    def action():
        seen.append(threading.current_thread() is threading.main_thread())
        done.set()

    previous = stop_signals.on_stop(action)
    for sig in (signal.SIGTERM, signal.SIGINT):
        done.clear()
        os.kill(os.getpid(), sig)
        assert done.wait(10), "the action never ran"
    print(seen, sorted(int(s) for s in previous))
""")


def test_a_stop_signal_runs_its_action_off_the_main_thread():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-1000:]
    seen, previous = out.stdout.strip().split("] ")
    assert seen == "[False, False"  # twice, on a thread of its own each time
    assert previous == "[2, 15]"  # the handlers it replaced, to be put back
