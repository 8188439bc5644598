"""The camera of vision mode (world/sensors.py `camera`, agents/cycle.py): it sees tagged
robots within range and not hidden behind nearer ones, the follower picks its leader's tag,
carries a hidden leader on its track for vision_hold, then drives to where it last saw it;
a follower that sees no leader is reported lost by the report and by `swarm status`."""

from __future__ import annotations

import json
import math
import subprocess
import tomllib

import numpy as np
import pytest

from agents.cycle import RobotCycle
from swarm import messages as m
from swarm import scenario as sc
from tests.helpers import find_free_port, swarm, up, wait_for  # noqa: F401  (below)
from world.sensors import camera

R = 0.15  # paper-sim's radius


def seen_by(poses, **kw):
    seen, d, b = camera(poses, R, kw.pop("view_range", 8.0), **kw)
    return seen, d, b


def test_range_and_the_viewer_itself():
    seen, d, b = seen_by([[0, 0, 0], [1.0, 0, 0], [0, 9.0, 0]])
    assert seen[0].tolist() == [False, True, False]  # not itself, not 9 m away
    assert d[0, 1] == pytest.approx(1.0) and b[0, 1] == pytest.approx(0.0)
    assert b[1, 0] == pytest.approx(math.pi)  # behind robot 1 facing +x
    assert b[0, 2] == pytest.approx(math.pi / 2)


