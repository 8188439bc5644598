"""The supervisor plans from the robots' reported poses, not the truth: a lockstep swarm of
real processes over Zenoh with a large heading drift switches shape after 10 s; the
supervisor's matching of followers to the new slots is the one their broadcasts (dead
reckoning, drifted) give, not the one the truth would; the recording says so (the
`assignment` event and the file's metadata), and the one-process engine plans alike."""

from __future__ import annotations

import sys

import pytest
from mcap.reader import make_reader

from swarm import assign
from swarm import messages as m
from swarm import scenario as sc
from swarm.recording import load, samples
from tests.helpers import find_free_port
from tests.helpers.recordings import why_runs_differ

# four robots in a line drive 3 m east and stop; at 10 s the team switches to a column.
# The lead robot is within 1 m of its target, so the new slots face its own heading, which
# its dead reckoning has turned by about 0.9 rad (0.3 rad per metre travelled)
SCENARIO = """
duration = 10.5
seed = 1
odometry_drift = [0.0, 0.3]
[[team]]
formation = "line-4"
robots = [1, 2, 3, 4]
target = [3.0, 0.0]
start = { layout = "line", spacing = 1.5, order = "slots" }
[[event]]
t = 10.0
formation = "column-4"
"""


def _up(spawn, *args: str) -> list[str]:
    child = spawn([sys.executable, "-m", "swarm.cli", "up", "--quiet", *args])
    assert child.wait(timeout=120) == 0, child.err[-10:]
    return child.err


def _switch(path) -> m.Event:
    got = [e for e, _ in load(path).live_events()
           if e.kind == "assignment" and e.info["why"] == "switch"]
    assert len(got) == 1, got
    return got[0]


def _metadata(path) -> dict:
    with open(path, "rb") as f:
        return {r.name: r.metadata for r in make_reader(f).iter_metadata()}["swarm"]


def _matching(f, poses, target) -> str:
    """What the supervisor's rule makes of these poses (swarm/supervisor/planning.py)."""
    a = assign.assign_followers(f, poses, target)
    return assign.mapping_text(a.mapping) if a is not None and a.better_by(assign.GAIN) else ""


@pytest.mark.e2e
@pytest.mark.timing  # the distributed side repeats only if no bounded wait runs out
def test_supervisor_plans_from_reported_poses(spawn, tmp_path):
    scn = tmp_path / "s.toml"
    scn.write_text(SCENARIO)
    s = sc.load(scn)
    assert s.poses_from == "reported"
    dist, one = tmp_path / "distributed.mcap", tmp_path / "inproc.mcap"
    err_d = _up(spawn, "--scenario", str(scn), "--record", str(dist),
                "--listen", f"tcp/127.0.0.1:{find_free_port()}")
    err_i = _up(spawn, "--engine", "inproc", "--scenario", str(scn), "--record", str(one))

    ev = _switch(dist)
    assert ev.info["poses"] == "reported"
    # the poses of the tick the switch was planned at (the world asked at tick k, with the
    # truth and the broadcasts of tick k - 1 in): the event's time is that truth's
    truths = [m.Truth.from_wire(x.data) for x in samples(dist, ["swarm/world/truth"])]
    before = next(t for t in truths if t.t == ev.t)
    reported = {}
    for x in samples(dist, ["swarm/robot/*/pose"]):
        p = m.Pose.from_wire(x.data)
        if p.tick == before.tick:
            reported[int(x.key.split("/")[2])] = (p.x, p.y, p.phi, p.speed)
    assert sorted(reported) == [1, 2, 3, 4]
    column = sc._event_formation(s.events[0], [s.teams[0].formation], set(), "event")
    target = s.teams[0].target
    by_reports, by_truth = _matching(column, reported, target), _matching(column, before.robots,
                                                                          target)
    assert ev.info["mapping"] == by_reports
    assert by_reports != by_truth, (by_reports, by_truth)

    # the file says where its supervisor's poses came from
    meta = _metadata(dist)
    assert meta["pose_source"] == "reported" and meta["odometry_drift"] == "[0.0, 0.3]"

    # the one-process engine hears the same broadcasts: the same truth, the same matching
    ta = [x.data for x in samples(one, ["swarm/world/truth"])]
    assert ta == [x.data for x in samples(dist, ["swarm/world/truth"])], \
        why_runs_differ(one, dist, [err_i, err_d])
    assert _switch(one).info == ev.info


def test_a_vision_run_records_its_tracker_and_the_khepera_its_drift(spawn, tmp_path):
    """Vision mode has no broadcasts: the supervisor's poses are the tracker's, and the
    recording says so, with the platform's drift (the Khepera's by default)."""
    scn = tmp_path / "v.toml"
    scn.write_text('sensing = "vision"\nrobot = "khepera"\ndt = 0.06\nduration = 1.0\n'
                   '[[team]]\nformation = "triangle"\nscale = 0.1\nrobots = [1, 2, 3]\n'
                   'start = { layout = "line", spacing = 0.15 }\n')
    rec = tmp_path / "v.mcap"
    _up(spawn, "--engine", "inproc", "--scenario", str(scn), "--record", str(rec))
    meta = _metadata(rec)
    assert meta["pose_source"] == "tracker" and meta["odometry_drift"] == "[0.01, 0.02]"
