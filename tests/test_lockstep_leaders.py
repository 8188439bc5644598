"""A robot hears only the robot it follows: when a new S (or a re-plan after a kill) gives it
another leader in lockstep, it still gets that leader's broadcast of the last tick (from the
leader's cache), so the run repeats exactly."""

from __future__ import annotations

import sys

import pytest

from swarm.recording import load, samples
from tests.helpers import find_free_port
from tests.helpers.recordings import why_runs_differ
from tests.helpers.runs import LEADERS_SCENARIO

# timing: the run repeats only if no bounded wait (a leader's broadcast, 8 s; a command,
# 10 s) runs out, which a second worker's swarm beside it made happen in CI (at 1.5 and 2 s)
pytestmark = [pytest.mark.e2e, pytest.mark.timing]



def test_new_leaders_in_lockstep_repeat_exactly(spawn, tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text(LEADERS_SCENARIO)
    truths, errs = [], []
    for k in range(2):
        rec = tmp_path / f"r{k}.mcap"
        child = spawn([sys.executable, "-m", "swarm.cli", "up", "--listen",
                       f"tcp/127.0.0.1:{find_free_port()}", "--quiet", "--scenario", str(sc),
                       "--record", str(rec)])
        assert child.wait(timeout=90) == 0, child.err[-10:]
        truths.append([s.data for s in samples(rec, ["swarm/world/truth"])])
        errs.append(child.err)
    run = load(tmp_path / "r0.mcap")
    leaders = [{rid: row[0] for rid, row in f.teams[0]["rows"].items()} for _, f in run.formations]
    # robot 3 follows 1 (wedge), then 2 (column), then 1 again once 2 is killed (a re-plan
    # while the run shuts down may add one more S)
    assert [d.get(3) for d in leaders][:3] == [1, 2, 1], leaders
    assert len(truths[0]) == 250
    assert truths[0] == truths[1], why_runs_differ(tmp_path / "r0.mcap", tmp_path / "r1.mcap", errs)
    for err in errs:  # no follower ever went without the broadcast it waited for
        assert not [line for line in err if "no broadcast of robot" in line], err[-5:]
