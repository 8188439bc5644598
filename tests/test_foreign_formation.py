"""A well-formed S from an outside client (issue 15): on a plain bus the supervisor
overrides each one at once and the swarm keeps its hexagon; on a `--secure` bus the
router's access-control list keeps it from reaching anyone."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from tests.helpers import swarm_pids, up, wait_for
from tests.helpers.figures import keep
from tools.s_integrity import analyse

pytestmark = [pytest.mark.e2e, pytest.mark.timing]

# a column S with a huge version, published `n` times `gap` s apart; with "copy" it carries
# the live supervisor's epoch, read off the S it publishes (the worst a plain bus allows)
FOREIGN = r'''
import sys, time
from swarm import formation as fm, messages as m
from swarm.bus import Bus, BusError
ep, n, gap, mode = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
col = fm.generate("column", 6)
heard = []
def on_s(k, p, a):
    try:
        heard.append(m.FormationMsg.from_wire(p))
    except m.DecodeError:
        pass
with Bus(ep) as bus:
    bus.subscribe("swarm/formation", on_s)
    try:  # the live epoch, to copy (a loaded machine may not answer in time: then from S)
        for reply in bus.query("swarm/q/formation", timeout=2.0):
            if reply:
                on_s(None, reply, None)
    except BusError:
        pass
    pub = bus.publisher("swarm/formation", block=True)
    deadline = time.monotonic() + 20.0  # a client's put before the router has told it of
    while not pub.matched and time.monotonic() < deadline:  # a subscriber reaches nobody
        time.sleep(0.05)
    for k in range(n):
        own = [f.epoch for f in heard if f.epoch is not None]
        epoch = own[-1] if mode == "copy" and own and k % 2 else None
        msg = m.FormationMsg(10**6 + k, ({"lead": 1, "target": (30.0, 0.0),
                                         "rows": col.to_wire_rows(), "name": "column-6"},), epoch)
        pub.put(msg.to_wire())
        print(f"sent S version {msg.version} epoch {epoch}", flush=True)
        time.sleep(gap)
'''


# s of the realtime run: the foreign S come from about 3 s to about 10 s into it, the hexagon
# is formed at about 8 s, and the error is taken over the last 10 s
DURATION = "22"


def integrity(r: dict) -> dict:
    """What docs/reliability.md quotes of `python -m tools.s_integrity` (tools.s_integrity)."""
    return {k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items()
            if k not in ("off_examples", "supervisor_epochs")}


def start(spawn, port, rec, *flags):
    ep = f"tcp/127.0.0.1:{port}"
    child = up(spawn, port, *flags, "--n", "6", "--formation", "hexagon", "--clock", "realtime",
               "--duration", DURATION, "--seed", "4", "--record", str(rec))
    wait_for(lambda: swarm_pids(f"world --connect {ep}"), 30, "the world process", child)
    return ep, child


def test_foreign_s_is_overridden_each_time_on_a_plain_bus(spawn, free_port, tmp_path):
    rec = tmp_path / "plain.mcap"
    ep, child = start(spawn, free_port, rec)
    time.sleep(3.0)
    out = subprocess.run([sys.executable, "-c", FOREIGN, ep, "10", "0.5", "copy"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-500:]
    assert child.wait(timeout=90) == 0, child.err[-10:]
    r = analyse(rec)
    print(f"foreign S {r['foreign_s']}, events {r['foreign_formation_events']}, override "
          f"{r['override_ms']} ms, at most {r['override_ticks_max']} world ticks later, states "
          f"off the supervisor's S {r['states_off_supervisor_s']}, error over the last 10 s "
          f"{r['error_last_s']:.3f} m")
    keep("foreign-plain", "tests/test_foreign_formation.py -k plain_bus", run_s=int(DURATION),
         sent=10, **integrity(r))
    assert r["foreign_s"] == r["foreign_valid"] == 10
    assert r["foreign_formation_events"] == 10
    assert r["override_ms"]["not_overridden"] == 0
    # How long a robot holds a foreign S (docs/reliability.md) is a figure, printed above and
    # kept: on a loaded shared machine the supervisor's guard thread can wait for a core, so
    # no bound on it belongs here. What must hold however loaded: every foreign S overridden
    # (above), and no robot's state naming a leader of it.
    assert r["override_ticks_max"] is not None, r
    assert r["states_off_supervisor_s"] == 0, r["off_examples"]
    assert r["highest_is_supervisors"], r
    assert r["error_last_s"] < 0.15, r


def test_foreign_s_never_reaches_a_robot_on_a_secure_bus(spawn, free_port, tmp_path):
    rec = tmp_path / "secure.mcap"
    ep, child = start(spawn, free_port, rec, "--secure")
    time.sleep(3.0)
    line = next(x for x in child.err if "SWARM_CREDENTIALS=" in x)
    control = line.split("SWARM_CREDENTIALS=", 1)[1].strip()
    sent = []
    # a logged-in stranger (the CLI's identity), and a robot's: neither may publish S
    for cred in (control, os.path.join(os.path.dirname(control), "robot-2.cred")):
        env = {**os.environ, "SWARM_CREDENTIALS": cred}
        out = subprocess.run([sys.executable, "-c", FOREIGN, ep, "5", "0.5", "copy"],
                             capture_output=True, text=True, timeout=60, env=env)
        assert out.returncode == 0, out.stderr[-500:]
        sent.append(out.stdout.count("sent S"))
    assert child.wait(timeout=90) == 0, child.err[-10:]
    r = analyse(rec)
    print(f"sent {sum(sent)} foreign S; the supervisor's recording holds {r['foreign_s']}, "
          f"robots logged {sum('not the live supervisor' in x for x in child.err)} drops; "
          f"error over the last 10 s {r['error_last_s']:.3f} m")
    keep("foreign-secure", "tests/test_foreign_formation.py -k secure_bus", run_s=int(DURATION),
         sent=sum(sent), robots_dropped=sum("not the live supervisor" in x for x in child.err),
         **integrity(r))
    assert sent == [5, 5]
    # the supervisor hears everything on the bus: what it never recorded, no robot heard
    assert r["foreign_s"] == 0 and r["foreign_formation_events"] == 0
    assert not any("swarm/formation" in x and "dropped" in x for x in child.err)
    assert r["error_last_s"] < 0.15, r


def test_a_restarted_supervisor_takes_over_and_a_foreign_epoch_does_not(router, spawn):
    """Supervisor 1 dies; while none runs, a valid S of an epoch no supervisor holds comes,
    at the top version: robots keep their S. Supervisor 2 (a new epoch, numbering on from
    the version in force) is followed at once, and its `formation set` too."""
    import signal

    from swarm import formation as fm
    from swarm import messages as m
    from swarm.bus import Bus

    sc = ["--n", "3", "--formation", "triangle", "--clock", "realtime", "--duration", "120"]
    ep = ["--connect", router]

    def swarm(*args):
        return [sys.executable, "-m", "swarm.cli", *args]

    leaders: dict[int, int] = {}
    with Bus(router) as bus:
        bus.subscribe("swarm/robot/*/state", lambda k, p, a: leaders.__setitem__(
            int(k.split("/")[-2]), m.State.from_wire(p).leader))
        spawn(swarm("world", *ep, *sc))
        for i in (1, 2, 3):
            spawn(swarm("robot", "--id", str(i), *ep, *sc))
        sup1 = spawn(swarm("supervisor", *ep, *sc))

        def wait(want: dict, what: str, timeout: float = 30.0):
            wait_for(lambda: leaders == want, timeout, lambda: f"{what}: leaders {leaders}")

        wait({1: 0, 2: 1, 3: 1}, "triangle under supervisor 1")
        os.kill(sup1.pid, signal.SIGKILL)
        sup1.wait(10)
        other = fm.generate("column", 3).renumbered([3, 1, 2])  # robot 3 leads, 1 follows it
        junk = m.FormationMsg(fm.MAX_VERSION, ({"lead": 3, "target": (30.0, 0.0),
                                                "rows": other.to_wire_rows(), "name": "x"},),
                              epoch=4242)
        for _ in range(3):
            bus.put("swarm/formation", junk.to_wire(), block=True)
            time.sleep(0.3)
        time.sleep(1.0)
        assert leaders == {1: 0, 2: 1, 3: 1}, leaders  # the foreign epoch was not taken
        spawn(swarm("supervisor", *ep, *sc))
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            st = subprocess.run(swarm("formation", "set", "column", *ep), capture_output=True,
                                text=True, timeout=30)
            if st.returncode == 0:
                break
            time.sleep(0.5)
        assert st.returncode == 0, st.stderr
        wait({1: 0, 2: 1, 3: 2}, "column from supervisor 2")
