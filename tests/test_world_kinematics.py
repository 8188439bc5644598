import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm import scenario as sc
from world.kinematics import (
    odometry,
    resolve_contacts,
    saturate,
    unicycle_step,
    wheel_speeds,
    wrap_angle,
)
from world.obstacles import Obstacle, disc_clearance, geometry, pairwise_clearance
from world.sim import WorldSim

R = 0.15  # paper-sim robot radius


def test_wrap_angle_half_open_interval():
    np.testing.assert_allclose(wrap_angle([0.0, math.pi, -math.pi, 3 * math.pi, 4.0, -4.0]),
                               [0.0, math.pi, math.pi, math.pi, 4.0 - 2 * math.pi,
                                -4.0 + 2 * math.pi])


def test_unicycle_step_by_hand():
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, math.pi / 2], [0.0, 0.0, 3.0]])
    new = unicycle_step(poses, np.array([1.0, 0.5, 0.0]), np.array([0.0, 1.0, 10.0]), 0.1)
    np.testing.assert_allclose(new[0], [0.1, 0.0, 0.0], atol=1e-15)
    # position moves along the old heading, then the heading turns (forward Euler)
    np.testing.assert_allclose(new[1], [1.0, 2.05, math.pi / 2 + 0.1], atol=1e-15)
    np.testing.assert_allclose(new[2], [0.0, 0.0, 4.0 - 2 * math.pi])  # wrapped
    assert new is not poses and poses[0, 0] == 0.0


def test_unicycle_step_accepts_one_pose_and_scalars():
    np.testing.assert_allclose(unicycle_step([0.0, 0.0, math.pi], 2.0, 0.0, 0.5),
                               [-1.0, 0.0, math.pi], atol=1e-15)


def test_wheel_speeds_appendix_a():
    vl, vr = wheel_speeds(0.3, 1.0, 0.26)
    assert vl == pytest.approx(0.3 - 0.13) and vr == pytest.approx(0.3 + 0.13)
    vl, vr = wheel_speeds(np.array([0.0, 1.0]), np.array([2.0, 0.0]), 0.5)
    np.testing.assert_allclose(vl, [-0.5, 1.0])
    np.testing.assert_allclose(vr, [0.5, 1.0])


def test_saturate_by_hand():
    # right wheel at 1.2 m/s against a 1.0 limit: everything scales by 1/1.2
    v, w = saturate(1.0, 2.0, 0.2, 1.0)
    assert v == pytest.approx(1 / 1.2) and w == pytest.approx(2 / 1.2)
    v, w = saturate(0.2, 0.5, 0.2, 1.0)  # within limits: untouched
    assert (v, w) == (pytest.approx(0.2), pytest.approx(0.5))
    v, w = saturate(0.0, 0.0, 0.2, 1.0)
    assert (v, w) == (0.0, 0.0)


@given(st.floats(-5, 5), st.floats(-20, 20), st.floats(0.05, 0.5), st.floats(0.05, 2))
def test_saturate_keeps_curvature_and_limits_wheels(v, w, base, vmax):
    sv, sw = saturate(v, w, base, vmax)
    vl, vr = wheel_speeds(sv, sw, base)
    assert max(abs(vl), abs(vr)) <= vmax * (1 + 1e-12)
    assert sv * w == pytest.approx(v * sw, abs=1e-12)  # same ratio omega / v
    assert abs(sv) <= abs(v) and abs(sw) <= abs(w)


def test_odometry_exact_without_errors():
    ds, dphi = odometry(np.array([0.1, -0.2]), np.array([0.01, 0.0]), None)
    np.testing.assert_allclose(ds, [0.1, -0.2])
    np.testing.assert_allclose(dphi, [0.01, 0.0])


def test_odometry_systematic_errors_by_hand():
    ds, dphi = odometry(0.5, 0.1, None, scale_err=0.02, bias_per_m=0.04)
    assert ds == pytest.approx(0.51)
    assert dphi == pytest.approx(0.1 + 0.02)
    ds, dphi = odometry(-0.5, 0.0, None, bias_per_m=0.04)  # backwards still drifts the same way
    assert dphi == pytest.approx(0.02)


def test_odometry_noise_is_seeded_and_scaled():
    a = odometry(np.full(20000, 0.01), np.zeros(20000), np.random.default_rng(3), noise=0.1)
    b = odometry(np.full(20000, 0.01), np.zeros(20000), np.random.default_rng(3), noise=0.1)
    np.testing.assert_array_equal(a[0], b[0])
    assert np.std(a[0]) == pytest.approx(0.001, rel=0.05)
    assert np.std(a[1]) == pytest.approx(0.001, rel=0.05)  # 0.1 rad per metre of 1 cm
    with pytest.raises(ValueError, match="Generator"):
        odometry(0.1, 0.0, None, noise=0.1)


def wall_at(x):
    """A thick wall whose face is the line x = `x`."""
    return geometry([Obstacle("rect", center=(x + 0.5, 0.0), size=(1.0, 10.0))], 0.0)


