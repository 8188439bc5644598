"""Every equation of Sects. 4.1-4.3 on hand-computed cases."""

import math

import numpy as np
import pytest

from agents import dynamics as dyn
from swarm.bodies import body
from swarm.params import for_platform, hierarchy_holds

P = for_platform("paper-sim", 0.02)
B = body("paper-sim")
PI = math.pi


def test_column_attractor_sits_at_leader_direction():
    psi = 0.8
    att, rep = dyn.fixed_points(lambda ph: dyn.f_column(ph, psi, 1.5))
    assert att == pytest.approx([psi], abs=1e-3)
    assert rep == pytest.approx([dyn.wrap(psi + PI)], abs=1e-3)
    # relaxes toward psi from either side, at rate lambda
    assert dyn.f_column(psi - 0.1, psi, 1.5) == pytest.approx(1.5 * math.sin(0.1))
    assert dyn.f_column(psi + 0.1, psi, 1.5) < 0


def _oblique_attractor(l, l_d=1.5, psi=0.3, dpsi=PI / 4):
    f = lambda ph: dyn.f_oblique(ph, psi, dpsi, l, l_d, 1.5, PI / 4, 0.15)  # noqa: E731
    att, _ = dyn.fixed_points(f)
    assert len(att) == 1
    return att[0]


def test_oblique_attractor_at_desired_distance_is_psi_plus_dpsi():
    assert _oblique_attractor(1.5) == pytest.approx(0.3 + PI / 4, abs=1e-3)


def test_oblique_attractor_toward_leader_when_far_away_when_close():
    psi, dpsi = 0.3, PI / 4
    far, close = _oblique_attractor(3.0), _oblique_attractor(0.5)
    # too far: the attractor leans to psi_approach = psi + dpsi - gamma = psi (toward leader)
    assert abs(dyn.wrap(far - psi)) < 0.05
    # too close: it leans to psi_divert = psi + dpsi + gamma, away from the leader
    assert abs(dyn.wrap(close - (psi + dpsi + PI / 4))) < 0.05
    # negative dpsi mirrors it
    f = lambda ph: dyn.f_oblique(ph, psi, -dpsi, 3.0, 1.5, 1.5, PI / 4, 0.15)  # noqa: E731
    assert dyn.fixed_points(f)[0] == pytest.approx([psi], abs=0.05)


def test_approach_strength_sigmoid():
    assert dyn.approach_strength(1.5, 1.5, 0.15) == pytest.approx(0.5)
    assert dyn.approach_strength(1.5 + 0.15, 1.5, 0.15) == pytest.approx(1 / (1 + math.exp(-1)))
    assert dyn.approach_strength(-1e6, 1.5, 0.15) == 0.0


def test_oblique_directions_eq_8_10():
    assert dyn.oblique_directions(0.2, 0.5, 0.7) == pytest.approx((0.2 + 0.5 - 0.7, 0.2 + 0.5 + 0.7))
    assert dyn.oblique_directions(0.2, -0.5, 0.7) == pytest.approx((0.2 - 0.5 + 0.7, 0.2 - 0.5 - 0.7))


def test_line_is_oblique_with_right_angle():
    att = dyn.fixed_points(lambda ph: dyn.f_oblique(ph, 0.0, PI / 2, 1.5, 1.5, 1.5, PI / 4, 0.15))[0]
    assert att == pytest.approx([PI / 2], abs=1e-3)


def test_v_column_sign_flip_eq_4():
    assert dyn.v_column(2.0, 1.5, 0.3, 2.0) == pytest.approx(0.3 + 0.25)
    assert dyn.v_column(1.5, 1.5, 0.3, 2.0) == pytest.approx(0.3)
    # closer than desired: the reference velocity changes sign
    assert dyn.v_column(1.0, 1.5, 0.3, 2.0) == pytest.approx(-0.3 - 0.25)


def test_relax_eq_5_23():
    assert dyn.relax(0.0, 1.0, 10.0, 0.02) == pytest.approx(0.2)
    v = 0.0
    for _ in range(500):
        v = dyn.relax(v, 0.7, 10.0, 0.02)
    assert v == pytest.approx(0.7)


def test_v_obstacle_eq_24_and_lead_speed():
    assert dyn.v_obstacle(0.4, 4.0) == pytest.approx(0.1)
    assert dyn.v_lead(10.0, 0.05, 0.4, 1.5) == pytest.approx(0.4)
    # it slows down on the target itself, so that it gets inside the radius in finite time
    assert dyn.v_lead(0.3, 0.05, 0.4, 1.5) == pytest.approx(0.2)
    assert dyn.v_lead(0.06, 0.05, 0.4, 1.5) == pytest.approx(0.04)
    assert dyn.v_lead(0.05, 0.05, 0.4, 1.5) == 0.0


