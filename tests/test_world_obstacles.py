import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm.messages import WorldInfo
from world.obstacles import (
    Obstacle,
    disc_clearance,
    geometry,
    inside_solids,
    loop_bounds,
    pairwise_clearance,
    parse_obstacles,
)

CIRCLE = {"kind": "circle", "center": [1.0, 2.0], "radius": 0.5, "velocity": [0.0, 0.0]}
RECT = {"kind": "rect", "center": [6.0, 0.5], "size": [0.4, 0.2], "angle": 0.3,
        "velocity": [0.1, -0.2]}
POLY = {"kind": "polygon", "points": [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]],
        "velocity": [0.0, 0.0]}
# an L: the square [0,2]^2 without its top-right quarter; (1.5, 1.5) is in the notch
L_SHAPE = [[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]]


@pytest.mark.parametrize("d", [CIRCLE, RECT, POLY])
def test_dict_round_trip_matches_the_wire_format(d):
    o = Obstacle.from_dict(d)
    assert o.to_dict() == d
    assert Obstacle.from_dict(o.to_dict()) == o
    info = WorldInfo(t=0.0, robot="paper-sim", diameter=0.3, sensing="radio", clock="lockstep",
                     dt=0.02, robots=(1,), obstacles=(o.to_dict(),))
    back = WorldInfo.from_wire(info.to_wire()).obstacles[0]
    assert Obstacle.from_dict(back) == o


def test_defaults_angle_and_velocity():
    o = Obstacle.from_dict({"kind": "rect", "center": [0, 0], "size": [1, 2]})
    assert o.angle == 0.0 and o.velocity == (0.0, 0.0)


@pytest.mark.parametrize(
    "d, message",
    [
        ({**CIRCLE, "radius": 0}, "obstacle[2].radius: must be > 0"),
        ({**CIRCLE, "radius": -1.0}, "obstacle[2].radius: must be > 0"),
        ({**CIRCLE, "radius": True}, "obstacle[2].radius: expected a finite number"),
        ({**CIRCLE, "radius": float("nan")}, "obstacle[2].radius: expected a finite number"),
        ({**CIRCLE, "center": [1.0]}, "obstacle[2].center: expected two numbers"),
        ({**RECT, "size": [0.4, 0.0]}, "obstacle[2].size: both sides must be > 0"),
        ({**RECT, "angle": "x"}, "obstacle[2].angle: expected a finite number"),
        ({**RECT, "velocity": [1, "a"]}, "obstacle[2].velocity: expected a finite number"),
        ({**RECT, "radius": 1.0}, "obstacle[2].radius: not a field of a rect"),
        ({"kind": "rect", "size": [1, 1]}, "obstacle[2].center: missing"),
        ({"kind": "box"}, "obstacle[2].kind: expected one of"),
        ({"kind": "polygon", "points": [[0, 0], [1, 0]]}, "obstacle[2].points: a polygon needs 3"),
        ({"kind": "polygon", "points": [[0, 0], [1, 1], [2, 2]]}, "obstacle[2].points: no area"),
        ({"kind": "polygon", "points": [[0, 0], [3, 0], [0, 1], [1, 1]]},
         "obstacle[2].points: edges 2 and 4 cross"),
        ({"kind": "polygon", "points": [[0, 0], [1, 0], "x"]}, "obstacle[2].points[3]: expected two"),
        ("circle", "obstacle[2]: expected a table"),
    ],
)
def test_validation_names_the_bad_field(d, message):
    with pytest.raises(ValueError) as e:
        Obstacle.from_dict(d, 2)
    assert str(e.value).startswith(message), str(e.value)


def test_label_may_be_a_name_and_direct_construction_validates():
    with pytest.raises(ValueError, match=r"^wall\.radius: must be > 0"):
        Obstacle.from_dict({**CIRCLE, "radius": 0}, "wall")
    with pytest.raises(ValueError, match=r"^obstacle\.size"):
        Obstacle("rect", center=(0, 0), size=(-1, 1))
    with pytest.raises(ValueError, match=r"^obstacle\[2\]\.radius"):
        parse_obstacles([CIRCLE, {**CIRCLE, "radius": 0}])


def test_center_at_moves_with_velocity():
    o = Obstacle.from_dict(RECT)
    assert o.center_at(0.0) == (6.0, 0.5)
    assert o.center_at(2.0) == pytest.approx((6.2, 0.1))
    segs, _ = geometry([o], 2.0)
    assert segs[:, [0, 2]].mean() == pytest.approx(6.2)
    assert segs[:, [1, 3]].mean() == pytest.approx(0.1)


def test_polygon_center_is_its_area_centroid_and_moves():
    p = Obstacle.from_dict({"kind": "polygon", "points": L_SHAPE, "velocity": [1, 0]})
    # L = 2x2 square (centroid (1,1), area 4) minus a 1x1 square (centroid (1.5,1.5), area 1)
    cx = (4 * 1 - 1 * 1.5) / 3
    assert p.center == pytest.approx((cx, cx))
    assert p.center_at(1.0) == pytest.approx((cx + 1, cx))