def test_a_nearer_robot_hides_one_it_covers_wholly_not_one_half_in_view():
    seen, _, _ = seen_by([[0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    assert not seen[0, 2] and seen[0, 1] and seen[1, 2]
    seen, _, _ = seen_by([[0, 0, 0], [1.0, 0, 0], [2.0, 0.2, 0]])  # a sliver shows
    assert seen[0, 2]
    # a robot taken out of the arena neither shows nor hides
    seen, _, _ = seen_by([[0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]], present=[True, False, True])
    assert seen[0, 2] and not seen[0, 1]


def test_obstacles_hide_only_when_the_scenario_says_so():
    poses = [[0, 0, 0], [2.0, 0, 0]]
    wall = np.array([[1.0, -1.0, 1.0, 1.0]])
    assert seen_by(poses)[0][0, 1]
    assert not seen_by(poses, segments=wall)[0][0, 1]
    post = np.array([[1.0, 0.05, 0.2]])
    assert not seen_by(poses, circles=post)[0][0, 1]


def test_the_noise_stream_does_not_depend_on_who_hides_whom():
    # the same draws for the pair (0, 2) whether robot 1 hides robot 2 from robot 0 or not
    a = seen_by([[0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]], rng=np.random.default_rng(7))
    b = seen_by([[0, 0, 0], [1.0, 5, 0], [2.0, 0, 0]], rng=np.random.default_rng(7))
    assert not a[0][0, 2] and b[0][0, 2]
    assert a[1][0, 2] == b[1][0, 2] and a[2][0, 2] == b[2][0, 2]
    assert a[1][0, 2] != 2.0  # noisy, within Sect. 5.3's band
    assert abs(a[1][0, 2] / 2.0 - 1) <= 0.10 and abs(a[2][0, 2]) <= 0.05 * math.pi + 1e-12


# --- the follower's side ---------------------------------------------------------------------

COLUMN = """
duration = 30.0
dt = 0.02
sensing = "vision"
robot = "paper-sim"
assign = "fixed"
[vision]
noise = false
[[team]]
formation = [[0, 0.0, 0.2], [1, 0.0, 1.5]]
robots = [1, 2]
target = [30.0, 0.0]
start = { layout = "column", at = [0.0, 0.0], heading = 0.0, spacing = 1.5 }
"""


def follower_cycle(tmp_path) -> tuple[RobotCycle, m.FormationMsg]:
    (tmp_path / "c.toml").write_text(COLUMN)
    s = sc.load(tmp_path / "c.toml")
    form = m.FormationMsg(1, [{"lead": 1, "rows": {1: (0, 0.0, 0.2), 2: (1, 0.0, 1.5)},
                               "target": (30.0, 0.0)}])
    return RobotCycle(2, s), form


def step(rc, form, k: int, blobs):
    """One cycle of robot 2 (it stands: no odometry) with these blobs: (mode, command)."""
    s = m.Sensors(k, k * 0.02, 0.02, (0.6,) * 9, (0.0, 0.0), blobs)
    team, row = rc.begin(s, form)
    _, _, cmd = rc.finish(s, team, row, None)
    return rc.state_key[0], cmd


def test_a_hidden_leader_is_carried_on_its_track_then_sought(tmp_path):
    rc, form = follower_cycle(tmp_path)
    # robot 2 stands at (-1.5, 0) facing +x; robot 1 drives away from (0, 0) along +x at 0.4
    # m/s; the follower's frame is the world's (its dead reckoning started at its pose)
    k = 0
    for k in range(150):  # 3 s in view
        assert step(rc, form, k, ((1, 1.5 + 0.008 * k, 0.0),))[0] == "column"
    tr = rc.tracks[1]
    assert tr.speed() == pytest.approx(0.4, abs=0.01)
    hold = rc.ctl.params.vision_hold
    for k in range(150, 150 + int(hold / 0.02) - 5):  # hidden, within the hold
        mode, cmd = step(rc, form, k, ((3, 0.8, 0.0),))  # only robot 3 in view
        assert mode == "column" and cmd.speed > 0.2  # still follows the leader it cannot see
        assert tr.predict(k * 0.02)[0] == pytest.approx(0.008 * k, abs=0.02)
    assert rc.tracks[1] is tr and tr.t == pytest.approx(149 * 0.02)  # no sighting meanwhile
    hidden_from = k + 1
    for k in range(hidden_from, 151 + int(hold / 0.02)):
        step(rc, form, k, ())
    beyond = k + 1
    for k in range(beyond, beyond + 99):  # beyond the hold: lost, to where it last saw it
        mode, cmd = step(rc, form, k, ())
        assert mode == "lost" and cmd.speed > 0  # more than l_d away: it drives there
    mode, _ = step(rc, form, k + 1, ((1, 2.0, 0.0),))  # seen again
    assert mode == "column" and rc.tracks[1] is tr
    assert tr.speed() == pytest.approx(0.4, abs=0.01)  # the speed as it was
    assert tr.x == pytest.approx(-1.5 + 2.0)


def test_a_follower_where_it_last_saw_its_leader_goes_on_to_the_target(tmp_path):
    """Lost beyond the hold and already where it last saw its leader (within l_d of that
    place), a follower heads for its team's target, where its leader went, instead of
    standing there for good once the team is out of its camera's range."""
    rc, form = follower_cycle(tmp_path)
    for k in range(50):  # the leader 1.4 m to its left, then out of sight
        step(rc, form, k, ((1, 1.4, math.pi / 2),))
    assert rc.searching is None
    hold = int(rc.ctl.params.vision_hold / 0.02)
    for k in range(50, 52 + hold):
        mode, cmd = step(rc, form, k, ())
    # the target is 31.5 m ahead; the place it last saw its leader, 1.4 m: within l_d
    assert mode == "lost" and cmd.speed > 0
    assert rc.searching == (1, rc.tracks[1].t)
    mode, _ = step(rc, form, 53 + hold, ((1, 1.4, math.pi / 2),))  # seen again: following
    assert mode == "column"


def test_a_leader_never_seen_is_no_other_robot_and_is_sought_among_them(tmp_path):
    """The world no longer picks the leader: blobs of other robots are not the leader, and a
    follower that has never seen its own drives toward the robots it sees (its team is
    there), so that its view changes; with nothing in view it stands."""
    rc, form = follower_cycle(tmp_path)
    for k in range(50):
        mode, cmd = step(rc, form, k, ((3, 2.5, 0.0), (4, 2.5, 0.5)))
        assert mode == "lost" and cmd.speed > 0
    assert set(rc.tracks) == {3, 4}
    rc, form = follower_cycle(tmp_path)
    for k in range(50):
        mode, cmd = step(rc, form, k, ())
    assert mode == "lost" and cmd.speed == 0.0


def test_a_follower_takes_its_leaders_speed_no_higher_than_the_lead_has_by_its_place():
    """S gives every follower the target and its own place behind the lead: a camera's
    track still says cruise speed as the lead slows onto its target, and the follower takes
    the speed the lead has where its place puts it (the lead's rule), lower still ahead of
    its place."""
    rc = RobotCycle(2, sc.from_dict(tomllib.loads(COLUMN)))
    team = {"lead": 1, "rows": {1: (0, 0.0, 0.2), 2: (1, 0.0, 1.5)}, "target": (30.0, 0.0)}
    q = rc.ctl.params
    rc.dr.x, rc.dr.y = 30.0 - 1.5 - 0.3, 0.0  # in its place, the lead 0.3 m short
    assert rc._lead_speed(team, 0.0) == pytest.approx(0.3 / q.t_delta)
    rc.dr.x = 30.0 - 1.5 - 5.0  # the lead 5 m short: at cruise speed
    assert rc._lead_speed(team, 0.0) == pytest.approx(q.v_cruise)
    rc.dr.x = 30.0 - 1.5 + 0.2  # ahead of its place, as if the lead stood on the target
    assert rc._lead_speed(team, 0.0) == 0.0
    # the place turns with the team: heading +y, the follower 1.5 m below the lead
    rc.dr.x, rc.dr.y = 30.0, -1.5 - 0.3
    team["target"] = (30.0, 0.0)
    assert rc._lead_speed(team, math.pi / 2) == pytest.approx(0.3 / q.t_delta)


# --- whole runs ------------------------------------------------------------------------------

HIDE = COLUMN.replace('target = [30.0, 0.0]', 'target = [0.3, 0.0]') + """
[[team]]
formation = [[0, 0.0, 0.2]]
robots = [3]
target = [-0.75, 8.0]
start = { layout = "column", at = [-0.75, -3.0], heading = 1.5707963, spacing = 1.0 }
[[event]]
t = 7.64
stop = 3
[[event]]
t = 9.74
resume = 3
"""


def run(tmp_path, text: str, *extra: str) -> tuple[dict, object]:
    from swarm.recording import load
    from tools.report import analyse

    (tmp_path / "s.toml").write_text(text)
    rec = tmp_path / "s.mcap"
    subprocess.run(swarm("up", "--engine", "inproc", "--scenario", str(tmp_path / "s.toml"),
                         "--record", str(rec), "--quiet", *extra),
                   check=True, capture_output=True, timeout=120)
    return analyse(rec), load(rec)


@pytest.mark.timeout(180)
def test_a_follower_finds_its_leader_again_after_a_robot_stood_between_them(tmp_path):
    """Robot 3 crosses between the standing lead robot and its follower and halts there
    for 2.1 s: robot 2's camera does not see robot 1 for over 2 s (by the truth, through the
    same camera), and robot 2 never loses it: formed throughout, never lost."""
    rep, rec = run(tmp_path, HIDE)
    hidden = []
    for tr in rec.truth:
        poses = np.array([tr.robots[i][:3] for i in (1, 2, 3)])
        if not camera(poses, R, 8.0)[0][1, 0]:
            hidden.append(tr.t)
    assert hidden and hidden[-1] - hidden[0] >= 2.0
    assert len(hidden) * 0.02 >= 2.0  # in one spell, tick after tick
    assert rep["lost"] == []
    team1 = rep["teams"][0]["segments"][-1]
    assert team1["held_from"] is not None and team1["held_from"] < hidden[0]


OUT_OF_RANGE = COLUMN.replace("noise = false", "noise = false\nrange = 1.0").replace(
    "spacing = 1.5 }", "spacing = 3.0 }")


@pytest.mark.timeout(180)
def test_a_follower_out_of_range_is_reported_lost(tmp_path):
    rep, _ = run(tmp_path, OUT_OF_RANGE, "--duration", "5")
    assert rep["lost"] == [{"robot": 2, "from": 0.0, "to": None}]


@pytest.mark.e2e
@pytest.mark.timeout(180)
def test_swarm_status_says_lost(tmp_path, spawn):
    (tmp_path / "s.toml").write_text(OUT_OF_RANGE.replace("duration = 30.0", "duration = 60.0"))
    port = find_free_port()
    up(spawn, port, "--scenario", str(tmp_path / "s.toml"), "--clock", "realtime")
    connect = ["--connect", f"tcp/127.0.0.1:{port}"]

    def status():
        r = subprocess.run(swarm("status", "--json", *connect), capture_output=True, text=True,
                           timeout=30)
        return json.loads(r.stdout) if r.returncode == 0 else None

    got = wait_for(lambda: (s := status()) and s["robots"]["2"]["mode"] and s, 60,
                   "a status with robot 2's mode")
    assert got["robots"]["2"]["mode"] == "lost" and got["robots"]["1"]["mode"] == "lead"
    text = subprocess.run(swarm("status", *connect), capture_output=True, text=True, timeout=30)
    assert text.returncode == 0 and "lost" in text.stdout.splitlines()[-1]


@pytest.mark.timeout(180)
def test_a_team_that_sees_its_leaders_stops_on_its_target_formed(tmp_path):
    """A wedge of three from a random start, with the camera's errors (a gauntlet draw):
    formed before its lead stops on the target, and still formed to the end. Taking the
    track's speed alone, the followers drove on past their slots as the lead stopped (the
    track lags a stop by seconds) and the run ended unformed."""
    from tools import gauntlet_draws

    text = sc.to_toml(gauntlet_draws.draw("vision", 24))
    rep, rec = run(tmp_path, text)
    seg = rep["teams"][0]["segments"][-1]
    stop = max(tr.t for tr in rec.truth if tr.robots[1][3] > 0.02)  # the lead's last motion
    assert stop < rec.truth[-1].t - 5.0
    assert seg["held"] and seg["held_from"] < stop
