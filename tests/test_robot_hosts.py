"""Robot hosts: K robots in one process and Zenoh session (`swarm up --robots-per-process K`,
`swarm robots --per-process K`, agents/host.py). A hosted run's truth is the one process per
robot run's, byte for byte; `swarm kill ID` ends that robot alone; a host killed is its
robots lost, and the supervisor re-plans."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest

from swarm import messages as m
from swarm.recording import samples
from tests.helpers import ROOT, find_free_port, swarm, swarm_pids, up, wait_for
from tests.helpers.runs import LEADERS_SCENARIO, truth_digest

# timing: a lockstep run repeats only if no bounded wait runs out (tests/test_lockstep_leaders)
pytestmark = [pytest.mark.e2e, pytest.mark.timing]

REALTIME = ["--n", "6", "--formation", "hexagon", "--clock", "realtime", "--seed", "1"]


def run_up(spawn, tmp_path, name: str, *args: str) -> tuple[int, str]:
    rec = tmp_path / f"{name}.mcap"
    child = up(spawn, find_free_port(), *args, "--record", str(rec))
    assert child.wait(timeout=90) == 0, child.err[-10:]
    assert not [line for line in child.err if "no broadcast of robot" in line], child.err[-5:]
    return truth_digest(rec)


def test_hosted_truth_equals_one_process_per_robot(spawn, tmp_path):
    """The leaders change twice (a new S, a kill of robot 2, who shares a host with 1)."""
    sc = tmp_path / "s.toml"
    sc.write_text(LEADERS_SCENARIO)
    single = run_up(spawn, tmp_path, "single", "--scenario", str(sc))
    assert single[0] == 250
    assert run_up(spawn, tmp_path, "hosts2", "--scenario", str(sc),
                  "--robots-per-process", "2") == single
    assert run_up(spawn, tmp_path, "host5", "--scenario", str(sc),
                  "--robots-per-process", "5") == single


def test_swarm_robots_per_process_repeats_the_run(spawn, tmp_path):
    """`swarm up --no-robots` and `swarm robots --per-process 3` for robots 1-6: the same
    truth as `swarm up` alone."""
    run = ["--scenario", str(ROOT / "scenarios" / "hexagon-random.toml"), "--duration", "4"]
    single = run_up(spawn, tmp_path, "single", *run)
    port = find_free_port()
    ep = f"tcp/127.0.0.1:{port}"
    router = spawn(swarm("router", "--listen", ep, "--clock", "lockstep"))
    router.expect("router listening on", timeout=20)
    rec = tmp_path / "split.mcap"
    world = spawn(swarm("up", "--connect", ep, "--no-robots", *run, "--record", str(rec),
                        "--quiet"))
    robots = spawn(swarm("robots", "--ids", "1-6", "--per-process", "3", *run, "--connect", ep,
                         "--quiet"))
    assert world.wait(90) == 0, world.err[-5:]
    assert robots.wait(30) == 0, robots.err[-5:]
    assert truth_digest(rec) == single


def alive(port: int) -> dict[int, bool]:
    """Each robot's liveness by `swarm status`; {} before the supervisor answers."""
    r = subprocess.run(swarm("status", "--json", "--connect", f"tcp/127.0.0.1:{port}"),
                       capture_output=True, text=True, timeout=30)
    if r.returncode != 0:
        return {}
    return {int(k): v["alive"] for k, v in json.loads(r.stdout)["robots"].items()}


def commands_after(rec, t_ns: int) -> dict[int, int]:
    """Commands each robot sent after log time t_ns."""
    out: dict[int, int] = {}
    for s in samples(rec, ["swarm/robot/*/cmd"]):
        if s.log_time > t_ns:
            rid = int(s.key.split("/")[2])
            out[rid] = out.get(rid, 0) + 1
    return out


