import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.bodies import body
from world.obstacles import Obstacle, geometry
from world.sensors import (
    ir_readings,
    ray_cast,
    ray_offsets,
    vision_reading,
    vision_readings,
)

SIM = body("paper-sim")  # r = 0.15, nine sensors -120..120 deg, 0 to 0.6 m
FRONT = SIM.sensor_angles.index(0.0)
NONE = np.zeros((0, 4)), np.zeros((0, 3))


def wall_at(x):
    """A thick wall whose face is the line x = `x`."""
    return geometry([Obstacle("rect", center=(x + 0.5, 0.0), size=(1.0, 10.0))], 0.0)


def test_ray_straight_at_a_wall():
    segs, circles = wall_at(1.0)
    d = ray_cast([[0.0, 0.0], [0.0, 0.3], [0.0, 0.0]], [0.0, 0.0, math.pi / 3], 2.0, segs, circles)
    np.testing.assert_allclose(d, [1.0, 1.0, 2.0])
    assert ray_cast([[0.0, 0.0]], [0.0], 0.6, segs, circles)[0] == 0.6  # beyond range
    assert ray_cast([[0.0, 0.0]], [math.pi], 5.0, segs, circles)[0] == 5.0  # facing away


def test_loose_segment_is_two_sided_unless_solid():
    seg = np.array([[1.0, -1.0, 1.0, 1.0]])  # winding makes x < 1 its inner side
    assert ray_cast([[0, 0]], [0.0], 2.0, seg, NONE[1], solid=False)[0] == pytest.approx(1.0)
    assert ray_cast([[2, 0]], [math.pi], 2.0, seg, NONE[1], solid=False)[0] == pytest.approx(1.0)
    assert ray_cast([[0, 0]], [0.0], 2.0, seg, NONE[1])[0] == 0.0


def test_ray_from_inside_a_solid_reads_zero():
    rect = geometry([Obstacle("rect", center=(0.0, 0.0), size=(2.0, 2.0))], 0.0)
    circ = np.array([[5.0, 0.0, 1.0]])
    assert ray_cast([[0.5, 0.0]], [0.0], 2.0, *rect)[0] == 0.0
    assert ray_cast([[0.5, 0.0]], [0.0], 2.0, *rect, solid=False)[0] == pytest.approx(0.5)
    assert ray_cast([[5.5, 0.0]], [2.0], 2.0, NONE[0], circ)[0] == 0.0


def test_ray_missing_and_hitting_a_circle():
    circ = np.array([[1.0, 0.5, 0.4]])
    assert ray_cast([[0, 0]], [0.0], 2.0, NONE[0], circ)[0] == 2.0  # passes 0.1 below
    assert ray_cast([[0, 0]], [math.atan2(0.5, 1.0)], 2.0, NONE[0], circ)[0] == pytest.approx(
        math.hypot(1.0, 0.5) - 0.4)  # straight at the centre
    assert ray_cast([[0, 0]], [math.pi], 2.0, NONE[0], circ)[0] == 2.0  # behind the ray


def test_ray_grazing_a_circle():
    # the line y = 0 touches a circle of radius 0.5 centred at (1, 0.5) at x = 1
    assert ray_cast([[0, 0]], [0.0], 2.0, NONE[0], [[1.0, 0.5, 0.5]])[0] == pytest.approx(1.0)
    assert ray_cast([[0, 0]], [0.0], 2.0, NONE[0], [[1.0, 0.5, 0.5 - 1e-4]])[0] == 2.0
    r = 0.5 + 1e-4
    assert ray_cast([[0, 0]], [0.0], 2.0, NONE[0], [[1.0, 0.5, r]])[0] == pytest.approx(
        1.0 - math.sqrt(r * r - 0.25))


def test_ray_at_a_rotated_rect():
    # a unit square turned 45 deg about (2, 0): a diamond with a corner at x = 2 - sqrt(2)/2
    diamond = geometry([Obstacle("rect", center=(2.0, 0.0), size=(1.0, 1.0),
                                 angle=math.pi / 4)], 0.0)
    h = math.sqrt(2) / 2
    d = ray_cast([[0, 0], [0, 0.2], [0, h + 0.01], [2.0, 3.0]], [0, 0, 0, -math.pi / 2],
                 5.0, *diamond)
    np.testing.assert_allclose(d, [2 - h, 2 - h + 0.2, 5.0, 3 - h])


@given(st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-7, 7)),
                min_size=1, max_size=20),
       st.floats(0.01, 3.0))
