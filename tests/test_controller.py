"""One controller step: properties, and a closed loop with no transport."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.controller import Controller, Inputs
from agents.dynamics import wrap
from swarm.bodies import body
from swarm.formation import formation_error, resolve
from swarm.params import for_platform

B = body("paper-sim")
P = for_platform("paper-sim", 0.02)

angle = st.floats(-10, 10, allow_nan=False)
dist = st.floats(0.0, 50.0, allow_nan=False)
ranges = st.lists(st.floats(0.0, 0.6, allow_nan=False), min_size=9, max_size=9)
rows = st.one_of(
    st.tuples(st.just(0), st.just(0.0), st.floats(0.01, 3)),
    st.tuples(st.just(1), st.sampled_from([0.0, math.pi / 2, -math.pi / 2, 0.7, -1.2]),
              st.floats(0.1, 4)))


def make_inputs(phi, ir, row, l, psi, vref, tdist, tdir, rot=0.0):
    return Inputs(phi + rot, tuple(ir), 0.02, row, leader=(l, psi + rot), v_ref=vref,
                  target=(tdist, tdir + rot))


@settings(max_examples=300, deadline=None)
@given(angle, ranges, rows, dist, angle, st.floats(-1, 1), dist, angle, st.floats(-2, 2))
def test_outputs_finite_and_bounded(phi, ir, row, l, psi, vref, tdist, tdir, v0):
    c = Controller(P, B, np.random.default_rng(0), v=v0)
    o = c.step(make_inputs(phi, ir, row, l, psi, vref, tdist, tdir))
    assert math.isfinite(o.speed) and math.isfinite(o.omega)
    assert abs(o.v_left) <= B.max_speed + 1e-9 and abs(o.v_right) <= B.max_speed + 1e-9
    # heading rate bounded by the sum of the strongest terms and the noise (6 sigma)
    bound = 9 * P.beta1 * math.pi + 2 * P.lambda_obl + 6 * math.sqrt(P.q_wander / 0.02)
    assert abs(o.omega) <= bound


@settings(max_examples=200, deadline=None)
@given(angle, ranges, rows, st.floats(0.05, 20), angle, st.floats(0, 1), st.floats(0.05, 20),
       angle, st.floats(-math.pi, math.pi))
def test_rotating_the_frame_rotates_the_heading(phi, ir, row, l, psi, vref, tdist, tdir, rot):
    """Rotate every pose, bearing and target by the same angle: same commands, attractors
    rotated by that angle (frame-invariant rules; Sect. 4.1: robots need no common frame)."""
    a = Controller(P, B, np.random.default_rng(3)).step(
        make_inputs(phi, ir, row, l, psi, vref, tdist, tdir))
    b = Controller(P, B, np.random.default_rng(3)).step(
        make_inputs(phi, ir, row, l, psi, vref, tdist, tdir, rot))
    assert b.omega == pytest.approx(a.omega, rel=1e-6, abs=1e-6)
    assert b.speed == pytest.approx(a.speed, rel=1e-6, abs=1e-9)
    assert len(a.attractors) == len(b.attractors)
    rotated = sorted(wrap(x + rot) for x in a.attractors)
    for x, y in zip(rotated, sorted(b.attractors), strict=True):
        assert abs(wrap(x - y)) < 2e-2


def test_stopped_without_row_and_lost_leader_slows_down():
    c = Controller(P, B, np.random.default_rng(0), v=0.5)
    o = c.step(Inputs(0.0, (0.6,) * 9, 0.02, None))
    assert o.speed == 0.0 and o.omega == 0.0
    c = Controller(P, B, np.random.default_rng(0), v=0.5)
    for _ in range(300):
        o = c.step(Inputs(0.0, (0.6,) * 9, 0.02, (1, 0.0, 1.5), leader=None))
    assert o.mode == "lost" and abs(o.speed) < 0.01


def test_obstacle_ahead_switches_to_time_to_contact_speed():
    ir = [0.6] * 9
    ir[4] = 0.3
    c = Controller(P, B, np.random.default_rng(0), v=0.4)
    o = c.step(Inputs(0.0, tuple(ir), 0.02, (0, 0.0, 0.2), target=(10.0, 0.0)))
    assert o.obstacle and o.v_des == pytest.approx(0.3 / P.t2c_obs)
    assert len(o.attractors) >= 2


def test_wheel_speeds_appendix_a():
    c = Controller(P, B, np.random.default_rng(0))
    o = c.step(Inputs(0.0, (0.6,) * 9, 0.02, (0, 0.0, 0.2), target=(10.0, 1.0)))
    assert o.v_right - o.v_left == pytest.approx(B.wheel_base * o.omega)
    assert (o.v_right + o.v_left) / 2 == pytest.approx(o.speed)


def simulate(name, start, seconds, dt=0.02, target=(30.0, 0.0)):
    """Dynamics plus unicycle kinematics in one process, leaders' poses of the last tick."""
    f = resolve(name)
    ctl = {i: Controller(P, B, np.random.default_rng(i), with_fixed_points=False) for i in f.rows}
    pose = {i: np.array(p, float) for i, p in zip(f.rows, start, strict=True)}
    speed = dict.fromkeys(f.rows, 0.0)
    errors = []
    for _ in range(int(seconds / dt)):
        prev = {i: p.copy() for i, p in pose.items()}
        for i, c in ctl.items():
            r, (x, y, phi) = f.rows[i], prev[i]
            if r.leader == 0:
                u = Inputs(phi, (0.6,) * 9, dt, (0, 0.0, r.l),
                           target=(math.hypot(target[0] - x, target[1] - y),
                                   math.atan2(target[1] - y, target[0] - x)))
            else:
                lx, ly, _ = prev[r.leader]
                u = Inputs(phi, (0.6,) * 9, dt, (r.leader, r.dpsi, r.l),
                           leader=(math.hypot(lx - x, ly - y), math.atan2(ly - y, lx - x)),
                           v_ref=speed[r.leader])
            o = c.step(u)
            speed[i] = o.speed
            pose[i] = np.array([x + o.speed * math.cos(phi) * dt, y + o.speed * math.sin(phi) * dt,
                                phi + o.omega * dt])
        errors.append(formation_error(f, {i: tuple(p) for i, p in pose.items()}))
    return np.array(errors)


