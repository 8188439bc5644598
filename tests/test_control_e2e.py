"""Supervisor control on running swarms: kill, re-plan, formation set, failure detection."""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import numpy as np
import pytest

from swarm import messages as m
from swarm.bus import Bus
from swarm.recording import error_series, load, samples
from swarm.topics import Topics
from tests.helpers import swarm, swarm_pids, up, wait_for
from tests.helpers.figures import keep

pytestmark = pytest.mark.e2e


def cli(spawn, port, *args):
    c = spawn(swarm(*args, "--connect", f"tcp/127.0.0.1:{port}"))
    rc = c.wait(timeout=30)
    return rc, "\n".join(c.out), "\n".join(c.err)


@pytest.mark.timing
def test_kill_lead_realtime_replans_and_reforms(spawn, free_port, tmp_path):
    """Robot 1, the lead, killed from the command line some 10 s into a realtime hexagon
    (formed at about 8 s): the supervisor re-plans within 100 ms of the loss, with a new lead,
    and the survivors' error is printed over the 10 s or so the run goes on."""
    rec = tmp_path / "kill.mcap"
    child = up(spawn, free_port, "--n", "6", "--formation", "hexagon", "--clock", "realtime",
               "--duration", "25", "--record", str(rec))
    ep = f"tcp/127.0.0.1:{free_port}"
    wait_for(lambda: swarm_pids(f"robot --id 6 --connect {ep}"), 30, "robots")
    time.sleep(10)
    rc, out, err = cli(spawn, free_port, "kill", "1")
    assert rc == 0 and "killed robot 1" in out, err
    rc, out, err = cli(spawn, free_port, "status", "--json")
    st = json.loads(out)
    assert st["robots"]["1"]["alive"] is False and st["robots"]["2"]["alive"] is True
    assert child.wait(timeout=90) == 0
    lost = [s for s in samples(rec, ["swarm/event"])
            if (e := m.Event.from_wire(s.data)).kind == "robot_lost" and e.robot == 1]
    forms = [(s.log_time, m.FormationMsg.from_wire(s.data)) for s in samples(rec, ["swarm/formation"])]
    after = [(lt, f) for lt, f in forms if lt >= lost[0].log_time]
    assert after, "no new S after the lead robot was lost"
    delay_ms = (after[0][0] - lost[0].log_time) / 1e6
    print(f"new S {delay_ms:.1f} ms after the loss was detected; new lead {after[0][1].teams[0]['lead']}")
    assert delay_ms < 100 and after[0][1].teams[0]["lead"] != 1
    run = load(rec)
    t, e = map(np.array, error_series(run))
    t_kill = next(ev.t for ev in run.events if ev.kind == "robot_lost" and ev.robot == 1)
    late = e[t > t_kill]
    # realtime convergence depends on how loaded the machine is, so it is printed here and
    # asserted on the deterministic lockstep run below
    print(f"survivors' error: {late.max():.3f} m at worst, {late[-1]:.3f} m "
          f"{t[-1] - t_kill:.1f} s after the kill (at {t_kill:.1f} s)")


def test_lead_failure_lockstep_reforms_within_30s(spawn, free_port, tmp_path):
    """Sect. 5.1.4 with automatic re-planning: hex1, lead robot killed at t = 40 s."""
    rec = tmp_path / "lf.mcap"
    child = up(spawn, free_port, "--scenario", "scenarios/leader-failure-reassign.toml",
               "--duration", "70", "--record", str(rec))
    assert child.wait(timeout=120) == 0, child.err[-5:]
    run = load(rec)
    t, e = map(np.array, error_series(run))
    new = [f for _, f in run.formations if f.teams[0]["lead"] != 1]
    assert new and 1 not in new[0].teams[0]["rows"]
    assert e[(t > 35) & (t < 40)].mean() < 0.15  # formed before the failure
    back = e[(t > 40) & (t <= 70)]
    print(f"after the kill: worst {back.max():.3f} m, at 70 s {back[-1]:.3f} m")
    assert back[-1] < 0.15


