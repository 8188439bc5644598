"""Only the world's own closing report ends a run (swarm/run_seal.py): a well-formed report of
the closing kind from another session is dropped and counted, and the robots lost after it
still fail (the supervisor re-plans)."""

from __future__ import annotations

import subprocess
import sys

import msgspec
import pytest

from swarm import messages as m
from swarm import run_seal
from swarm.recording import load
from tests.helpers import up

INFO = m.WorldInfo(0.0, "paper-sim", 0.3, "radio", "lockstep", 0.02, (1, 2), ())


def closing(key: str | None) -> m.Event:
    info = {"ticks": 10} if key is None else {"ticks": 10, run_seal.KEY: key}
    return m.Event(1.0, m.RUN_END, None, info)


def test_only_the_key_of_the_first_seal_heard_ends_the_run():
    key, seal = run_seal.new_key()
    other_key, other_seal = run_seal.new_key()
    s = run_seal.RunSeal()
    assert not s.ends(closing(key))  # no seal heard yet: no report is the world's
    s.take_info(msgspec.structs.replace(INFO, seal=seal))
    s.take_info(msgspec.structs.replace(INFO, seal=other_seal))  # a second world: not ours
    assert not s.ends(closing(None))
    assert not s.ends(closing(other_key))
    assert not s.ends(closing(seal))  # the seal itself is public: it opens nothing
    assert s.ends(closing(key))
    assert s.refused == 4
    assert not s.ends(m.Event(1.0, "robot_lost", 3, {run_seal.KEY: key}))  # not the kind
    s.forget()  # the world gone for good: the next world's seal is taken
    s.take_info(msgspec.structs.replace(INFO, seal=other_seal))
    assert s.ends(closing(other_key)) and not s.ends(closing(key))


def test_a_recording_without_a_seal_ends_at_its_closing_report():
    assert run_seal.opens(None, closing(None))
    assert not run_seal.opens(run_seal.seal_of("k"), closing(None))


# waits for 2 s of the run and sends a closing report of the world's kind without its key
# (robot 3 is killed at 6 s by the scenario)
FORGER = r'''
import sys, time
from swarm import messages as m
from swarm.bus import Bus
ep = sys.argv[1]
t = [0.0]
def on_truth(k, p, a):
    try:
        t[0] = m.Truth.from_wire(p).t
    except m.DecodeError:
        pass
def wait_until(s):
    deadline = time.monotonic() + 60
    while t[0] < s and time.monotonic() < deadline:
        time.sleep(0.05)
    assert t[0] >= s, t[0]
with Bus(ep) as bus:
    bus.subscribe("swarm/world/truth", on_truth)
    pub = bus.publisher("swarm/event", block=True)
    wait_until(2.0)
    pub.put(m.Event(t[0], m.RUN_END, None, {"ticks": 1, "key": "forged"}).to_wire())
'''


SCENARIO = """
duration = 10.0
clock = "lockstep"
seed = 2
[[team]]
formation = "line"
robots = [1, 2, 3, 4]
target = [20.0, 0.0]
start = { layout = "line", at = [0.0, 0.0], heading = 0.0, spacing = 1.0, order = "slots" }
[[event]]
t = 6.0
kill = 3
"""


@pytest.mark.e2e
def test_a_foreign_closing_report_does_not_end_the_re_planning(spawn, free_port, tmp_path):
    rec, scenario = tmp_path / "run.mcap", tmp_path / "kill.toml"
    scenario.write_text(SCENARIO)
    ep = f"tcp/127.0.0.1:{free_port}"
    child = up(spawn, free_port, "--scenario", str(scenario), "--record", str(rec))
    forger = subprocess.run([sys.executable, "-c", FORGER, ep], capture_output=True, text=True,
                            timeout=120)
    assert forger.returncode == 0, forger.stderr[-800:]
    assert child.wait(timeout=120) == 0, child.err[-10:]
    run = load(rec)
    ends = [e for e in run.events if e.ends_run()]
    assert len(ends) == 2, [e.info for e in ends]  # the forged one is recorded, not lost
    forged, real = ends
    assert forged.info.get(run_seal.KEY) == "forged"
    assert run.info.seal is not None and run.ends_run(real) and not run.ends_run(forged)
    assert run.run_over_at == real.t
    lost = [e for e in run.events if e.kind == "robot_lost" and e.robot == 3]
    assert lost and forged.t < lost[0].t < real.t
    # the re-plan the forged report would have stopped: an S without robot 3 after its loss
    assert any(t >= lost[0].t and all(3 not in team["rows"] for team in f.teams)
               for t, f in run.formations), [(t, f.version) for t, f in run.formations]


@pytest.mark.e2e
@pytest.mark.timeout(120)
def test_a_supervisor_that_records_nothing_takes_the_worlds_closing_report(spawn, free_port):
    """Without a recording the supervisor hears no more than it needs, which must include
    the world's info: without the seal it took the world's own report for a stranger's
    ("dropped bad sample ... a closing report without the world's key")."""
    child = up(spawn, free_port, "--n", "3", "--formation", "triangle", "--duration", "3")
    assert child.wait(timeout=100) == 0, child.err[-10:]
    said = "\n".join(child.out + child.err)
    assert "bad sample" not in said and "Traceback" not in said, said[-2000:]