def test_ray_cast_distances_are_bounded(rays, max_range):
    segs, circles = geometry([
        Obstacle("rect", center=(1.0, 0.0), size=(0.5, 2.0), angle=0.3),
        Obstacle("polygon", points=((-1, -1), (-2, -1), (-1.5, 0), (-2, 1), (-1, 1))),
        Obstacle("circle", center=(0.0, 2.0), radius=0.4)], 0.0)
    o = np.array([r[:2] for r in rays])
    d = ray_cast(o, [r[2] for r in rays], max_range, segs, circles)
    assert d.shape == (len(rays),)
    assert np.all((d >= 0) & (d <= max_range))


def test_ray_offsets_slice_the_cone():
    np.testing.assert_allclose(np.degrees(ray_offsets(math.radians(30), 3)), [-10, 0, 10])
    np.testing.assert_allclose(ray_offsets(0.5, 1), [0.0])


def test_robot_facing_a_wall():
    segs, circles = wall_at(1.0)
    ir = ir_readings([[0.5, 0.0, 0.0]], SIM, segs, circles)
    assert ir.shape == (1, 9)
    assert ir[0, FRONT] == pytest.approx(1.0 - 0.5 - 0.15)  # measured from the rim
    # +-30 deg sensors: the rim point, then the ray nearest the wall normal (+-20 deg)
    x0 = 0.5 + 0.15 * math.cos(math.radians(30))
    assert ir[0, FRONT + 1] == pytest.approx((1.0 - x0) / math.cos(math.radians(20)))
    assert ir[0, FRONT - 1] == pytest.approx(ir[0, FRONT + 1])
    assert ir[0, 0] == ir[0, -1] == SIM.range_max  # the +-120 deg ones look back
    assert np.all(ir[0, [0, 1, 7, 8]] == SIM.range_max)


def test_robot_does_not_see_itself():
    ir = ir_readings([[0.0, 0.0, 0.7]], SIM, *NONE)
    assert np.all(ir == SIM.range_max)
    assert np.all(ir_readings([[0.0, 0.0, 0.7]], SIM, *NONE, exclude_self=False) == SIM.range_max)


def test_robot_sees_another_robot():
    poses = [[0.0, 0.0, 0.0], [0.7, 0.0, math.pi / 2]]
    ir = ir_readings(poses, SIM, *NONE)
    assert ir[0, FRONT] == pytest.approx(0.7 - 0.3)
    left = SIM.sensor_angles.index(math.radians(90))  # robot 1 faces +y: 0 is on its left
    assert ir[1, left] == pytest.approx(0.4)
    assert np.sum(ir < SIM.range_max) == 2  # the +-30 deg cones pass beside the other disc


def test_robots_not_in_the_world_are_not_seen():
    poses = [[0.0, 0.0, 0.0], [0.7, 0.0, math.pi]]
    ir = ir_readings(poses, SIM, *NONE, active=[True, False])
    assert np.all(ir == SIM.range_max)


def test_sensors_buried_in_an_obstacle_read_zero():
    big = geometry([Obstacle("rect", center=(0.0, 0.0), size=(4.0, 4.0))], 0.0)
    assert np.all(ir_readings([[0.0, 0.0, 1.0]], SIM, *big) == 0.0)  # no edge within range
    # half in, facing out of the face x = 2: the rear sensors are inside, the front ones see
    # nothing ahead, the +-90 deg ones sit exactly on the face
    ir = ir_readings([[2.0, 0.0, 0.0]], SIM, *big)[0]
    assert ir[0] == ir[-1] == 0.0
    assert np.all(ir[2:7] == SIM.range_max)
    gus = body("gusmao")
    assert np.all(ir_readings([[0.0, 0.0, 1.0]], gus, *big) == gus.range_min)
    assert ray_cast([[0.0, 0.0]], [0.0], 0.5, *big)[0] == 0.0


def test_readings_clip_at_range_min():
    gus = body("gusmao")  # reads 0.10 to 0.80
    segs, circles = wall_at(1.0)
    ir = ir_readings([[1.0 - 0.15 - 0.05, 0.0, 0.0]], gus, segs, circles)
    assert ir[0, FRONT] == pytest.approx(0.10)
    assert ir.min() >= 0.10 and ir.max() <= 0.80