def hex1_with_event(spawn, port, tmp_path, duration: float, event: str):
    """A lockstep S_hex1 run from a line start with one scenario event; its recording."""
    sc = tmp_path / "scenario.toml"
    sc.write_text(f'duration = {duration}\nclock = "lockstep"\n[[team]]\nformation = "hex1"\n'
                  'robots = [1, 2, 3, 4, 5, 6]\ntarget = [30.0, 0.0]\n'
                  f'start = {{ layout = "line", order = "slots" }}\n[[event]]\n{event}\n')
    rec = tmp_path / "run.mcap"
    child = up(spawn, port, "--scenario", str(sc), "--record", str(rec))
    assert child.wait(timeout=90) == 0, child.err[-5:]
    return load(rec)


def test_mid_chain_kill_reparents_followers(spawn, free_port, tmp_path):
    run = hex1_with_event(spawn, free_port, tmp_path, 12.0, "t = 5.0\nkill = 2")
    last = max((f for _, f in run.formations), key=lambda f: f.version)
    rows = last.teams[0]["rows"]
    assert 2 not in rows and rows[4][0] != 2  # robot 4 followed robot 2
    assert all(r[0] in rows or r[0] == 0 for r in rows.values())
    # every robot's state names a live leader from the tick after the re-plan on
    t_new = next(ft for ft, f in run.formations if 2 not in f.teams[0]["rows"])
    for rid, states in run.states.items():
        assert all(s.leader != 2 for s in states if s.t > t_new + 0.1), rid


def test_removed_lead_robot_leaves_the_arena(spawn, free_port, tmp_path):
    """Scenario event `remove`: killed, and its body taken out of the world at that tick."""
    run = hex1_with_event(spawn, free_port, tmp_path, 4.0, "t = 2.0\nremove = 1")
    kill = next(e for e in run.events if e.kind == "kill")
    assert kill.robot == 1 and kill.info.get("removed") is True
    assert all(1 in tr.robots for tr in run.truth if tr.t < 2.0 - 1e-9)
    assert all(1 not in tr.robots for tr in run.truth if tr.t > 2.0 + 1e-9)
    assert run.truth[-1].t > 3.9 and sorted(run.truth[-1].robots) == [2, 3, 4, 5, 6]
    last = max((f for _, f in run.formations), key=lambda f: f.version)
    assert last.teams[0]["lead"] != 1 and 1 not in last.teams[0]["rows"]


@pytest.mark.timing
def test_invalid_formation_set_is_refused(spawn, free_port, tmp_path):
    child = up(spawn, free_port, "--n", "3", "--formation", "triangle", "--clock", "realtime",
               "--duration", "30")
    ep = f"tcp/127.0.0.1:{free_port}"
    wait_for(lambda: swarm_pids(f"robot --id 3 --connect {ep}"), 30, "robots")

    def all_alive():
        rc, out, _ = cli(spawn, free_port, "status", "--json")
        return rc == 0 and all(r["alive"] for r in json.loads(out)["robots"].values())

    wait_for(all_alive, 30, "all robots alive")
    bad = tmp_path / "cycle.toml"
    bad.write_text("rows = [[0, 0, 1], [3, 0.5, 1], [2, 0.1, 1]]\n")
    v0 = json.loads(cli(spawn, free_port, "status", "--json")[1])["version"]
    rc, out, err = cli(spawn, free_port, "formation", "set", str(bad))
    assert rc == 2 and "row 2" in err
    rc, out, err = cli(spawn, free_port, "formation", "set", "hexagon")
    assert rc == 2 and "needs 6 robots" in err
    assert json.loads(cli(spawn, free_port, "status", "--json")[1])["version"] == v0
    rc, out, err = cli(spawn, free_port, "formation", "set", "line")
    assert rc == 0 and "line" in out
    assert json.loads(cli(spawn, free_port, "status", "--json")[1])["version"] == v0 + 1
    # `swarm stop`: the robot halts (its motors fail) but its process stays alive
    rc, out, err = cli(spawn, free_port, "stop", "2")
    assert rc == 0 and "robot 2: stop" in out
    speeds = []

    def on_truth(key, payload, att):
        speeds.append(m.Truth.from_wire(payload).robots[2][3])

    time.sleep(0.5)
    with Bus(f"tcp/127.0.0.1:{free_port}") as bus:
        bus.subscribe(Topics().truth, on_truth)
        time.sleep(1.0)
    assert speeds and max(abs(v) for v in speeds) == 0.0
    st = json.loads(cli(spawn, free_port, "status", "--json")[1])
    assert st["robots"]["2"]["alive"] is True
    rc, out, err = cli(spawn, free_port, "kill", "9")
    assert rc == 2 and "robot 9 is not in the swarm" in err
    child.proc.send_signal(signal.SIGTERM)
    assert child.wait(timeout=30) == 0


