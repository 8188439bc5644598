"""Whole swarms as real processes over real Zenoh on loopback (`swarm up`)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import time

import msgpack
import numpy as np
import pytest

from swarm.recording import error_series, load, samples
from tests.helpers import find_free_port, swarm, swarm_pids, up
from tests.helpers.figures import keep

pytestmark = pytest.mark.e2e


def test_lockstep_hexagon_converges_and_records(spawn, free_port, tmp_path):
    rec = tmp_path / "run.mcap"
    child = up(spawn, free_port, "--n", "6", "--formation", "hexagon", "--clock", "lockstep",
               "--duration", "25", "--seed", "3", "--record", str(rec))
    assert child.wait(timeout=100) == 0, child.err[-10:]
    run = load(rec)
    ticks = [t.tick for t in run.truth]
    assert ticks == list(range(len(ticks))) and len(ticks) >= 1249
    t, e = map(np.array, error_series(run))
    assert e[t < 1].mean() > 0.3  # started out of formation
    assert e[t > 20].mean() < 0.15, e[t > 20].mean()
    kinds = {ev.kind for ev in run.events}
    assert {"formation", "robot_up", "world_stats"} <= kinds
    for rid in range(1, 7):
        assert run.counts[f"swarm/robot/{rid}/cmd"] >= 1249
    assert not swarm_pids(f"127.0.0.1:{free_port}")


def test_lockstep_repeats_exactly(spawn, tmp_path):
    truths = []
    for k in range(2):
        p = find_free_port()
        rec = tmp_path / f"r{k}.mcap"
        child = up(spawn, p, "--n", "4", "--formation", "wedge", "--clock", "lockstep",
                   "--duration", "6", "--seed", "7", "--record", str(rec))
        assert child.wait(timeout=60) == 0, child.err[-10:]
        truths.append([s.data for s in samples(rec, ["swarm/world/truth"])])
    assert len(truths[0]) == 300
    assert truths[0] == truths[1]


@pytest.mark.timing
def test_sigkill_follower_swarm_keeps_running(spawn, free_port, tmp_path):
    rec = tmp_path / "kill.mcap"
    # 12 s: the kill comes some 4-5 s in, and what is asserted after it needs 2 s of the run
    child = up(spawn, free_port, "--n", "6", "--formation", "hex1", "--clock", "realtime",
               "--duration", "12", "--seed", "1", "--record", str(rec))
    marker = f"robot --id 5 --connect tcp/127.0.0.1:{free_port}"
    deadline = time.monotonic() + 30
    while not swarm_pids(marker) and time.monotonic() < deadline:
        time.sleep(0.2)
    pids = swarm_pids(marker)
    assert pids, "robot 5 never started"
    # kill it only once the supervisor has seen it: a process killed before it has
    # announced itself was never up, and cannot be lost; and 4 s into the run, once the
    # supervisor has its re-planner: it imports it (scipy) in the background from 1 s after
    # its start (swarm/supervisor/supervisor.py, _import_replan), and a loss before that
    # waits for the import (seen: the new S 1.9 s after a loss at 1.1 s)
    ep = f"tcp/127.0.0.1:{free_port}"
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        r = subprocess.run(swarm("status", "--json", "--connect", ep), capture_output=True,
                           text=True, timeout=30)
        if r.returncode == 0 and (st := json.loads(r.stdout))["robots"]["5"]["alive"] \
                and st["t"] > 4.0:
            break
        time.sleep(0.3)
    os.kill(pids[0], signal.SIGKILL)
    assert child.wait(timeout=60) == 0, child.err[-10:]
    run = load(rec)
    lost = [e for e in run.events if e.kind == "robot_lost" and e.robot == 5]
    assert lost, [(e.kind, e.robot) for e in run.events]
    t_lost = lost[0].t
    end = run.truth[-1]
    assert end.t > t_lost + 2.0  # the rest went on
    # robot 4 (following robot 2, not 5) went on commanding to the end: its commands of the
    # ticks after the loss, against the world's ticks after it. Realtime: a robot late on a
    # loaded machine misses a tick's command now and then, so half of them, and its last
    # within 0.5 s of the world's (both generous; a robot that stopped misses them all)
    tick_lost = round(t_lost / run.info.dt)
    after = [t for t in run.ticks["swarm/robot/4/cmd"] if t > tick_lost]
    world_after = sum(tr.tick > tick_lost for tr in run.truth)
    print(f"robot 5 lost at {t_lost:.2f} s; robot 4: {len(after)} commands of the "
          f"{world_after} ticks after it, its last at tick {max(after, default=None)} of "
          f"{end.tick}")
    assert len(after) >= world_after / 2, (len(after), world_after)
    assert max(after) >= end.tick - round(0.5 / run.info.dt)
    # a new S without robot 5 came right after the loss: docs/failures.md has the re-plan
    # within the millisecond; within 0.5 s of simulated time here (25 ticks), as realtime
    # sim time follows a loaded machine's wall clock
    forms = [(t, f) for t, f in run.formations if all(5 not in team["rows"] for team in f.teams)]
    assert forms, "no S without robot 5"
    print(f"the first S without robot 5 at {forms[0][0]:.2f} s")
    assert t_lost - 1e-9 <= forms[0][0] <= t_lost + 0.5, (forms[0][0], t_lost)


@pytest.mark.parametrize("args,needle", [
    (["--formation", "hexagn"], "unknown name 'hexagn'"),
    (["--n", "0"], "--n"),
])
def test_bad_input_exits_2(spawn, free_port, args, needle):
    child = up(spawn, free_port, *args, "--duration", "1")
    assert child.wait(timeout=30) == 2
    assert needle in "\n".join(child.err)
    assert not swarm_pids(f"127.0.0.1:{free_port}")


def test_misspelt_scenario_key_exits_2(spawn, free_port, tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('duraton = 5\n[[team]]\nformation = "triangle"\nrobots = [1, 2, 3]\n')
    child = up(spawn, free_port, "--scenario", str(f))
    assert child.wait(timeout=30) == 2
    err = "\n".join(child.err)
    assert "duraton: unknown key" in err and len(child.err) == 1


def test_robot_id_outside_team_exits_2(spawn, free_port):
    child = spawn(swarm("robot", "--id", "9", "--n", "6", "--connect", f"tcp/127.0.0.1:{free_port}"))
    assert child.wait(timeout=30) == 2
    assert "--id: robot 9 is not in the scenario" in "\n".join(child.err)


def test_port_in_use_exits_2(spawn, free_port):
    with socket.socket() as s:
        s.bind(("127.0.0.1", free_port))
        s.listen()
        child = up(spawn, free_port, "--n", "3", "--formation", "triangle", "--duration", "1")
        assert child.wait(timeout=30) == 2
    assert f"tcp/127.0.0.1:{free_port} is in use" in "\n".join(child.err)
    assert not swarm_pids(f"127.0.0.1:{free_port}")


@pytest.mark.timing
def test_world_sigkilled_robots_stop_and_the_launcher_fails(spawn, free_port, tmp_path):
    """No sensor data means no motion: each robot commands a stop once its sensors go
    silent, the supervisor records the world's loss, the launcher exits non-zero."""
    rec = tmp_path / "world.mcap"
    child = up(spawn, free_port, "--n", "3", "--formation", "triangle", "--clock", "realtime",
               "--duration", "60", "--record", str(rec))
    marker = f"world --connect tcp/127.0.0.1:{free_port}"
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not (
            swarm_pids(marker) and rec.exists() and _truth_count(rec) > 100):
        time.sleep(0.3)
    (world,) = swarm_pids(marker)
    os.kill(world, signal.SIGKILL)
    assert child.wait(timeout=30) == 1
    assert any("world died" in x for x in child.err), child.err[-5:]
    stopped = [x for x in child.err if "no sensors for" in x and "stopped" in x]
    assert sorted(x.split()[1] for x in stopped) == ["1:", "2:", "3:"], child.err[-10:]
    run = load(rec)
    assert any(e.kind == "world_lost" for e in run.events), [e.kind for e in run.events]
    stop_ms = {}
    for rid in (1, 2, 3):
        sensors = [s.log_time for s in samples(rec, [f"swarm/robot/{rid}/sensors"])]
        cmds = list(samples(rec, [f"swarm/robot/{rid}/cmd"]))
        last = msgpack.unpackb(cmds[-1].data)
        assert (last["speed"], last["omega"]) == (0.0, 0.0), last
        stop_ms[str(rid)] = round((cmds[-1].log_time - sensors[-1]) / 1e6)
        print(f"robot {rid}: stop command {stop_ms[str(rid)]} ms after its last sensor message")
    keep("world-killed", "tests/test_e2e.py::test_world_sigkilled_robots_stop_and_the_launcher_fails",
         sensor_silence_s=0.4, stop_command_after_last_sensors_ms=stop_ms)


def _truth_count(path) -> int:
    try:
        return sum(1 for _ in samples(path, ["swarm/world/truth"]))
    except Exception:  # noqa: BLE001 - not written far enough yet
        return 0
