"""Two ways the paper's obstacle rules let a robot drive into something its sensors see
(issue 23, the gauntlet's contacts): a standing robot beside the heading, outside every
repulsion range, and an opening ahead narrower than the robot, whose two sides' force-lets
cancel. Eq. (24) applied along each sensor ahead (`guard_ahead`) and the opening taken for a
wall (`gap_width`) stop both.

The guard's time to contact is a quarter of eq. (24)'s: with t2c_obs itself (4 s) a robot
passing 20 cm from another at 45 deg crept at 7 cm/s, and on the gauntlet's tuning seeds teams
of 10-12 that had formed and held no longer did by the end."""

import math
from dataclasses import replace

import numpy as np
import pytest

from agents import dynamics as dyn
from agents.controller import Controller, Inputs
from swarm.bodies import body
from swarm.params import for_platform

B = body("paper-sim")
P = for_platform("paper-sim", 0.02)


def _ir(seen: dict[float, float]):
    """paper-sim's readings: range_max but at the sensors mounted at the given degrees."""
    return tuple(seen.get(round(math.degrees(a)), B.range_max) for a in B.sensor_angles)


def _step(p, ir, v=0.4):
    """A follower of a column row cruising straight at its leader 3 m ahead."""
    c = Controller(p, B, np.random.default_rng(0), v=v, with_fixed_points=False)
    return c.step(Inputs(0.0, ir, 0.02, (0, 0.0, 1.0), leader=(3.0, 0.0), v_ref=0.4))


def test_v_ahead_keeps_the_time_to_contact_along_each_sensor():
    ir = _ir({-60: 0.2, 90: 0.01, -120: 0.0})
    # -60 deg closes at v cos 60; 90 and -120 deg do not close as the robot drives on
    assert dyn.v_ahead(ir, B.sensor_angles, B.range_max, 4.0) == pytest.approx(
        0.2 / (4.0 * math.cos(math.radians(60))))
    assert dyn.v_ahead(_ir({}), B.sensor_angles, B.range_max, 4.0) == math.inf
    assert dyn.v_ahead(_ir({30: 0.05}), B.sensor_angles, B.range_max, 4.0, 0.05) == 0.0


def test_a_robot_beside_the_heading_slows_the_robot():
    """Switch seed 1052: robot 3 at 0.35 m/s drove into robot 10 standing 52 deg off its
    heading; no repulsion range held its heading (u_obs < 0), so eq. (22) never applied."""
    ir = _ir({-60: 0.05})
    guarded = _step(P, ir)
    assert not guarded.obstacle and guarded.u_obs < 0
    t2c = P.guard_ahead * P.t2c_obs
    assert guarded.v_des == pytest.approx(0.05 / (t2c * math.cos(math.radians(60))))
    assert guarded.speed < 0.4
    bare = _step(replace(P, guard_ahead=0.0), ir)
    assert bare.v_des > 0.3  # the row's own speed: what drove it in


def test_an_opening_narrower_than_the_robot_is_a_wall():
    """Posts seed 98: a box at +60 deg and a post at -60 deg, 2 and 7 cm off the rim, the way
    between them (35 cm) barely wider than the robot (30 cm)."""
    ir = _ir({60: 0.02, -60: 0.07})
    r, a = dyn.with_gaps(ir, B.sensor_angles, B.radius, B.range_max, 1.25 * B.diameter)
    assert len(r) == len(ir) + 1 and r[:-1] == ir
    assert abs(a[-1]) < math.radians(20)  # ahead, between the two
    assert r[-1] == 0.0  # the opening's middle lies within the robot's radius of its centre
    o = _step(P, ir)
    assert o.obstacle and o.v_des == 0.0
    bare = _step(replace(P, gap_width=0.0), ir)
    assert not bare.obstacle and bare.v_des > 0.0


def test_a_wide_opening_and_one_side_close_no_gap():
    wide = _ir({60: 0.3, -60: 0.3})  # 78 cm apart
    assert dyn.with_gaps(wide, B.sensor_angles, B.radius, B.range_max,
                         1.25 * B.diameter) == (wide, B.sensor_angles)
    one_side = _ir({60: 0.02, 90: 0.02})  # a wall on the left only: the way is open
    assert dyn.with_gaps(one_side, B.sensor_angles, B.radius, B.range_max,
                         1.25 * B.diameter)[0] == one_side
    behind = _ir({120: 0.0, -120: 0.0})  # 26 cm apart, but behind the axle
    assert dyn.with_gaps(behind, B.sensor_angles, B.radius, B.range_max,
                         1.25 * B.diameter)[0] == behind