def test_contacts_block_motion_into_a_wall_but_let_heading_turn():
    segs, circles = wall_at(1.0)
    old = np.array([[0.80, 0.0, 0.0], [0.0, 3.0, 0.0]])
    new = np.array([[0.86, 0.0, 0.2], [0.06, 3.0, 0.1]])  # robot 0 would poke 1 cm into it
    poses, hit = resolve_contacts(old, new, R, segs, circles)
    np.testing.assert_allclose(poses[0], [0.80, 0.0, 0.2])
    np.testing.assert_allclose(poses[1], new[1])
    assert hit.tolist() == [True, False]


def test_contacts_allow_sliding_along_and_backing_out_of_an_overlap():
    segs, circles = wall_at(1.0)
    old = np.array([[0.80, 0.0, 0.0], [0.90, 2.0, 0.0]])  # robot 1 already 5 cm in the wall
    new = np.array([[0.80, 0.05, 0.0], [0.88, 2.0, 0.0]])
    poses, hit = resolve_contacts(old, new, R, segs, circles)
    np.testing.assert_allclose(poses, new)
    assert not hit.any()
    poses, hit = resolve_contacts(old, np.array([[0.8, 0, 0], [0.92, 2.0, 0]]), R, segs, circles)
    assert hit.tolist() == [False, True] and poses[1, 0] == 0.90


def test_contacts_between_two_robots():
    empty = np.zeros((0, 4)), np.zeros((0, 3))
    old = np.array([[0.0, 0.0, 0.0], [0.35, 0.0, math.pi], [3.0, 0.0, 0.0]])
    new = np.array([[0.0, 0.0, 0.0], [0.28, 0.0, math.pi], [3.1, 0.0, 0.0]])  # 1 drives into 0
    poses, hit = resolve_contacts(old, new, R, *empty)
    np.testing.assert_allclose(poses[:, :2], [[0.0, 0.0], [0.35, 0.0], [3.1, 0.0]])
    assert hit.tolist() == [True, True, False]  # both in the collision; only the mover stays back
    # head on, each alone would still be clear: both stay back
    new = np.array([[0.04, 0.0, 0.0], [0.31, 0.0, math.pi], [3.1, 0.0, 0.0]])
    poses, hit = resolve_contacts(old, new, R, *empty)
    np.testing.assert_allclose(poses[:2, :2], old[:2, :2])
    assert hit.tolist() == [True, True, False]


def test_contacts_cascade_when_a_blocked_robot_stays_in_the_way():
    segs, circles = wall_at(1.0)
    # robot 0 is stopped by the wall; robot 1, right behind, would drive into its old place
    old = np.array([[0.84, 0.0, 0.0], [0.52, 0.0, 0.0]])
    new = np.array([[0.86, 0.0, 0.0], [0.56, 0.0, 0.0]])
    poses, hit = resolve_contacts(old, new, R, segs, circles)
    np.testing.assert_allclose(poses[:, :2], old[:, :2])
    assert hit.all()


def test_contacts_ignore_robots_that_are_not_in_the_world():
    empty = np.zeros((0, 4)), np.zeros((0, 3))
    old = np.array([[0.0, 0.0, 0.0], [0.35, 0.0, 0.0]])
    new = np.array([[0.1, 0.0, 0.0], [0.35, 0.0, 0.0]])
    poses, hit = resolve_contacts(old, new, R, *empty, active_mask=[True, False])
    np.testing.assert_allclose(poses, new)
    assert not hit.any()


@given(st.integers(0, 2**32 - 1))
def test_contacts_never_create_an_overlap(seed):
    rng = np.random.default_rng(seed)
    n = 12
    segs, circles = geometry([Obstacle("rect", center=(1.0, 1.0), size=(0.6, 0.4), angle=0.5),
                              Obstacle("circle", center=(-0.5, 0.8), radius=0.3)], 0.0)
    old = np.column_stack([rng.uniform(-1.5, 2.5, (n, 2)), rng.uniform(-3, 3, n)])
    step = rng.uniform(-0.2, 0.2, (n, 3))
    poses, hit = resolve_contacts(old, old + step, R, segs, circles)
    gap_old = disc_clearance(old[:, :2], R, segs, circles)
    gap_new = disc_clearance(poses[:, :2], R, segs, circles)
    assert np.all((gap_new >= -1e-12) | (gap_new >= gap_old - 1e-12))
    pair_old, pair_new = pairwise_clearance(old[:, :2], R), pairwise_clearance(poses[:, :2], R)
    assert np.all((pair_new >= -1e-12) | (pair_new >= pair_old - 1e-12))
    np.testing.assert_array_equal(poses[:, 2], old[:, 2] + step[:, 2])  # headings always turn
    moved_back = np.any(poses[:, :2] != (old + step)[:, :2], axis=1)
    assert np.all(hit[moved_back])