def test_closed_loop_triangle_from_column_within_30s():
    e = simulate("triangle", [(0, 0, 0), (-1.25, 0, 0), (-2.5, 0, 0)], 30.0)
    assert e[0] > 0.5  # it really starts out of formation
    assert e[-1] < 0.15
    print(f"triangle from a column: error {e[0]:.2f} m -> {e[-1]:.3f} m; under 0.15 m from "
          f"t = {np.argmax(e < 0.15) * 0.02:.1f} s")


# 0.1 m ahead of its slot, 1.5 m behind a leader that stands still (heading as the follower)
NEAR_SLOT = dict(leader=(1.4, 0.0), v_ref=0.0, leader_phi=0.0)


def test_backing_up_is_limited_on_paper_sim():
    """Near its slot a follower backs into it, but no faster than the limit of a robot that
    cannot see behind it; with neither limit, eq. (4) backs a follower 1 m too close to its
    leader at full speed."""
    c = Controller(P, B, np.random.default_rng(0), v=0.0, with_fixed_points=False)
    for _ in range(200):
        o = c.step(Inputs(0.0, (0.6,) * 9, 0.02, (1, 0.0, 1.5), **NEAR_SLOT))
    assert o.v_des == pytest.approx(-P.v_reverse_max)
    assert o.speed == pytest.approx(-P.v_reverse_max, abs=1e-6)
    from dataclasses import replace
    c = Controller(replace(P, v_reverse_max=math.inf, reverse_near=math.inf), B,
                   np.random.default_rng(0), with_fixed_points=False)
    for _ in range(200):
        o = c.step(Inputs(0.0, (0.6,) * 9, 0.02, (1, 0.0, 1.5), leader=(0.5, 0.0), v_ref=0.4))
    assert o.v_des == pytest.approx(-0.4 - 1.0 / P.t_delta)  # the paper's rule
    assert o.speed < -0.9  # up to the 1 m/s limit