def test_geometry_rect_corners_counter_clockwise_and_rotated():
    r = Obstacle("rect", center=(1.0, 1.0), size=(2.0, 1.0), angle=math.pi / 2)
    segs, circles = geometry([r], 0.0)
    assert segs.shape == (4, 4) and circles.shape == (0, 3)
    # turned a quarter: 1 wide along x, 2 tall along y
    assert segs[:, [0, 2]].min() == pytest.approx(0.5) and segs[:, [0, 2]].max() == pytest.approx(1.5)
    assert segs[:, [1, 3]].min() == pytest.approx(0.0) and segs[:, [1, 3]].max() == pytest.approx(2.0)
    area = 0.5 * np.sum(segs[:, 0] * segs[:, 3] - segs[:, 2] * segs[:, 1])
    assert area == pytest.approx(2.0)  # positive: counter-clockwise
    np.testing.assert_allclose(segs[:, 2:], np.roll(segs[:, :2], -1, axis=0))  # a closed loop


def test_geometry_winds_a_clockwise_polygon_counter_clockwise():
    cw = Obstacle.from_dict({"kind": "polygon", "points": L_SHAPE[::-1]})
    segs, _ = geometry([cw], 0.0)
    assert 0.5 * np.sum(segs[:, 0] * segs[:, 3] - segs[:, 2] * segs[:, 1]) == pytest.approx(3.0)


def test_geometry_mixes_kinds_and_handles_empty():
    segs, circles = geometry([Obstacle.from_dict(d) for d in (CIRCLE, RECT, POLY)], 0.0)
    assert segs.shape == (8, 4)
    np.testing.assert_allclose(circles, [[1.0, 2.0, 0.5]])
    segs, circles = geometry([], 0.0)
    assert segs.shape == (0, 4) and circles.shape == (0, 3)


def test_disc_clearance_by_hand():
    rect = Obstacle("rect", center=(0.0, 0.0), size=(2.0, 2.0))
    circ = Obstacle("circle", center=(10.0, 0.0), radius=1.0)
    segs, circles = geometry([rect, circ], 0.0)
    pts = [[3.0, 0.0], [0.0, 0.0], [0.5, 0.0], [2.0, 2.0], [7.0, 0.0], [10.0, 0.0]]
    gap = disc_clearance(pts, 0.1, segs, circles)
    expect = [2.0 - 0.1, -1.0 - 0.1, -0.5 - 0.1, math.sqrt(2) - 0.1, 2.0 - 0.1, -1.0 - 0.1]
    np.testing.assert_allclose(gap, expect)


def test_disc_clearance_concave_polygon_and_overlaps():
    l_shape = Obstacle.from_dict({"kind": "polygon", "points": L_SHAPE})
    segs, circles = geometry([l_shape], 0.0)
    gap = disc_clearance([[1.5, 1.5], [0.5, 1.5], [0.5, 0.5]], 0.0, segs, circles)
    np.testing.assert_allclose(gap, [0.5, -0.5, -0.5])
    # inside two overlapping rects: a crossing-parity test would call this outside
    a = Obstacle("rect", center=(0.0, 0.0), size=(2.0, 2.0))
    b = Obstacle("rect", center=(0.5, 0.0), size=(2.0, 2.0))
    segs, circles = geometry([a, b], 0.0)
    assert inside_solids(np.array([[0.2, 0.1]]), segs).all()
    assert disc_clearance([[0.2, 0.1]], 0.05, segs, circles)[0] < 0


def test_disc_clearance_with_nothing_is_inf():
    assert np.isinf(disc_clearance([[0, 0], [1, 1]], 0.1, np.zeros((0, 4)), np.zeros((0, 3)))).all()


def test_pairwise_clearance_by_hand():
    gap = pairwise_clearance([[0, 0], [1, 0], [0, 0.2]], 0.15)
    assert np.isinf(np.diag(gap)).all()
    assert gap[0, 1] == pytest.approx(0.7) and gap[1, 0] == pytest.approx(0.7)
    assert gap[0, 2] == pytest.approx(-0.1)
    np.testing.assert_allclose(gap, gap.T)


coord = st.floats(-5, 5, allow_nan=False)


@given(coord, coord, st.floats(0.1, 3), st.floats(0.1, 3), st.floats(-4, 4), coord, coord)
def test_rect_clearance_is_the_signed_box_distance(cx, cy, w, h, angle, px, py):
    rect = Obstacle("rect", center=(cx, cy), size=(w, h), angle=angle)
    segs, circles = geometry([rect], 0.0)
    # the point in the rect's own frame
    c, s = math.cos(angle), math.sin(angle)
    lx, ly = c * (px - cx) + s * (py - cy), -s * (px - cx) + c * (py - cy)
    qx, qy = abs(lx) - w / 2, abs(ly) - h / 2
    outside = math.hypot(max(qx, 0), max(qy, 0))
    expect = outside if outside > 0 else max(qx, qy)
    assert disc_clearance([[px, py]], 0.0, segs, circles)[0] == pytest.approx(expect, abs=1e-9)


def test_loop_bounds_one_circle_per_solid():
    segs, _ = geometry([Obstacle("rect", center=(0.0, 0.0), size=(2.0, 2.0)),
                        Obstacle("rect", center=(5.0, 1.0), size=(0.6, 0.8), angle=0.4)], 0.0)
    centres, radii = loop_bounds(segs)
    np.testing.assert_allclose(centres, [[0.0, 0.0], [5.0, 1.0]], atol=1e-12)
    np.testing.assert_allclose(radii, [math.sqrt(2), 0.5])
    assert loop_bounds(np.zeros((0, 4)))[0].shape == (0, 2)
