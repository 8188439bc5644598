"""A leader's speed and heading from camera sightings (agents/sighting.py): hand-computed
cases, from a still follower and from a moving, turning one, and the vision cycle feeding
them to the controller."""

from __future__ import annotations

import math

import pytest

from agents.cycle import DeadReckoning
from agents.sighting import LeaderTrack, gains, place
from world.sensors import vision_reading

DT = 0.02


def track(**kw) -> LeaderTrack:
    return LeaderTrack(**{"tau_min": 0.2, "tau_max": 3.0, "v_noise": 0.008, "v_heading": 0.01,
                          "v_back": 0.1, **kw})


def test_place_puts_the_sighting_in_the_followers_frame():
    # facing +y, the leader 2 m away 90 deg to the left: at -x
    assert place(1.0, 1.0, math.pi / 2, 2.0, math.pi / 2) == pytest.approx((-1.0, 1.0))


def test_gains_start_from_two_sightings_then_settle():
    assert gains(1, DT, 1.0) == pytest.approx((1.0, 1.0))  # the second sighting: a line
    assert gains(2, DT, 1.0) == pytest.approx((5 / 6, 1 / 2))  # least squares through three
    assert gains(10_000, DT, 1.0) == pytest.approx((2 * DT, DT * DT))  # poles at -1/tau


def sight(tr: LeaderTrack, me, leader, t: float, frame=(0.0, 0.0, 0.0), lid: int = 1):
    """The follower at true pose `me` (its dead reckoning = the world frame turned by
    frame[2] and moved by frame[:2]) sees the leader at true pose `leader`."""
    d, b = vision_reading(me, leader)
    ox, oy, oa = frame
    c, s = math.cos(oa), math.sin(oa)
    x, y = me[0] - ox, me[1] - oy
    tr.update(lid, t, *place(c * x + s * y, -s * x + c * y, me[2] - oa, d, b))


def test_leader_driving_straight_seen_from_a_still_follower():
    tr = track()
    v, h = 0.3, math.radians(30)
    for k in range(151):
        t = k * DT
        sight(tr, (0.0, -1.0, 0.4), (2 + v * t * math.cos(h), v * t * math.sin(h), h), t)
    assert tr.speed() == pytest.approx(v, abs=1e-9)
    assert tr.heading == pytest.approx(h, abs=1e-9)


def test_leader_driving_straight_seen_from_a_moving_turning_follower():
    """The follower drives an arc, its pose its own dead reckoning, which started 1 rad
    turned and 5 m off the world's axes: the leader's velocity comes out in that frame."""
    frame = (5.0, 2.0, 1.0)
    dr = DeadReckoning(0.0, 0.0, 0.0)  # the follower's start in its own frame
    tr = track()
    v, h = 0.4, -0.5
    for k in range(201):
        t = k * DT
        c, s = math.cos(frame[2]), math.sin(frame[2])
        me = (frame[0] + c * dr.x - s * dr.y, frame[1] + s * dr.x + c * dr.y, dr.phi + frame[2])
        sight(tr, me, (v * t * math.cos(h), 3 + v * t * math.sin(h), h), t, frame)
        dr.update(0.25 * DT, 0.6 * DT)  # 0.25 m/s, turning at 0.6 rad/s
    assert tr.speed() == pytest.approx(v, abs=1e-9)
    assert tr.heading == pytest.approx(h - frame[2], abs=1e-9)


def test_a_leader_that_stops_keeps_the_heading_it_drove_with():
    tr = track()
    x = 0.0
    for k in range(1000):
        v = 0.4 if k < 150 else 0.0
        x += v * DT
        tr.update(1, k * DT, x, 0.0)
    assert tr.speed() == pytest.approx(0.0, abs=1e-3)
    assert tr.heading == pytest.approx(0.0)


