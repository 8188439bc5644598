"""Deep chains: the shallower leader trees of the generators, the report's "re-formed after
the obstacles" (tools/report.py), and a deep chain through a forest of posts in a real
lockstep swarm."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm import formation as fm
from tools import report
from world.obstacles import Obstacle

# --- the trees ------------------------------------------------------------------------------

@pytest.mark.parametrize("kind, n, reach, depth", [
    ("wedge", 9, 1, 4), ("wedge", 9, 2, 2), ("wedge", 9, 4, 1), ("column", 12, 1, 11),
    ("column", 12, 2, 6), ("column", 12, 3, 4), ("polygon", 12, 1, 6), ("polygon", 12, 2, 3),
    ("line", 7, 2, 2)])
def test_a_shallower_tree_keeps_the_slots(kind, n, reach, depth):
    deep, f = fm.generate(kind, n), fm.generate(kind, n, reach=reach)
    assert max(f.depth(i) for i in f.rows) == depth
    for i, (x, y) in deep.slots().items():
        assert f.slots()[i] == pytest.approx((x, y), abs=1e-9)
    # every follower follows a robot ahead of it or beside it, or the lead robot
    s = f.slots()
    assert all(s[r.leader][0] >= s[i][0] - 1e-9 for i, r in f.rows.items() if r.leader)


def test_tree_names():
    assert fm.resolve("wedge-r2-9").name == "wedge-r2-9"
    assert fm.resolve("column-r3", list(range(1, 7))).rows[4].leader == 1
    assert fm.resolve("column-r3", list(range(1, 7))).rows[5].leader == 2
    assert fm.resolve("wedge-9").rows == fm.generate("wedge", 9).rows  # r1 is the old tree
    assert fm.resolve("hexagon").rows == fm.preset("hexagon").rows
    for bad, field in (("wedge-r0-9", "reach"), ("wedge-rx-9", "reach"), ("wedge-r2-x", "size")):
        with pytest.raises(fm.FormationError, match=field):
            fm.resolve(bad)


# --- re-formed after the obstacles ----------------------------------------------------------

def test_obstacle_reach_is_the_farthest_static_one_short_of_the_target():
    def circle(x, y, r=0.25, v=(0.0, 0.0)):
        return Obstacle("circle", (x, y), radius=r, velocity=v)

    way = ((0.0, 0.0), (30.0, 0.0))
    posts = [circle(8, -3), circle(21.7, 1.7), circle(-4, 0), circle(40, 0),
             circle(25, 0, v=(0.1, 0.0))]
    # behind the start, beyond the target and moving: not counted
    assert report.obstacle_reach(posts, *way) == pytest.approx(21.95)
    rect = Obstacle("rect", (23.0, 5.0), size=(2.0, 1.0), angle=math.pi / 2)  # its far side at 23.5
    assert report.obstacle_reach([*posts, rect], *way) == pytest.approx(23.5)
    # along a diagonal way: measured along it
    assert report.obstacle_reach([circle(3, 4, r=1.0)], (0, 0), (30, 40)) == pytest.approx(6.0)
    assert report.obstacle_reach([circle(-4, 0)], *way) is None
    assert report.obstacle_reach(posts, (0, 0), (0, 0)) is None


def test_passed_at_waits_for_the_whole_body_of_the_last_robot():
    t = np.arange(0, 20, 0.5)
    lead = np.stack([t, 0 * t], axis=1)
    pts = np.stack([lead, lead - [3.0, 0.0], lead - [1.0, 2.0]], axis=1)  # ticks x robots x 2
    # the last robot is 3 m behind the lead: past 10 m with its 0.15 m radius at t = 13.15
    assert report.passed_at(t, pts, (0, 0), (30, 0), 10.0, 0.15) == 13.5
    pts[:, 1] = np.nan  # a robot gone (failed) does not hold the others back
    assert report.passed_at(t, pts, (0, 0), (30, 0), 10.0, 0.15) == 11.5
    assert report.passed_at(t, pts, (0, 0), (30, 0), 25.0, 0.15) is None


def test_the_synthetic_run_is_past_its_obstacle_formed(tmp_path):
    """The synthetic recording of tests/test_tools.py: a 2 m box ahead, followers 1.06 m behind
    the lead robot (1 m/s from x = 0): past the box's far side (x = 12) when the followers'
    backs are, at t = 13.22 s; formed since 8.5 s, so re-formed 0 s after it; S v2 starts past
    the box (none ahead)."""
    from tests.test_tools import synthetic

    r = report.analyse(synthetic(tmp_path / "s.mcap"))
    s1, s2 = r["teams"][0]["segments"]
    assert s1["past_obstacles_at"] == pytest.approx(13.22)
    assert s1["reformed_after_obstacles"] == 0.0
    assert s2["past_obstacles_at"] is None and s2["reformed_after_obstacles"] is None
    assert "past the last obstacle at 13.22 s; re-formed 0.00 s later" in report.render(
        report._clean(r))


def test_reformed_counts_from_the_team_past_the_last_obstacle():
    """A lead robot at 1 m/s along +x from x = 0, two followers 1 m behind, a post of radius 0.5
    at x = 5: the team is past it at t = 6.65 (5.5 + 1 + 0.15); good from 9 s on: re-formed
    2.35 s later. Good only before the post: never re-formed."""
    from types import SimpleNamespace as NS

    dt, ticks = 0.05, 400
    truth = [NS(t=k * dt, robots={1: (k * dt, 0.0, 0.0, 1.0), 2: (k * dt - 1, 1.0, 0.0, 1.0),
                                  3: (k * dt - 1, -1.0, 0.0, 1.0)}) for k in range(ticks)]
    post = {"kind": "circle", "center": [5.0, 0.0], "radius": 0.5, "velocity": [0.0, 0.0]}
    run = NS(truth=truth, info=NS(obstacles=(post,), diameter=0.3))
    seg = {"t_start": 0.0, "lead": 1, "robots": [1, 2, 3]}
    t = np.array([tr.t for tr in truth])
    past, after = report.after_obstacles(run, seg, (30.0, 0.0), t, t >= 9.0 - 1e-9, math.inf)
    assert past == pytest.approx(6.65) and after == pytest.approx(2.35)
    past, after = report.after_obstacles(run, seg, (30.0, 0.0), t, t < 4.0, math.inf)
    assert past == pytest.approx(6.65) and after is None
    assert report.after_obstacles(run, seg, (3.0, 0.0), t, t < 4.0, math.inf) == (None, None)