def test_a_removed_body_is_gone_from_sensors_contacts_and_truth():
    """`remove` (scenario event, `swarm kill --remove`): the body leaves the arena."""
    s = sc.from_dict({"team": [{"formation": "column", "robots": [1, 2, 3],
                                "start": {"layout": "column", "spacing": 0.5}}],
                      "event": [{"t": 1.0, "remove": 1}]})
    assert s.events[0].action == "remove" and s.events[0].remove == 1
    w = WorldSim(s)
    ir, _ = w.sense()
    front = w.body.sensor_angles.index(0.0)
    assert ir[w.index[2], front] < w.body.range_max  # robot 2 sees robot 1 ahead
    w.remove(1)
    ir, _ = w.sense()
    assert ir[w.index[2], front] == w.body.range_max
    assert sorted(w.truth_robots()) == [2, 3]
    # robot 2 drives into where robot 1 stands: no contact any more
    speed = np.array([0.0, 0.5, 0.0])
    for _ in range(100):
        hit = w.step(speed, np.zeros(3))
        assert 1 not in hit and 2 not in hit
    assert w.poses[w.index[2], 0] > w.poses[w.index[1], 0]


def test_remove_event_is_validated():
    with pytest.raises(sc.ScenarioError, match=r"event\[1\]\.remove: robot 9"):
        sc.from_dict({"team": [{"formation": "column", "robots": [1, 2]}],
                      "event": [{"t": 1.0, "remove": 9}]})


def test_encoder_counts_are_the_odometry_summed():
    """WorldSim.enc (realtime sensors' `enc`): each tick's encoder increments added up, so a
    robot that missed samples takes the difference of two counts for what it missed."""
    s = sc.from_dict({"team": [{"formation": "column", "robots": [1, 2],
                                "start": {"layout": "column", "spacing": 1.0}}],
                      "odometry_drift": [0.02, 0.01]})
    w = WorldSim(s)
    total = np.zeros((2, 2))
    for k in range(60):
        w.step(np.array([0.3, 0.2]), np.array([0.1 * math.sin(k / 7), -0.2]))
        total += w.odom
    assert np.allclose(w.enc, total, atol=1e-12) and abs(w.enc[0, 0]) > 0.3


@pytest.mark.parametrize("platform", ["paper-sim", "khepera"])
def test_the_kernels_robot_loop_moves_as_numpy_does(platform):
    """free_step (the compiled kernel's one robot at a time, run here as whatever this install
    has) against saturate + unicycle_step: the same numbers bit for bit; and where it says
    nobody touches anything, resolve_contacts indeed changes nothing."""
    from swarm.bodies import body
    from world.kinematics import free_odometry, free_step, resolve_contacts, saturate
    from world.obstacles import Obstacle, geometry

    b = body(platform)
    outcomes = set()
    for seed in range(60):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(1, 12))
        scale = b.radius / 0.15
        obs = [Obstacle("rect", center=tuple(rng.uniform(-3, 3, 2) * scale),
                        size=tuple(rng.uniform(0.2, 1.5, 2) * scale)),
               Obstacle("circle", center=tuple(rng.uniform(-3, 3, 2) * scale),
                        radius=float(rng.uniform(0.1, 0.5) * scale))]
        segs, circs = geometry(obs[: int(rng.integers(0, 3))], 0.0)
        box = rng.uniform(0.3, 2.0) * np.sqrt(n) * scale
        poses = np.column_stack([rng.uniform(-box, box, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
        speed = rng.uniform(-1.5, 1.5, n) * b.max_speed
        omega = rng.normal(0, 3, n)
        here = rng.random(n) > 0.15
        dt = float(rng.uniform(0.02, 0.3))
        want_v, want_w = saturate(speed, omega, b.wheel_base, b.max_speed)
        want = unicycle_step(poses, want_v, want_w, dt)
        want[~here] = poses[~here]
        v, w, new = np.empty(n), np.empty(n), np.empty((n, 3))
        clear = free_step(poses, speed, omega, dt, b.wheel_base, b.max_speed, b.radius, segs,
                          circs, here.view(np.uint8), v, w, new)
        assert v.tobytes() == want_v.tobytes() and w.tobytes() == want_w.tobytes()
        assert new.tobytes() == want.tobytes()
        if clear:
            out, hit = resolve_contacts(poses, new, b.radius, segs, circs, active_mask=here)
            assert not hit.any() and out.tobytes() == new.tobytes()
        outcomes.add(clear)
        # the odometry of that move, drift and all, and the encoders' sums
        drift = (float(rng.uniform(-0.05, 0.05)), float(rng.uniform(-0.1, 0.1)))
        enc0 = rng.normal(0, 5, (n, 2))
        ds, dphi = odometry(v * dt, wrap_angle(new[:, 2] - poses[:, 2]), None, *drift)
        want_odom, want_enc = np.column_stack([ds, dphi]), enc0 + np.column_stack([ds, dphi])
        odom, enc = np.empty((n, 2)), enc0.copy()
        free_odometry(poses, new, v, dt, *drift, odom, enc)
        assert odom.tobytes() == want_odom.tobytes() and enc.tobytes() == want_enc.tobytes()
    assert outcomes == {True, False}