def test_eq_4_leaves_a_follower_of_a_standing_leader_still():
    """With v_j = 0 and l = l_d, eq. (4) gives v = 0 whatever the bearing."""
    assert dyn.v_column(1.5, 1.5, 0.0, 1.5) == 0.0


def test_slot_offset_zero_at_the_slot_and_rotates_with_the_leader():
    # leader heading 0.3, follower at its slot of row (dpsi = pi/4, l = 1.5): it sees the
    # leader at psi = phi - dpsi with phi = 0.3
    phi_l, dpsi, l_d = 0.3, math.pi / 4, 1.5
    ex, ey = dyn.slot_offset(l_d, phi_l - dpsi, phi_l, dpsi, l_d)
    assert math.hypot(ex, ey) == pytest.approx(0.0, abs=1e-12)
    # seen straight ahead at the right distance instead: the slot is off by the chord
    ex, ey = dyn.slot_offset(l_d, phi_l, phi_l, dpsi, l_d)
    assert math.hypot(ex, ey) == pytest.approx(2 * l_d * math.sin(dpsi / 2))


def test_slot_speed_weight_and_heading_terms():
    assert dyn.v_slot(0.0, 1.0, 0.0, 0.4, 1.5) == 0.0
    assert dyn.v_slot(0.3, 0.0, 0.0, 0.4, 1.5) == pytest.approx(0.2)
    assert dyn.v_slot(3.0, 0.0, 0.0, 0.4, 1.5) == pytest.approx(0.4)
    assert dyn.v_slot(0.3, math.pi, 0.0, 0.4, 1.5) == pytest.approx(-0.2)  # slot behind
    assert dyn.slot_weight(0.0, 0.06) == 0.0
    assert dyn.slot_weight(0.06, 0.06) == pytest.approx(0.5)
    assert dyn.slot_weight(0.01, 0.0) == 1.0
    assert dyn.standing_weight(0.0, 0.1) == 1.0
    assert dyn.standing_weight(0.05, 0.1) == pytest.approx(0.5)
    assert dyn.standing_weight(0.4, 0.1) == 0.0
    # far from the slot the heading goes to the slot, at it to the leader's heading
    att, _ = dyn.fixed_points(lambda ph: dyn.f_slot(ph, 1.0, -0.5, 1.0, 1.5))
    assert att == [pytest.approx(1.0, abs=1e-3)]
    att, _ = dyn.fixed_points(lambda ph: dyn.f_slot(ph, 1.0, -0.5, 0.0, 1.5))
    assert att == [pytest.approx(-0.5, abs=1e-3)]


def _forcelets(ranges):
    return dyn.obstacle_forcelets(ranges, B.sensor_angles, P, B.radius, B.sensor_width, B.range_max)


def test_forcelet_strength_and_range_paper_notes_4():
    ranges = [0.6] * 9
    ranges[4] = 0.2  # front sensor, theta = 0
    (theta, lam, sig), = _forcelets(ranges)
    assert theta == 0.0
    assert lam == pytest.approx(20 * math.exp(-0.2 / 0.2))
    assert sig == pytest.approx(math.atan(math.tan(math.radians(15)) + 0.15 / (0.15 + 0.2)))
    assert _forcelets([0.6] * 9) == []  # nothing seen, nothing erected


def test_obstacle_ahead_makes_a_pitchfork():
    phi = 0.4
    lets = _forcelets([0.6, 0.6, 0.6, 0.6, 0.25, 0.6, 0.6, 0.6, 0.6])
    att, rep = dyn.fixed_points(lambda ph: dyn.f_obstacles(ph, phi, lets)
                                + dyn.f_target(ph, phi, 0.5))
    # the heading (which points at the target and the obstacle) is now a repeller ...
    assert any(abs(dyn.wrap(r - phi)) < 1e-3 for r in rep)
    # ... with an attractor on either side of it
    near = [dyn.wrap(a - phi) for a in att if abs(dyn.wrap(a - phi)) < 1.5]
    assert len(near) == 2 and min(near) < 0 < max(near)
    assert near == pytest.approx([-near[1], near[1]] if near[0] < 0 else [near[0], -near[0]],
                                 abs=1e-3)


def test_without_obstacle_target_is_one_attractor():
    att, _ = dyn.fixed_points(lambda ph: dyn.f_target(ph, 0.4, 0.5))
    assert att == pytest.approx([0.4], abs=1e-3)


