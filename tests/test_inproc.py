"""`swarm up --engine inproc`: one process steps the world, every robot's cycle and the
supervisor's logic; its truth is byte for byte a distributed lockstep run's (real processes
over Zenoh), with a formation change, a stop, a lead robot removed and a kill in the run,
radio and vision."""

from __future__ import annotations

import collections
import sys

import msgspec
import pytest

from swarm import messages as m
from swarm.recording import load, samples
from tests.helpers import find_free_port
from tests.helpers.recordings import why_runs_differ

SCENARIO = """
duration = 8.0
clock = "lockstep"
seed = 2
on_failure = "reassign"
[[team]]
formation = "hexagon"
robots = [1, 2, 3, 4, 5, 6]
target = [20.0, 0.0]
[team.start]
layout = "random"
at = [-2.0, 0.0]
size = [6.0, 6.0]
spacing = 1.2
order = "robots"
[[event]]
t = 1.5
formation = "wedge"
[[event]]
t = 3.0
stop = 4
[[event]]
t = 4.0
resume = 4
[[event]]
t = 5.0
remove = 1
[[event]]
t = 6.0
kill = 5
"""


def _up(spawn, *args: str) -> list[str]:
    child = spawn([sys.executable, "-m", "swarm.cli", "up", "--quiet", *args])
    assert child.wait(timeout=120) == 0, child.err[-10:]
    return child.err


def _live_kinds(path) -> collections.Counter:
    return collections.Counter((e.kind, e.robot) for e, _ in load(path).live_events())


@pytest.mark.e2e
@pytest.mark.timing  # the distributed side repeats only if no bounded wait runs out
@pytest.mark.parametrize("sensing", ["radio", "vision"])
def test_inproc_truth_is_lockstep_truth(spawn, tmp_path, sensing):
    """In vision mode too: each follower's track of its leader (agents/sighting.py) lives in
    the RobotCycle both engines step."""
    scn = tmp_path / "s.toml"
    scn.write_text(f'sensing = "{sensing}"\n' + SCENARIO)
    a, b = tmp_path / "inproc.mcap", tmp_path / "distributed.mcap"
    err_a = _up(spawn, "--engine", "inproc", "--scenario", str(scn), "--record", str(a))
    err_b = _up(spawn, "--scenario", str(scn), "--record", str(b),
                "--listen", f"tcp/127.0.0.1:{find_free_port()}")
    ta = [s.data for s in samples(a, ["swarm/world/truth"])]
    tb = [s.data for s in samples(b, ["swarm/world/truth"])]
    assert len(ta) == 400
    assert ta == tb, why_runs_differ(a, b, [err_a, err_b])
    ra, rb = load(a), load(b)
    assert {e.kind for e in ra.events} == {e.kind for e in rb.events}
    assert _live_kinds(a) == _live_kinds(b)
    # what happened is in it: the wedge, the re-plans after the two losses, the stop
    kinds = _live_kinds(a)
    assert kinds[("kill", 1)] == kinds[("kill", 5)] == 1 and kinds[("stop", 4)] == 1
    assert [f.version for _, f in ra.formations] == [f.version for _, f in rb.formations]
    assert [f.teams for _, f in ra.formations] == [f.teams for _, f in rb.formations]
    # the robots' states, S and control orders are recorded alike (sensors, commands and
    # pose broadcasts are the distributed run's traffic only)
    for key in ("swarm/robot/2/state", "swarm/robot/1/control", "swarm/formation"):
        assert ra.counts[key] == rb.counts[key], key
    # the same arena; only the world process seals its closing report (swarm/run_seal.py)
    assert msgspec.structs.replace(ra.info, seal=None) == msgspec.structs.replace(rb.info, seal=None)
    assert ra.info.seal is None and rb.info.seal is not None
    assert [m.State.from_wire(s.data) for s in samples(a, ["swarm/robot/3/state"])] == \
        [m.State.from_wire(s.data) for s in samples(b, ["swarm/robot/3/state"])]


def test_inproc_refuses_realtime(spawn):
    child = spawn([sys.executable, "-m", "swarm.cli", "up", "--engine", "inproc", "--clock",
                   "realtime", "--duration", "1"])
    assert child.wait(timeout=30) == 2
    assert len(child.err) == 1 and "--clock" in child.err[0] and "inproc" in child.err[0]


def test_inproc_refuses_a_bus_option(spawn):
    child = spawn([sys.executable, "-m", "swarm.cli", "up", "--engine", "inproc", "--view",
                   "--duration", "1"])
    assert child.wait(timeout=30) == 2
    assert len(child.err) == 1 and "--view" in child.err[0]


def test_a_thousand_robots_are_for_the_one_process_engine(spawn):
    child = spawn([sys.executable, "-m", "swarm.cli", "up", "--n", "1000", "--formation", "wedge",
                   "--duration", "1"])
    assert child.wait(timeout=30) == 2
    assert len(child.err) == 1 and "--n" in child.err[0] and "--engine inproc" in child.err[0]
    err = _up(spawn, "--engine", "inproc", "--clock", "lockstep", "--n", "1000", "--formation",
              "wedge", "--duration", "0.1")
    assert any(line.startswith("swarm up: 5 ticks") for line in err), err[-3:]
