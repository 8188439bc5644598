"""Deep chains: the shallower leader trees of the generators, the report's "re-formed after
the obstacles" (tools/report.py), and a deep chain through a forest of posts in a real
lockstep swarm."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from swarm import formation as fm
from tools import report
from world.obstacles import Obstacle

SCEN = Path(__file__).resolve().parent.parent / "scenarios"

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
    """The synthetic recording of tests/helpers/recordings.py: a 2 m box ahead, followers 1.06 m behind
    the lead robot (1 m/s from x = 0): past the box's far side (x = 12) when the followers'
    backs are, at t = 13.22 s; formed since 8.5 s, so re-formed 0 s after it; S v2 starts past
    the box (none ahead)."""
    from tests.helpers.recordings import synthetic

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


# --- slot tracking in motion (params.track) -------------------------------------------------

def behind_moving_lead(params, seconds=20.0, dt=0.02, row=(1, math.pi / 4, 1.5)):
    """A follower 1.5 m straight behind a leader driving at 0.4 m/s along +x (heading 0),
    where its row wants it 45 deg to the side: its slot error at every step, the leader's
    pose as the radio gives it."""
    from agents.controller import Controller, Inputs
    from swarm.bodies import body

    c = Controller(params, body("paper-sim"), np.random.default_rng(5), with_fixed_points=False)
    x, y, phi, out = -1.5, 0.0, 0.0, []
    for k in range(int(seconds / dt)):
        lx = 0.4 * k * dt
        o = c.step(Inputs(phi, (0.6,) * 9, dt, row, leader=(math.hypot(lx - x, -y),
                                                             math.atan2(-y, lx - x)),
                          v_ref=0.4, leader_phi=0.0))
        x, y = x + o.speed * math.cos(phi) * dt, y + o.speed * math.sin(phi) * dt
        phi += o.omega * dt
        sx, sy = lx - 1.5 * math.cos(math.pi / 4), 1.5 * math.sin(math.pi / 4)
        out.append(math.hypot(x - sx, y - sy))
    return np.array(out)


def test_tracking_never_turns_a_follower_round():
    from agents.dynamics import v_track

    # in place, in step: the leader's heading and speed
    assert v_track(0.0, 0.0, 0.4, 0.3, 1.5, 1.0) == pytest.approx((0.3, 0.4))
    # 0.3 m to the left: heading to the left of the leader's, faster
    phi, v = v_track(0.0, 0.3, 0.4, 0.0, 1.5, 1.0)
    assert phi == pytest.approx(math.atan2(0.2, 0.4)) and v == pytest.approx(math.hypot(0.2, 0.4))
    # 0.9 m ahead of its slot behind a leader slowing to 0.2 m/s: the velocity points back,
    # so the heading stays the leader's and the speed is negative (backing up, limited later)
    phi, v = v_track(-0.9, 0.1, 0.2, 1.0, 1.5, 1.0)
    assert phi == 1.0 and v < 0
    # limited to v_max
    assert v_track(3.0, 0.0, 0.4, 0.0, 1.5, 1.0)[1] == pytest.approx(1.0)


def test_tracking_closes_a_bearing_error_in_motion_sooner():
    from dataclasses import replace

    from swarm.params import for_platform

    p = for_platform("paper-sim", 0.02)
    assert p.track == 1.0  # on by default; 0 is the paper's dynamics in motion
    paper, tracked = behind_moving_lead(replace(p, track=0.0)), behind_moving_lead(p)
    assert paper[0] > 1.0 and tracked[0] > 1.0
    good = 0.1 * 1.5
    t_paper = np.argmax(paper < good) * 0.02 if (paper < good).any() else math.inf
    t_tracked = np.argmax(tracked < good) * 0.02
    assert (tracked[-250:] < good).all()  # in place over the last 5 s, and held
    assert t_tracked < t_paper
    print(f"bearing error in motion: under 10 % after {t_paper:.1f} s (paper), "
          f"{t_tracked:.1f} s (track = 1)")
    with pytest.raises(ValueError, match="params.track"):
        replace(p, track=1.5)


def column_sway(params, n=7, seconds=60.0, dt=0.02, seed=3):
    """A column of n driving along +x (the lead robot with its heading noise, every follower
    hearing its leader's true pose as the radio gives it), from in place: each follower's
    heading std over the last half of the run, from the lead robot back."""
    from agents.controller import Controller, Inputs
    from swarm.bodies import body

    rng = np.random.default_rng(seed)
    ctl = [Controller(params, body("paper-sim"), np.random.default_rng(rng.integers(1 << 30)),
                      with_fixed_points=False) for _ in range(n)]
    pose = [[-1.5 * i, 0.0, 0.0] for i in range(n)]
    speed = [params.v_cruise] * n
    for c in ctl:
        c.v = params.v_cruise
    heads = []
    for _ in range(int(seconds / dt)):
        prev = [list(p) for p in pose]
        for i, c in enumerate(ctl):
            x, y, phi = pose[i]
            if i == 0:
                u = Inputs(phi, (0.6,) * 9, dt, (0, 0.0, 0.2), target=(1e3, math.atan2(-y, 1e3 - x)))
            else:
                lx, ly, lphi = prev[i - 1]
                u = Inputs(phi, (0.6,) * 9, dt, (i, 0.0, 1.5),
                           leader=(math.hypot(lx - x, ly - y), math.atan2(ly - y, lx - x)),
                           v_ref=speed[i - 1], leader_phi=lphi)
            o = c.step(u)
            speed[i] = o.speed
            pose[i] = [x + o.speed * math.cos(phi) * dt, y + o.speed * math.sin(phi) * dt,
                       phi + o.omega * dt]
        heads.append([p[2] for p in pose])
    h = np.array(heads)[len(heads) // 2:]
    return h.std(axis=0)


def test_a_column_sways_no_more_at_its_tail_than_at_its_head():
    """The slot a follower tracks is placed by its leader's heading, smoothed: placed by the
    raw heading it swings sideways with every wobble of the leader, and each follower turns
    further than its leader did, down the chain (with track_tau = 0 the last of seven
    sways several times as much as the first)."""
    from swarm.params import for_platform

    sway = column_sway(for_platform("paper-sim", 0.02))
    print("heading std, lead robot back:", np.round(np.degrees(sway), 2))
    assert sway[-1] < 1.5 * sway[1]
    assert np.degrees(sway).max() < 5.0


# --- a deep chain in a lockstep swarm -------------------------------------------------------

@pytest.mark.e2e
@pytest.mark.timeout(1200)
def test_wedge9_reforms_after_the_forest_in_a_lockstep_swarm(spawn, free_port, tmp_path):
    """forest-wedge9 through the real processes (world, supervisor, nine robots, lockstep):
    the report finds the whole team past the last post and formed again within 15 s of it,
    with no collision. The run stops 20 s after the team is out of the forest (at 95 s of the
    scenario's 120)."""
    rec = tmp_path / "w9.mcap"
    child = spawn([sys.executable, "-m", "swarm.cli", "up", "--listen",
                   f"tcp/127.0.0.1:{free_port}", "--quiet", "--scenario",
                   str(SCEN / "forest-wedge9.toml"), "--seed", "2", "--duration", "95",
                   "--record", str(rec)])
    assert child.wait(timeout=1100) == 0, child.err[-10:]
    r = report.analyse(rec)
    (seg,) = r["teams"][0]["segments"]
    assert seg["past_obstacles_at"] is not None and 70.0 < seg["past_obstacles_at"] < 78.0
    assert seg["reformed_after_obstacles"] is not None
    assert seg["reformed_after_obstacles"] <= 15.0
    assert r["collisions"] == {"events": [], "overlaps": []}
    print(f"wedge-9, seed 2: past the last post at {seg['past_obstacles_at']:.2f} s, re-formed "
          f"{seg['reformed_after_obstacles']:.2f} s later; closest robot-post "
          f"{r['clearance']['robot_obstacle']['min']:.3f} m")


def test_reproduce_check_reformed_after_obstacles():
    from tools.reproduce import _check

    def rep(past, after):
        seg = {"spacing": 1.5, "version": 1, "past_obstacles_at": past,
               "reformed_after_obstacles": after}
        return {"teams": [{"segments": [seg]}]}

    ok, text = _check("reformed_15_after_obstacles", rep(72.0, 3.5))
    assert ok and "past the last obstacle at 72.0 s; re-formed 3.5 s after it" in text
    assert not _check("reformed_15_after_obstacles", rep(72.0, 15.2))[0]
    assert not _check("reformed_15_after_obstacles", rep(72.0, None))[0]
    ok, text = _check("reformed_15_after_obstacles", rep(None, None))
    assert not ok and "never past" in text