def test_backing_up_slows_to_a_stop_when_something_is_behind():
    """The same follower, near its slot, with something 5 cm behind it on the sensors
    mounted beyond 90 degrees (+-120 deg on paper-sim): it backs no faster than that
    nearness allows, and not at all when the reading is 0."""
    rear = [i for i, a in enumerate(B.sensor_angles) if math.cos(a) < 0]
    assert rear  # paper-sim looks a little backwards

    def backing(reading):
        ir = [B.range_max] * len(B.sensor_angles)
        for i in rear:
            ir[i] = reading
        c = Controller(P, B, np.random.default_rng(0), with_fixed_points=False)
        for _ in range(200):
            o = c.step(Inputs(0.0, tuple(ir), 0.02, (1, 0.0, 1.5), **NEAR_SLOT))
        return o.speed

    assert backing(B.range_max) == pytest.approx(-P.v_reverse_max, abs=1e-6)
    assert backing(0.05) == pytest.approx(-P.v_reverse_max * 0.05 / B.range_max, abs=1e-4)
    assert backing(0.0) == pytest.approx(0.0, abs=1e-9)


def test_far_ahead_of_its_slot_a_follower_waits_rather_than_backing_blind():
    """3 m ahead of its slot behind a leader at cruise speed (the leader coming on behind
    it): tracking wants it to back up, but it only stands and lets the slot come; 12 cm
    ahead of its slot behind a slow leader it does back into it."""
    def speed_ahead(by, v_ref):
        c = Controller(P, B, np.random.default_rng(0), with_fixed_points=False)
        for _ in range(100):
            # the leader straight behind, heading +x like the follower; the slot 1.5 m behind it
            o = c.step(Inputs(0.0, (0.6,) * 9, 0.02, (1, 0.0, 1.5),
                              leader=(by - 1.5, math.pi) if by > 1.5 else (1.5 - by, 0.0),
                              v_ref=v_ref, leader_phi=0.0))
        return o.v_des

    assert speed_ahead(3.0, 0.4) == pytest.approx(0.0, abs=1e-9)
    assert speed_ahead(0.12, 0.06) < 0.0


def backing_speeds(u: Inputs, steps: int = 200) -> list[float]:
    """The speeds of a controller held on the same inputs (open loop)."""
    c = Controller(P, B, np.random.default_rng(0), with_fixed_points=False)
    return [c.step(u).speed for _ in range(steps)]


def test_a_follower_backs_into_its_slot_slowly_with_its_leader_behind_it():
    """Facing away from a standing leader 0.45 m behind it (15 cm between the bodies, where
    none of its sensors looks), its slot 0.1 m behind it, toward the leader: it backs into
    the slot at most as fast as a rear sensor reading that gap would let it."""
    u = Inputs(math.pi, (B.range_max,) * 9, 0.02, (1, 0.0, 0.35), leader=(0.45, 0.0),
               v_ref=0.0, leader_phi=0.0)
    speeds = backing_speeds(u)
    assert min(speeds) < 0.0  # it still backs into its slot
    assert min(speeds) >= -P.v_reverse_max * (0.45 - 2 * B.radius) / B.range_max - 1e-9


def test_in_vision_a_follower_does_not_back_into_a_robot_its_camera_sees_behind_it():
    """0.1 m ahead of its slot behind a standing leader it backs into the slot; a robot its
    camera sees right behind it (5 cm between the bodies) slows that to what a rear sensor
    would allow, one straight ahead does not."""
    def slowest(seen):
        return min(backing_speeds(Inputs(0.0, (B.range_max,) * 9, 0.02, (1, 0.0, 1.5),
                                         seen=seen, **NEAR_SLOT)))

    assert slowest(((0.9, 0.0),)) == pytest.approx(-P.v_reverse_max, abs=1e-6)
    assert slowest(((0.35, math.pi),)) == pytest.approx(
        -P.v_reverse_max * 0.05 / B.range_max, abs=1e-6)