def test_a_leader_backing_slowly_keeps_its_heading_and_reads_negative():
    tr = track()
    x = 0.0
    for k in range(600):
        v = 0.4 if k < 150 else -0.08  # forwards, then backing up below v_back
        x += v * DT
        tr.update(1, k * DT, x, 0.0)
    assert tr.heading == pytest.approx(0.0)
    assert tr.speed() == pytest.approx(-0.08, abs=1e-3)


def test_a_new_leader_starts_a_new_track():
    tr = track()
    for k in range(100):
        tr.update(1, k * DT, 0.4 * k * DT, 0.0)
    assert tr.heading == pytest.approx(0.0)
    for k in range(100, 110):
        tr.update(2, k * DT, 5.0, 5.0)
        assert tr.speed() is None and tr.heading is None  # not yet tau (0.2 s) long
    tr.update(2, 110 * DT, 5.0, 5.0)
    assert tr.speed() == 0.0 and tr.heading is None  # seen still: no heading yet


def test_a_noisy_camera_lengthens_the_time_constant_and_tells_no_wild_speed():
    """Sect. 5.3's errors on a still leader 1.5 m away: the filter measures them and slows
    down to about a second; no speed it tells is beyond a few cm/s, and no heading is made
    of the noise."""
    import numpy as np

    rng = np.random.default_rng(4)
    tr = track()
    told = []
    for k in range(1500):
        d, b = vision_reading((0.0, 0.0, 0.0), (1.5, 0.0, 0.0), rng)
        tr.update(1, k * DT, *place(0.0, 0.0, 0.0, d, b))
        if tr.speed() is not None:
            told.append(tr.speed())
    assert 0.7 < tr.tau < 1.5
    assert max(told) < 0.1 and tr.heading is None


def test_a_leader_backing_at_its_top_reverse_speed_is_not_turned_round():
    """A leader backing at exactly v_back: its measured speed goes a hair above v_back now
    and then (by rounding with an exact camera, by the noise with a real one), which alone
    would read as driving forwards the other way (the heading, and every slot placed by it,
    turned by pi)."""
    import numpy as np

    for noisy in (False, True):
        rng = np.random.default_rng(2)
        tr = track()
        x, flips = 5.0, 0
        for k in range(3000):
            x += (0.4 if k < 500 else -0.1) * DT
            if noisy:
                d, b = vision_reading((0.0, 0.0, 0.0), (x, 0.0, 0.0), rng)
                px, py = place(0.0, 0.0, 0.0, d, b)
            else:
                px, py = x, 0.0
            tr.update(1, k * DT, px, py)
            if k > 500 and tr.heading is not None and abs(tr.heading) > math.pi / 2:
                flips += 1
        assert flips == 0, f"noisy={noisy}"
        assert tr.heading == pytest.approx(0.0, abs=0.2)


def test_a_leader_standing_before_a_noisy_camera_reads_as_standing():
    """Sect. 5.3's errors on a leader that drives 4 m and stops 1.5 m abeam a still follower:
    once stopped, the speed told is 0 nearly always, not the filter's noise (a centimetre a second,
    which weighed the paper's terms into a follower's standing dynamics and turned it);
    while it drives, its speed."""
    import numpy as np

    rng = np.random.default_rng(5)
    tr = track()
    y, moving, standing = -4.0, [], []
    for k in range(1500):
        y += (0.4 if k < 500 else 0.0) * DT
        d, b = vision_reading((0.0, 0.0, 0.0), (1.5, y, math.pi / 2), rng)
        tr.update(1, k * DT, *place(0.0, 0.0, 0.0, d, b))
        if 300 <= k < 500:
            moving.append(tr.speed())
        elif k >= 1000:
            standing.append(tr.speed())
    assert min(moving) > 0.3
    assert tr.noise > 0.001
    # beyond three standard deviations of the speed's noise now and then, as noise goes
    assert standing.count(0.0) >= 0.98 * len(standing)


