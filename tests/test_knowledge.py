"""What the supervisor knows (swarm/supervisor/knowledge.py): the poses it plans from come
from the robots' broadcasts or an overhead tracker, never the truth; the tracker's noise is
fixed by (seed, robot, tick); and the platforms' odometry drift defaults. In-memory: a
TruthView fed truths by hand, as the intake feeds it."""

from __future__ import annotations

import dataclasses
import math
import statistics

import pytest

from swarm import messages as m
from swarm import scenario as sc
from swarm.supervisor.knowledge import Reported, Tracker, source, tracked
from swarm.supervisor.truth import TruthView

BASE = {"duration": 5.0, "team": [{"formation": "triangle", "robots": [1, 2, 3],
                                   "target": [10.0, 0.0]}]}


def scenario(**over) -> sc.Scenario:
    return sc.from_dict({**BASE, **over})


def truth(tick: int, dt: float = 0.02) -> m.Truth:
    """Robot i at (tick, i) heading 0 at 1 m/s: a pose that says its tick."""
    return m.Truth(tick, round(tick * dt, 6), {i: (float(tick), float(i), 0.0, 1.0)
                                               for i in (1, 2, 3)}, ())


def fed(s: sc.Scenario, ticks) -> TruthView:
    view = TruthView(s)
    for k in ticks:
        view.take(truth(k, s.dt))
    return view


def test_the_defaults_follow_the_sensing():
    assert scenario().poses_from == "reported"
    assert scenario(sensing="vision").poses_from == "tracker"
    assert scenario(pose_source="tracker").poses_from == "tracker"
    # the default follows a --sensing override; a file's explicit choice is checked again
    assert sc.override(scenario(), sensing="vision").poses_from == "tracker"
    with pytest.raises(sc.ScenarioError, match=r"^pose_source: reported needs"):
        sc.override(scenario(pose_source="reported"), sensing="vision")
    assert isinstance(source(scenario(sensing="vision"), fed(scenario(), []), set), Tracker)
    assert isinstance(source(scenario(), fed(scenario(), []), set), Reported)


def test_the_tracker_reads_the_truth_late_and_with_noise():
    s = scenario(pose_source="tracker", tracker={"noise": 0.0, "heading_noise": 0.0,
                                                 "latency": 0.05})
    view = fed(s, range(11))  # t = 0.2 s at tick 10
    t, poses = Tracker(s, view).latest()
    assert t == pytest.approx(0.2)
    assert poses[2] == (7.0, 2.0, 0.0, 1.0)  # tick 7 (0.14 s): the newest at least 0.05 s old
    assert Tracker(s, fed(s, range(2))).latest()[1] == {}  # nothing that old yet
    # the lockstep question of tick 6 is answered with what the tracker saw at tick 5
    assert Tracker(s, view).before(6)[1][1] == (2.0, 1.0, 0.0, 1.0)
    exact = dataclasses.replace(s, tracker=sc.Tracker(0.0, 0.0, 0.0))
    assert Tracker(exact, view).latest()[1] == truth(10).robots

    noisy = scenario(pose_source="tracker", tracker={"latency": 0.0})
    assert noisy.tracker_noise == pytest.approx(0.01)  # a thirtieth of a 30 cm body
    got = Tracker(noisy, fed(noisy, range(11))).latest()[1]
    assert got != truth(10).robots and got.keys() == truth(10).robots.keys()
    assert max(abs(got[i][0] - 10.0) for i in got) < 0.1


def test_tracker_noise_is_fixed_by_seed_robot_and_tick():
    robots = {i: (0.0, 0.0, 0.0, 0.0) for i in range(1, 201)}
    a = tracked(robots, 5, 1, 0.01, 0.02)
    assert a == tracked(robots, 5, 1, 0.01, 0.02)  # asked again, anywhere: the same
    assert a != tracked(robots, 6, 1, 0.01, 0.02) and a != tracked(robots, 5, 2, 0.01, 0.02)
    xs = [p[0] for p in a.values()] + [p[1] for p in a.values()]
    assert 0.008 < statistics.pstdev(xs) < 0.012
    assert 0.016 < statistics.pstdev([p[2] for p in a.values()]) < 0.024
    assert all(-math.pi <= p[2] <= math.pi for p in tracked({1: (0, 0, math.pi, 0)}, 1, 1, 0,
                                                            1.0).values())


def test_reported_poses_are_the_broadcasts_of_the_truths_tick():
    s = scenario()
    view = fed(s, range(6))
    live = {1, 2, 3}
    rep = Reported(s, view, lambda: live)
    for k in (4, 5):
        for i in (1, 2, 3):  # a dead reckoning 0.5 m off the truth
            rep.hear(i, m.Pose(k, k * 0.02, k + 0.5, float(i), 0.1, 0.3))
    rep.hear(1, m.Pose(6, 0.12, 99.0, 1.0, 0.1, 0.3))  # a tick ahead of the truth: not now
    t, poses = rep.latest()
    assert t == pytest.approx(0.1)
    assert poses == {i: (5.5, float(i), 0.1, 0.3) for i in (1, 2, 3)}
    assert rep.before(5)[1][2] == (4.5, 2.0, 0.1, 0.3)
    # a live robot whose broadcast of the tick never comes: its newest before it, after a
    # bounded wait; a robot no longer live is not waited for
    view.take(truth(6))
    live.discard(3)
    rep.hear(2, m.Pose(6, 0.12, 6.5, 2.0, 0.1, 0.3))
    assert rep.at(6, wait=0.01) == {1: (99.0, 1.0, 0.1, 0.3), 2: (6.5, 2.0, 0.1, 0.3)}
    live.add(3)
    assert rep.at(6, wait=0.01)[3] == (5.5, 3.0, 0.1, 0.3)


def test_realtime_reported_poses_are_the_newest():
    s = scenario(clock="realtime")
    rep = Reported(s, fed(s, range(3)), lambda: {1, 2, 3})
    rep.hear(1, m.Pose(2, 0.04, 1.0, 0.0, 0.0, 0.0))
    rep.hear(1, m.Pose(1, 0.02, 7.0, 0.0, 0.0, 0.0))  # late: an older one changes nothing
    assert rep.latest()[1] == {1: (1.0, 0.0, 0.0, 0.0)}


def test_khepera_wheels_drift_by_default_and_paper_sim_is_exact():
    assert scenario().drift == (0.0, 0.0)
    assert scenario(robot="gusmao").drift == (0.0, 0.0)
    k = dict(BASE, robot="khepera", team=[{"formation": "triangle", "robots": [1, 2, 3],
                                           "scale": 0.1,
                                           "start": {"layout": "line", "spacing": 0.15}}])
    assert sc.from_dict(k).drift == (0.01, 0.02)
    assert sc.from_dict({**k, "odometry_drift": [0, 0]}).drift == (0.0, 0.0)
    assert sc.from_dict({**k, "odometry_drift": [0.05, -0.1]}).drift == (0.05, -0.1)
    # the platform's wheels follow a --robot override
    assert sc.override(scenario(), robot="khepera").drift == (0.01, 0.02)
    assert sc.load("khepera-column-triangle").drift == (0.01, 0.02)