def test_far_from_its_slot_a_follower_never_backs_up():
    """A leader standing 0.5 m ahead of it, the slot 1 m behind it (beyond reverse_near l_d):
    it turns round to the slot rather than backing toward it blind; 0.1 m from the slot it
    does back."""
    def slowest(ahead):
        return min(backing_speeds(Inputs(0.0, (B.range_max,) * 9, 0.02, (1, 0.0, 1.5),
                                         leader=(1.5 - ahead, 0.0), v_ref=0.0,
                                         leader_phi=0.0)))

    assert P.reverse_near * 1.5 < 1.0
    assert slowest(1.0) >= 0.0
    assert slowest(0.1) < 0.0


def stand_by(params, start, row=(1, math.pi / 4, 1.5), seconds=40.0, dt=0.02):
    """A follower beside a lead robot that stands still at the origin, heading 0: closed loop
    of the controller and unicycle kinematics, its leader's pose as the radio gives it. The
    follower's position and speed at every step."""
    c = Controller(params, B, np.random.default_rng(7), with_fixed_points=False)
    x, y, phi = start
    track = []
    for _ in range(int(seconds / dt)):
        o = c.step(Inputs(phi, (0.6,) * 9, dt, row, leader=(math.hypot(x, y), math.atan2(-y, -x)),
                          v_ref=0.0, leader_phi=0.0))
        x, y = x + o.speed * math.cos(phi) * dt, y + o.speed * math.sin(phi) * dt
        phi += o.omega * dt
        track.append((x, y, phi, o.speed, o.v_des))
    return np.array(track)


def slot_error(track, row=(1, math.pi / 4, 1.5)):
    _, dpsi, l = row
    return np.hypot(track[:, 0] + l * math.cos(dpsi), track[:, 1] - l * math.sin(dpsi))


def test_follower_off_its_bearing_reaches_its_slot_beside_a_standing_lead():
    """At the right distance but off its bearing (straight behind, where the row wants 45 deg
    to the side): the slot dynamics take it to its slot, aligned with the leader, and hold it
    there without jitter."""
    track = stand_by(P, (-1.5, 0.0, 0.0))
    e = slot_error(track)
    assert e[0] > 1.0  # 1.15 m off its slot to start with
    assert e[-1] < 0.1 * 1.5
    assert abs(wrap(track[-1, 2])) < 0.05  # aligned with the leader's heading
    last = track[-250:]  # the last 5 s: still, no jitter
    assert np.ptp(last[:, 0]) < 0.005 and np.ptp(last[:, 1]) < 0.005
    assert np.ptp(last[:, 2]) < 0.01
    print(f"standing lead: slot error {e[0]:.2f} m -> {e[-1]:.3f} m; under 10 % from "
          f"t = {np.argmax(e < 0.15) * 0.02:.1f} s")


def test_follower_ahead_of_its_slot_backs_or_turns_into_it():
    track = stand_by(P, (-0.3, 1.6, math.pi / 2))  # ahead and beside, facing away
    assert slot_error(track)[-1] < 0.1 * 1.5


def test_paper_option_keeps_eq_4_as_written():
    """Under params.standing = "paper" the same follower never moves: eq. (4) gives v = 0."""
    from dataclasses import replace
    track = stand_by(replace(P, standing="paper"), (-1.5, 0.0, 0.0), seconds=10.0)
    assert np.all(track[:, 4] == 0.0)
    assert np.hypot(track[-1, 0] + 1.5, track[-1, 1]) < 1e-9


def test_lead_robot_stops_within_its_arrival_radius():
    """The lead robot drives onto its target (not the row's distance short of it) and stops
    there for good, without turning on the spot."""
    c = Controller(P, B, np.random.default_rng(1), with_fixed_points=False)
    x, y, phi, dt = 0.0, 0.0, 0.0, 0.02
    tx, ty = 4.0, 1.0
    track = []
    for _ in range(int(30.0 / dt)):
        o = c.step(Inputs(phi, (0.6,) * 9, dt, (0, 0.0, 1.5),
                          target=(math.hypot(tx - x, ty - y), math.atan2(ty - y, tx - x))))
        x, y = x + o.speed * math.cos(phi) * dt, y + o.speed * math.sin(phi) * dt
        phi += o.omega * dt
        track.append((math.hypot(tx - x, ty - y), o.speed, phi, o.mode))
    d = np.array([t[0] for t in track])
    assert d[-1] <= P.arrival_radius
    assert track[-1][3] == "arrived" and abs(track[-1][1]) < 1e-6
    assert np.ptp([t[2] for t in track[-500:]]) == 0.0  # no noise turns it round
    print(f"lead robot: {d[-1] * 100:.1f} cm from its target, inside from "
          f"t = {np.argmax(d <= P.arrival_radius) * dt:.1f} s")