def event_times(rec, kind: str) -> dict[int, int]:
    """The first log time of each robot's event `kind` during the run (the robots stopped
    at its end are lost too)."""
    out = {}
    for s in samples(rec, ["swarm/event"]):
        e = m.Event.from_wire(s.data)
        if e.ends_run():
            break
        if e.kind == kind and e.robot is not None:
            out.setdefault(e.robot, s.log_time)
    return out


def hosted_run(spawn, port: int, rec, ids: str):
    """A realtime run of six robots in hosts of three, every robot alive; the swarm up child
    and the host of `ids`'s command-line marker. 9 s: the kill comes once every robot is
    alive (some 2-4 s in), and the survivors' 50 commands after it take 1 s."""
    child = up(spawn, port, *REALTIME, "--duration", "9", "--robots-per-process", "3",
               "--record", str(rec))
    marker = f"robot --ids {ids} --connect tcp/127.0.0.1:{port}"
    wait_for(lambda: swarm_pids(marker), 30, f"the host of robots {ids}")
    wait_for(lambda: list(alive(port).values()) == [True] * 6, 30, "every robot alive")
    return child, marker


def test_kill_in_a_host_ends_that_robot_alone(spawn, free_port, tmp_path):
    rec = tmp_path / "kill.mcap"
    child, marker = hosted_run(spawn, free_port, rec, "1-3")
    host = swarm_pids(marker)
    r = subprocess.run(swarm("kill", "2", "--connect", f"tcp/127.0.0.1:{free_port}"),
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 0 and "killed robot 2" in r.stdout, r.stderr
    wait_for(lambda: alive(free_port).get(2) is False, 10, "robot 2 gone")
    st = alive(free_port)
    assert st == {1: True, 2: False, 3: True, 4: True, 5: True, 6: True}, st
    assert swarm_pids(marker) == host  # the host goes on
    assert child.wait(timeout=60) == 0, child.err[-10:]
    lost = event_times(rec, "robot_lost")
    assert set(lost) == {2}, lost
    # the host's other robots kept answering their sensors; robot 2 said nothing more
    # (a command already on its way when the order came may still be recorded)
    after = commands_after(rec, lost[2] + 200_000_000)
    print(f"commands after robot 2 was lost: {after}")
    assert after.get(2, 0) == 0 and after.get(1, 0) > 50 and after.get(3, 0) > 50, after


def test_sigkill_of_a_host_is_its_robots_lost_and_a_replan(spawn, free_port, tmp_path):
    rec = tmp_path / "host.mcap"
    child, marker = hosted_run(spawn, free_port, rec, "4-6")
    for pid in swarm_pids(marker):
        os.kill(pid, signal.SIGKILL)
    wait_for(lambda: alive(free_port) == {1: True, 2: True, 3: True, 4: False, 5: False,
                                          6: False}, 10, "robots 4-6 lost")
    assert child.wait(timeout=60) == 0, child.err[-10:]
    lost = event_times(rec, "robot_lost")
    assert set(lost) == {4, 5, 6}, lost
    forms = [(s.log_time, m.FormationMsg.from_wire(s.data)) for s in samples(rec, ["swarm/formation"])]
    last = [f for t, f in forms if t >= max(lost.values())]
    assert last and not {4, 5, 6} & set(last[-1].teams[0]["rows"]), last[-1:]
    after = commands_after(rec, max(lost.values()))
    print(f"commands after robots 4-6 were lost: {after}")
    assert after.get(1, 0) > 50


@pytest.mark.parametrize("argv, line", [
    (["up", "--n", "6", "--robots-per-process", "0"], "--robots-per-process: must be >= 1, got 0"),
    (["robots", "--ids", "1-3", "--per-process", "-1"], "--per-process: must be >= 1, got -1"),
])
def test_bad_per_process_exits_2(argv, line):
    r = subprocess.run([sys.executable, "-m", "swarm.cli", *argv], capture_output=True,
                       text=True, timeout=30, cwd=ROOT)
    assert r.returncode == 2 and line in r.stderr, r.stderr