def test_sensor_width_is_covered_by_its_rays():
    # a thin post 12 deg off the front axis: inside the 30 deg cone, off its axis
    angle = math.radians(12)
    post = np.array([[0.15 + 0.3 * math.cos(angle), 0.3 * math.sin(angle), 0.02]])
    one = ir_readings([[0.0, 0.0, 0.0]], SIM, NONE[0], post, rays_per_sensor=1)
    three = ir_readings([[0.0, 0.0, 0.0]], SIM, NONE[0], post, rays_per_sensor=3)
    assert np.all(one == SIM.range_max)
    assert three[0, FRONT] < 0.3


def test_noise_only_on_readings_that_saw_something():
    gus = dataclasses.replace(body("gusmao"), noise=0.05)
    segs, circles = wall_at(1.0)
    poses = [[0.5, 0.0, 0.0]]
    exact = ir_readings(poses, gus, segs, circles)
    a = ir_readings(poses, gus, segs, circles, rng=np.random.default_rng(7))
    b = ir_readings(poses, gus, segs, circles, rng=np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    saw = exact < gus.range_max
    assert saw.any() and (~saw).any()
    np.testing.assert_array_equal(a[~saw], gus.range_max)
    assert np.all(a[saw] != exact[saw])
    assert np.all(np.abs(a[saw] / exact[saw] - 1) < 0.3)
    assert a.min() >= gus.range_min and a.max() <= gus.range_max


def brute_force(poses, b, segs, circles, k=3):
    """Every ray against everything, one robot at a time: the reference for the broad phase."""
    poses = np.asarray(poses, float)
    out = np.empty((len(poses), len(b.sensor_angles)))
    offsets = ray_offsets(b.sensor_width, k)
    for i, (x, y, phi) in enumerate(poses):
        others = np.delete(poses, i, axis=0)
        discs = np.vstack([circles, np.column_stack([others[:, :2], np.full(len(others), b.radius)])])
        for s, theta in enumerate(b.sensor_angles):
            o = [x + b.radius * math.cos(phi + theta), y + b.radius * math.sin(phi + theta)]
            d = ray_cast([o] * k, phi + theta + offsets, b.range_max, segs, discs)
            out[i, s] = min(max(d.min(), b.range_min), b.range_max)
    return out


def random_scene(rng, n):
    obstacles = [Obstacle("rect", center=tuple(rng.uniform(-2, 2, 2)),
                          size=tuple(rng.uniform(0.1, 0.8, 2)), angle=float(rng.uniform(-3, 3)))
                 for _ in range(4)]
    obstacles.append(Obstacle("circle", center=tuple(rng.uniform(-2, 2, 2)), radius=0.3))
    obstacles.append(Obstacle("polygon", points=((0, 0), (0.6, 0), (0.3, 0.2), (0.6, 0.5),
                                                 (0, 0.5)), velocity=(0.3, -0.2)))
    if rng.uniform() < 0.5:  # big enough to bury a robot out of reach of every edge
        obstacles.append(Obstacle("rect", center=tuple(rng.uniform(-1, 1, 2)), size=(2.5, 1.8),
                                  angle=float(rng.uniform(-3, 3))))
    poses = np.column_stack([rng.uniform(-2.5, 2.5, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
    return poses, geometry(obstacles, float(rng.uniform(0, 3)))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["paper-sim", "khepera", "gusmao"]))
def test_broad_phase_matches_brute_force(seed, name):
    b = body(name)
    rng = np.random.default_rng(seed)
    scale = b.diameter / 0.3  # keep the scene in proportion to the robot
    poses, (segs, circles) = random_scene(rng, 15)
    poses[:, :2] *= scale
    segs, circles = segs * scale, circles * scale
    np.testing.assert_allclose(ir_readings(poses, b, segs, circles),
                               brute_force(poses, b, segs, circles), atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(-math.pi, math.pi), st.floats(-50, 50),
       st.floats(-50, 50))
def test_readings_do_not_change_when_the_scene_moves(seed, angle, tx, ty):
    poses, (segs, circles) = random_scene(np.random.default_rng(seed), 12)
    c, s = math.cos(angle), math.sin(angle)

    def move(xy):
        return np.column_stack([c * xy[:, 0] - s * xy[:, 1] + tx, s * xy[:, 0] + c * xy[:, 1] + ty])

    poses2 = np.column_stack([move(poses[:, :2]), poses[:, 2] + angle])
    segs2 = np.hstack([move(segs[:, :2]), move(segs[:, 2:])])
    circles2 = np.column_stack([move(circles[:, :2]), circles[:, 2]])
    np.testing.assert_allclose(ir_readings(poses2, SIM, segs2, circles2),
                               ir_readings(poses, SIM, segs, circles), atol=1e-7)


def test_vision_reading_exact():
    d, b = vision_reading([0.0, 0.0, math.pi / 2], [1.0, 1.0, 0.0])
    assert d == pytest.approx(math.sqrt(2)) and b == pytest.approx(-math.pi / 4)
    d, b = vision_reading([0.0, 0.0, math.pi - 0.1], [-1.0, -0.2, 0.0])  # wraps past pi
    expect = math.atan2(-0.2, -1.0) - (math.pi - 0.1) + 2 * math.pi
    assert b == pytest.approx(expect) and -math.pi < b <= math.pi


def test_vision_noise_is_bounded_uniform_and_seeded():
    rng = np.random.default_rng(5)
    n = 5000
    poses = np.zeros((n + 1, 3))
    poses[-1] = [2.0, 0.0, 0.0]
    leaders = np.r_[np.full(n, n), -1]
    d, b = vision_readings(poses, leaders, rng)
    assert np.isnan(d[-1]) and np.isnan(b[-1])
    rel = d[:-1] / 2.0 - 1
    assert rel.min() >= -0.10 and rel.max() <= 0.10 and rel.max() > 0.09 and rel.min() < -0.09
    err = np.degrees(b[:-1])
    assert err.min() >= -9.0 and err.max() <= 9.0 and err.max() > 8.5 and err.min() < -8.5
    again = vision_readings(poses, leaders, np.random.default_rng(5))
    np.testing.assert_array_equal(again[0], d)
    one = vision_reading([0.0, 0.0, 0.0], [2.0, 0.0, 0.0], np.random.default_rng(9))
    assert abs(one[0] / 2 - 1) <= 0.1 and abs(one[1]) <= 0.05 * math.pi


def test_vision_readings_match_the_single_reading():
    poses = np.array([[0.0, 0.0, 0.3], [1.0, 2.0, -2.0], [-1.0, 0.5, 3.0]])
    d, b = vision_readings(poses, [1, 2, 0])
    for i, j in enumerate([1, 2, 0]):
        assert (d[i], b[i]) == pytest.approx(vision_reading(poses[i], poses[j]))


def _world(seed: int, n: int):
    """Robots crowded among boxes and posts, some inside them and some touching each other."""
    rng = np.random.default_rng(seed)
    obs = [Obstacle("rect", center=tuple(rng.uniform(-3, 3, 2)), size=tuple(rng.uniform(0.2, 2, 2)))
           for _ in range(3)]
    obs += [Obstacle("circle", center=tuple(rng.uniform(-3, 3, 2)), radius=float(rng.uniform(0.1, 0.8)))
            for _ in range(3)]
    segs, circs = geometry(obs, 0.0)
    box = 0.5 * math.sqrt(n)
    poses = np.column_stack([rng.uniform(-box, box, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
    poses[1] = poses[0] + [0.3, 0.0, 0.0]  # rims touching (paper-sim's r = 0.15)
    poses[2] = [segs[0, 0], segs[0, 1], 0.3]  # on a box's corner
    return poses, segs, circs


@pytest.mark.parametrize("platform", ["paper-sim", "khepera", "gusmao"])
@pytest.mark.parametrize("n", [7, 150])
def test_the_kernels_ray_loop_reads_numpys_numbers_bit_for_bit(platform, n):
    """_cast_scalar (the compiled kernel's, run here as whatever this install has) against
    _cast_numpy (plain Python's), signed zeros and all: each robot's every sensor."""
    from world import neighbours
    from world import sensors as sen

    b = body(platform)
    for seed in range(4):
        poses, segs, circs = _world(seed, n)
        if platform == "khepera":
            poses[:, :2] *= 0.08
        cx, cy, phi = poses[:, 0].copy(), poses[:, 1].copy(), poses[:, 2].copy()
        r, reach, k = b.radius, b.range_max, 3
        key = (tuple(b.sensor_angles), b.sensor_width, r, k)
        pairs = None
        if n > neighbours.DENSE_MAX:
            rj, ri = neighbours.close_pairs(cx, cy, r + reach + r, self_pairs=False)[::-1]
            pairs = (rj, np.searchsorted(ri, np.arange(n + 1)))
        for s, c in ((segs, circs), (np.zeros((0, 4)), np.zeros((0, 3)))):
            a = sen._cast_scalar(cx, cy, phi, sen._rays_rw(*key), k, r, reach, s, c, True, pairs)
            want = sen._cast_numpy(cx, cy, phi, sen._rays(*key), k, r, reach, s, c, True, pairs)
            assert (want < reach).mean() > 0.02  # robots and obstacles seen
            assert a.tobytes() == want.tobytes()