def test_potential_positive_inside_negative_outside():
    lets = _forcelets([0.6, 0.6, 0.6, 0.6, 0.25, 0.6, 0.6, 0.6, 0.6])
    (_, lam, sig), = lets
    phi = 0.0
    assert dyn.u_obstacles(phi, phi, lets) > 0  # heading straight at the obstacle
    assert dyn.u_obstacles(phi + 0.5 * sig, phi, lets) > 0
    assert dyn.u_obstacles(phi + 2 * sig, phi, lets) < 0  # outside the repulsion range
    # the boundary is at one sigma: exp(-1/2) - 1/sqrt(e) = 0
    assert dyn.u_obstacles(phi + sig, phi, lets) == pytest.approx(0.0, abs=1e-12)


def test_f_obstacles_vectorised_matches_scalar():
    lets = _forcelets([0.6, 0.3, 0.6, 0.5, 0.25, 0.6, 0.1, 0.6, 0.6])
    grid = np.linspace(-3, 3, 13)
    vec = dyn.f_obstacles(grid, 0.2, lets)
    assert vec == pytest.approx([dyn.f_obstacles(float(g), 0.2, lets) for g in grid])


def test_line_paper_rule_as_written():
    v, k = 0.3, 6.0
    # psi in A (leader ahead-left in the world frame), phi in A: AC_1 -> speed up
    assert dyn.v_line_paper(0.3, 0.1, v, k) == pytest.approx(v * (1 + k * abs(math.sin(0.3))))
    # psi in A, phi in B: DE_1 -> slow down
    assert dyn.v_line_paper(0.3, 2.0, v, k) == pytest.approx(v * (1 - abs(math.sin(0.3))))
    # psi in B, phi in A: AC_2
    assert dyn.v_line_paper(2.0, 0.3, v, k) == pytest.approx(v * (1 + k * abs(math.cos(2.0))))


def test_line_invariant_rule():
    v, k = 0.3, 6.0
    assert dyn.v_line_invariant(PI / 2, 0.0, v, k) == pytest.approx(v)  # beside
    assert dyn.v_line_invariant(0.5, 0.0, v, k) > v  # leader ahead: speed up
    assert dyn.v_line_invariant(PI - 0.5, 0.0, v, k) < v  # leader behind: slow down
    for rot in (0.7, 2.0, -2.5):
        assert dyn.v_line_invariant(0.5 + rot, rot, v, k) == pytest.approx(
            dyn.v_line_invariant(0.5, 0.0, v, k))


def test_line_paper_rule_depends_on_the_frame():
    """docs/paper.md, erratum 7: the same relative situation in a rotated world gives another speed."""
    speeds = {round(dyn.v_line_paper(0.5 + r, r, 0.3, 6.0), 6)
              for r in np.linspace(0, 2 * PI, 16, endpoint=False)}
    assert len(speeds) > 1


@pytest.mark.parametrize("name,dts", [("paper-sim", [0.02]), ("khepera", [0.04, 0.06, 0.08]),
                                      ("gusmao", [0.051, 0.055])])
def test_parameter_hierarchy_26(name, dts):
    for dt in dts:
        assert hierarchy_holds(for_platform(name, dt), body(name).range_min)


def test_khepera_rates_follow_cycle_time():
    a, b = for_platform("khepera", 0.04), for_platform("khepera", 0.08)
    assert a.lambda_col == pytest.approx(2 * b.lambda_col)
    assert a.t2c_obs == pytest.approx(115 * 0.04)


def test_around_leader_goes_behind_a_leader_in_the_way():
    """Leader 1 m ahead (psi 0, heading 0), slot 1 m beyond it: the way runs through the
    leader, so it goes to 4 radii (0.6 m) plus `back` behind the leader instead."""
    wx, wy = dyn.around_leader(2.0, 0.0, 1.0, 0.0, 0.0, 0.15, back=0.5)
    assert (wx, wy) == pytest.approx((1.0 - 0.6 - 0.5, 0.0))
    # a slot across the leader's side, leader heading +y: behind it means -y
    wx, wy = dyn.around_leader(2.0, 0.1, 1.0, 0.0, math.pi / 2, 0.15)
    assert (wx, wy) == pytest.approx((1.0, -0.6), abs=1e-12)


def test_around_leader_leaves_a_clear_way_and_a_near_slot_alone():
    # the leader 0.5 m off the straight way (more than 3 radii): unchanged
    assert dyn.around_leader(2.0, 0.0, math.hypot(1.0, 0.5), math.atan2(0.5, 1.0), 0.0,
                             0.15) == (2.0, 0.0)
    # the slot nearer than 3 radii: unchanged, whatever stands near
    assert dyn.around_leader(0.4, 0.0, 0.2, 0.0, 0.0, 0.15) == (0.4, 0.0)
    # the leader beyond the slot: unchanged
    assert dyn.around_leader(1.0, 0.0, 2.0, 0.0, 0.0, 0.15) == (1.0, 0.0)