def test_slot_offsets_follow_the_chain_from_the_lead():
    from agents.sighting import slot_offsets

    # 1 leads; 2 a column 1.5 m behind it; 3 at 1.5 m beside-behind 2 (dpsi pi/2: abeam left)
    rows = {1: (0, 0.0, 0.0), 2: (1, 0.0, 1.5), 3: (2, math.pi / 2, 1.5), 4: (9, 0.0, 1.0)}
    out = slot_offsets(rows)
    assert out[1] == (0.0, 0.0)
    assert out[2] == pytest.approx((-1.5, 0.0))
    assert out[3] == pytest.approx((-1.5, 1.5))
    assert 4 not in out  # its leader is not in the team


def test_shape_heading_finds_the_turn_of_the_slots():
    from agents.sighting import shape_heading

    slots = [(0.0, 0.0), (-1.5, 0.0), (-1.5, 1.5), (-3.0, -1.0)]
    for th in (0.3, -2.9, math.pi / 2):
        c, s = math.cos(th), math.sin(th)
        seen = [(4.0 + c * x - s * y, -2.0 + s * x + c * y) for x, y in slots]
        assert shape_heading(list(zip(slots, seen, strict=True))) == pytest.approx(th)


def test_a_standing_vision_follower_places_its_leader_by_the_team_seen():
    """A follower whose standing leader's track holds a heading 0.2 rad off the way the team
    stands (the leader turned on the spot after it stopped) takes the team's heading from
    where it sees the standing robots, fitted to S; it takes its track's with fewer than
    two of them in sight."""
    import dataclasses

    from agents.cycle import RobotCycle
    from swarm import messages as m
    from swarm import scenario as sc

    s = dataclasses.replace(sc.default(4, "column-4", 60.0), sensing="vision", clock="lockstep")
    team = {"lead": 1, "target": (50.0, 0.0), "name": "column-4",
            "rows": {1: (0, 0.0, 0.0), 2: (1, 0.0, 1.5), 3: (2, 0.0, 1.5), 4: (3, 0.0, 1.5)}}
    th = 0.4  # the team faces this way; robot 4 stands in its slot, 4.5 m behind the lead
    c, si = math.cos(th), math.sin(th)
    place_of = {rid: (10.0 - 1.5 * (rid - 1) * c, 5.0 - 1.5 * (rid - 1) * si) for rid in team["rows"]}

    def follower(seen: tuple[int, ...]) -> float:
        rc = RobotCycle(4, s, states=False)
        rc.dr.x, rc.dr.y, rc.dr.phi = place_of[4][0], place_of[4][1], th
        for rid in seen:  # each drove in at th - 0.2 and then stood
            tr = rc.tracks[rid] = track()
            x0, y0 = place_of[rid]
            for k in range(400):
                back = 0.4 * max(0.0, 100 - k) * DT  # driving up until k = 100, then still
                tr.update(rid, k * DT, x0 - back * math.cos(th - 0.2),
                          y0 - back * math.sin(th - 0.2))
        got = []
        class Recording:  # the cycle's controller, keeping what it is asked
            def step(self, u, fixed_points=None):
                got.append(u)
                return _still()

            def __getattr__(self, name):
                return getattr(real, name)

        real, rc.ctl = rc.ctl, Recording()
        sensors = m.Sensors(400, 400 * DT, DT, (0.6,) * len(rc.body.sensor_angles),
                            (0.0, 0.0), (), 1, False)
        rc.finish(sensors, team, team["rows"][4], None)
        return got[0].leader_phi

    assert follower((3, 2, 1)) == pytest.approx(th, abs=1e-6)  # the team fitted: th
    assert follower((3,)) == pytest.approx(th - 0.2, abs=1e-3)  # its leader alone: the track's


def _still():
    from agents.controller import Output

    return Output(0.0, 0.0, 0.0, 0.0, "column", False, 0.0, 0.0, None, None)