@pytest.mark.timing
def test_failure_detection_times(spawn, free_port):
    """SIGKILL of a robot 20 times: time to the supervisor's robot_lost event; then SIGSTOP,
    declared lost within the lease plus a margin, and back after SIGCONT."""
    ep = f"tcp/127.0.0.1:{free_port}"
    child = up(spawn, free_port, "--n", "3", "--formation", "triangle", "--clock", "realtime",
               "--duration", "300")
    marker = f"robot --id 3 --connect {ep}"
    events: list[tuple[str, int | None, float]] = []
    cond = threading.Condition()

    def on_event(key, payload, att):
        e = m.Event.from_wire(payload)
        with cond:
            events.append((e.kind, e.robot, time.monotonic()))
            cond.notify_all()

    def wait_kind(kind, since, timeout):
        deadline = time.monotonic() + timeout
        with cond:
            while time.monotonic() < deadline:
                for k, r, ts in events:
                    if k == kind and r == 3 and ts >= since:
                        return ts
                cond.wait(0.1)
        pytest.fail(f"no {kind} for robot 3 after {since}: {events}")

    delays = []
    t_kill = 0.0
    # the launcher starts its children once its router listens: only then connect (a
    # loaded machine can take more than the bus's 2 s to bring the router up)
    wait_for(lambda: swarm_pids(marker), 60, "robot 3", child)
    with Bus(ep) as bus:
        bus.subscribe(Topics().event, on_event)
        alive = Topics().alive("robot", 3)
        for k in range(20):
            wait_for(lambda: bus.alive_now(alive, timeout=0.5), 30, "robot 3's token")
            if k == 0:
                time.sleep(2.0)  # the supervisor has seen it come up
            else:
                wait_kind("robot_up", t_kill, 20)
            pid = wait_for(lambda: swarm_pids(marker), 20, "robot 3")[0]
            t_kill = time.monotonic()
            os.kill(pid, signal.SIGKILL)
            delays.append(wait_kind("robot_lost", t_kill, 10) - t_kill)
            spawn(swarm("robot", "--id", "3", "--connect", ep, "--n", "3", "--formation",
                        "triangle", "--clock", "realtime", "--duration", "300"))
        d = np.array(delays) * 1e3
        print(f"\nSIGKILL -> robot_lost over {len(d)} kills: p50 {np.percentile(d, 50):.1f} ms, "
              f"p99 {np.percentile(d, 99):.1f} ms")
        assert len(d) == 20
        wait_kind("robot_up", t_kill, 20)
        pid = swarm_pids(marker)[0]
        t0 = time.monotonic()
        os.kill(pid, signal.SIGSTOP)
        try:
            lost = wait_kind("robot_lost", t0, 10) - t0
        finally:
            os.kill(pid, signal.SIGCONT)
        print(f"SIGSTOP -> robot_lost after {lost * 1e3:.0f} ms (lease 1000 ms)")
        assert lost < 1.0 + 0.5
        back = wait_kind("robot_up", t0 + lost, 15) - t0
        print(f"SIGCONT -> robot_up again {back * 1e3:.0f} ms after the freeze began")
        keep("failure-detection", "tests/test_control_e2e.py::test_failure_detection_times",
             sigkill_kills=len(d), sigkill_lost_p50_ms=round(float(np.percentile(d, 50)), 1),
             sigkill_lost_p99_ms=round(float(np.percentile(d, 99)), 1), lease_ms=1000,
             sigstop_lost_ms=round(lost * 1e3), sigcont_up_after_freeze_ms=round(back * 1e3))
    child.proc.send_signal(signal.SIGTERM)
    assert child.wait(timeout=30) == 0