def test_paper_option_rejected_value():
    from dataclasses import replace
    with pytest.raises(ValueError, match="params.standing"):
        replace(P, standing="sometimes")


def test_a_lead_robot_off_its_course_slows_and_lets_the_other_pass():
    """The lead robot's desired speed is the cruise speed on course and falls with the cosine
    of how far off its target's direction it heads (params.lead_yield) while its sensors see
    something (here a robot 0.45 m off on its right-hand sensor at -120 deg): held 80 deg off,
    it nearly stops. In the open it turns to its target at cruise speed, and with
    lead_yield = 0 it cruises on regardless."""
    from dataclasses import replace

    beside = tuple(0.45 if round(math.degrees(a)) == -120 else B.range_max
                   for a in B.sensor_angles)

    def v_des(params, off, ir=beside):
        c = Controller(params, B, np.random.default_rng(0), with_fixed_points=False)
        out = c.step(Inputs(0.0, ir, 0.02, (0, 0.0, 0.2), target=(20.0, off)))
        assert not out.obstacle  # the obstacle's own speed rule (22) is not what acts
        return out.v_des

    assert v_des(P, 0.0) == pytest.approx(P.v_cruise)
    assert v_des(P, math.radians(80)) == pytest.approx(P.v_cruise * math.cos(math.radians(80)))
    assert v_des(P, math.radians(120)) == 0.0
    assert v_des(P, math.radians(80), (B.range_max,) * 9) == pytest.approx(P.v_cruise)
    assert v_des(replace(P, lead_yield=0.0), math.radians(80)) == pytest.approx(P.v_cruise)
    with pytest.raises(ValueError, match="params.lead_yield"):
        replace(P, lead_yield=2.0)


def _drive_lead_to(params, tx, ty, phi=0.0, seconds=30.0):
    """A lead robot from the origin to (tx, ty): (distance left, heading, mode) each step."""
    c = Controller(params, B, np.random.default_rng(1), with_fixed_points=False)
    x, y, dt, track = 0.0, 0.0, 0.02, []
    for _ in range(int(seconds / dt)):
        o = c.step(Inputs(phi, (0.6,) * 9, dt, (0, 0.0, 1.5),
                          target=(math.hypot(tx - x, ty - y), math.atan2(ty - y, tx - x))))
        x, y = x + o.speed * math.cos(phi) * dt, y + o.speed * math.sin(phi) * dt
        phi += o.omega * dt
        track.append((math.hypot(tx - x, ty - y), phi, o.mode, math.atan2(ty - y, tx - x)))
    return track


def test_a_lead_robot_holds_its_course_on_the_last_stretch():
    """Within lead_hold of its target the lead robot keeps the course it came in on and stops
    with the target abeam or reached: it does not turn round (and its team's shape with it)
    to home on a target a few centimetres to its side."""
    # turned away at the start: still swinging onto the target as it comes within 1 m
    track = _drive_lead_to(P, 1.6, 0.9, phi=-0.6)
    k = next(i for i, t in enumerate(track) if t[0] <= P.lead_hold)
    course = track[k][3]  # the target's direction as it came within lead_hold
    assert track[-1][2] == "arrived"
    assert abs(wrap(track[-1][1] - course)) < 0.05
    assert track[-1][0] < 0.1
    # homing to the end, as the paper's, it turns on the last centimetres instead
    homing = _drive_lead_to(dataclasses.replace(P, lead_hold=0.0), 1.6, 0.9, phi=-0.6)
    k = next(i for i, t in enumerate(homing) if t[0] <= P.lead_hold)
    print(f"heading at the stop off the course at 1 m: held {wrap(track[-1][1] - course):+.3f} "
          f"rad, homing {wrap(homing[-1][1] - homing[k][3]):+.3f} rad; "
          f"stopped {track[-1][0] * 100:.1f} cm and {homing[-1][0] * 100:.1f} cm off")
