"""Slot assignment (swarm/assign.py): bottleneck-then-sum matching, a crossed start uncrossed
(the pure function, and a lockstep swarm whose first S carries the swapped ids), the stall
swap, and the start assignment being a function of the scenario."""

from __future__ import annotations

import dataclasses
import itertools
import math
import sys

import numpy as np
import pytest

from swarm import assign
from swarm import formation as fm
from swarm import scenario as sc
from swarm.recording import load, samples
from tests.helpers import ROOT, find_free_port
from tests.helpers.recordings import formed_by_hand
from tools.assign_sweep import AssignedLoop

P = math.pi


def test_bottleneck_first_then_sum():
    # least sum keeps the diagonal (0 + 9) where the bottleneck swaps (5, 5)
    cost = np.array([[0.0, 5.0], [5.0, 9.0]])
    r, c = assign.bottleneck_sum(cost)
    assert list(c[np.argsort(r)]) == [1, 0]
    # among matchings of equal largest cost, the least sum: [2, 3, 1] has max 4 sum 7 and
    # [0, 2, 1] max 4 sum 9 would do as well for the bottleneck
    cost = np.array([[4.0, 9.0, 1.0], [9.0, 4.0, 2.0], [1.0, 3.0, 4.0]])
    r, c = assign.bottleneck_sum(cost)
    assert cost[r, c].max() == 4.0
    best = min(cost[[0, 1, 2], list(p)].sum() for p in itertools.permutations(range(3))
               if cost[[0, 1, 2], list(p)].max() <= 4.0)
    assert cost[r, c].sum() == best
    # equal costs: everyone keeps their own slot
    r, c = assign.bottleneck_sum(np.ones((3, 3)))
    assert list(c) == [0, 1, 2]


def line_crossed(heading: float = 0.0):
    """S_line (2 on the left of the lead robot, 3 on its right) with 2 and 3 crossed."""
    f = fm.preset("line")
    c, s = math.cos(heading), math.sin(heading)
    left, right = (-s * 1.5, c * 1.5), (s * 1.5, -c * 1.5)
    return f, {1: (0.0, 0.0, heading), 2: (*right, heading), 3: (*left, heading)}


@pytest.mark.parametrize("heading", [0.0, 2.0])
def test_crossed_start_is_uncrossed(heading):
    f, poses = line_crossed(heading)
    a = assign.assign_followers(f, poses)
    assert a.mapping == {2: 3, 3: 2}
    g = a.formation
    assert g.lead == 1 and sorted(g.rows) == [1, 2, 3]
    assert g.rows[3] == fm.Row(1, P / 2, 1.5) and g.rows[2] == fm.Row(1, -P / 2, 1.5)
    assert a.worst == pytest.approx(0.0, abs=1e-9) and a.worst_before == pytest.approx(3.0)
    assert assign.mapping_text(a.mapping) == "2>3,3>2"
    # in place already: nothing changes
    again = assign.assign_followers(g, poses)
    assert again.mapping == {} and again.formation is g


def test_heading_toward_the_target():
    # the lead robot faces +y but its target is along +x: the shape faces the target
    f, poses = line_crossed(0.0)
    poses[1] = (0.0, 0.0, P / 2)
    assert assign.heading_of(poses[1], (10.0, 0.0)) == pytest.approx(0.0)
    assert assign.assign_followers(f, poses, (10.0, 0.0)).mapping == {2: 3, 3: 2}
    # a target within reach gives no heading: the lead robot's own
    assert assign.heading_of(poses[1], (0.5, 0.0)) == pytest.approx(P / 2)


def test_chain_leaders_are_renamed_too():
    # S_hex1: 4 follows 2 and 5 follows 3; robots 2 and 3 swapped, and 4 and 5 with them
    f = fm.preset("hex1")
    slots = fm.world_slots(f, (0.0, 0.0, 0.0))
    swap = {2: 3, 3: 2, 4: 5, 5: 4}
    poses = {i: (*slots[swap.get(i, i)], 0.0) for i in f.rows}
    a = assign.assign_followers(f, poses)
    assert a.mapping == swap
    g = a.formation
    assert g.rows[3].leader == 1 and g.rows[5].leader == 3 and g.rows[4].leader == 2
    assert fm.position_errors(g, poses) == pytest.approx({i: 0.0 for i in (2, 3, 4, 5, 6)}, abs=1e-9)


def test_missing_pose_means_no_assignment():
    f, poses = line_crossed()
    del poses[3]
    assert assign.assign_followers(f, poses) is None


def scenario_crossed(assign_mode: str = "auto") -> sc.Scenario:
    return sc.from_dict({"duration": 2.0, "seed": 4, "assign": assign_mode, "team": [{
        "formation": "line", "robots": [1, 2, 3], "target": [20.0, 0.0],
        "start": {"layout": "poses", "poses": [[0, 0, 0], [0, -1.5, 0], [0, 1.5, 0]]}}]})


def test_start_assignment_is_a_function_of_the_scenario():
    s = scenario_crossed()
    (f, a), = assign.start_formations(s)
    assert a.mapping == {2: 3, 3: 2} and f.rows[3].dpsi == pytest.approx(P / 2)
    assert assign.start_formations(s)[0][0] == f
    (f2, a2), = assign.start_formations(scenario_crossed("fixed"))
    assert a2 is None and f2 == s.teams[0].formation
    # random starts: same seed, same assignment; another seed, another start and so another
    # assignment, each the best there is for its own start
    r = sc.load("scenarios/hexagon-random-ids.toml")
    one = [assign.start_formations(dataclasses.replace(r, seed=k))[0] for k in (3, 3, 4)]
    assert one[0][0] == one[1][0]
    assert one[0][1].mapping != one[2][1].mapping  # {3: 2, 4: 3, 2: 4} and {5: 2, 6: 3, ...}
    for seed, (f, _a) in ((3, one[0]), (4, one[2])):
        worst, best, fixed = travels_by_hand(dataclasses.replace(r, seed=seed), f)
        assert worst <= best + assign.SLACK, (seed, worst, best)
        assert worst < fixed - assign.GAIN, (seed, worst, fixed)


def test_assignment_lengths_scale_with_the_body():
    """A Khepera (5.5 cm) team at its scale (15 cm rows) is matched as a 30 cm team at 1 m:
    a crossed line start swaps its two followers, though what the swap cuts (0.12 m of the
    largest travel, 0.24 m of the sum) is under the 0.3 m a 30 cm robot's swap must cut."""
    k = 0.15
    small = sc.from_dict({"duration": 2.0, "seed": 4, "robot": "khepera", "team": [{
        "formation": "line", "robots": [1, 2, 3], "target": [3.0, 0.0], "scale": k,
        "start": {"layout": "poses", "poses": [[0, 0, 0], [-0.03, -0.06, 0], [-0.03, 0.06, 0]]}}]})
    assert assign.length_scale("khepera") == pytest.approx(0.055 / 0.30)
    assert assign.length_scale("paper-sim") == 1.0
    (f, a), = assign.start_formations(small)
    assert a is not None and a.mapping == {2: 3, 3: 2}, a
    # in metres alone it would not be taken
    assert a.worst_before - a.worst < assign.GAIN and a.total_before - a.total < assign.GAIN
    # the stall watch alike: that start held still is matched again after the window
    g, poses = small.teams[0].formation, small.initial_poses()
    w = assign.StallWatch(window=2.0, scale=assign.length_scale("khepera"))
    got = [w.check(0.5 * n, [g], poses, [None]) for n in range(5)]
    assert got[:4] == [[]] * 4 and got[4][0][1].mapping == {2: 3, 3: 2}
    metres = assign.StallWatch(window=2.0)
    assert all(metres.check(0.5 * n, [g], poses, [None]) == [] for n in range(10))


def travels_by_hand(s: sc.Scenario, f: fm.Formation) -> tuple[float, float, float]:
    """From the scenario's start poses, with the slots placed at the lead robot facing the
    target: the largest travel of any follower to its slot in `f`, the least largest travel
    over every way of giving the followers the scenario's slots (all 5! of them), and the
    largest travel with the ids as the scenario writes them."""
    poses, team = s.initial_poses(), s.teams[0]
    lead = team.formation.lead
    x, y = poses[lead][:2]
    heading = math.atan2(team.target[1] - y, team.target[0] - x)
    written = fm.world_slots(team.formation, (x, y, heading))
    mine = fm.world_slots(f, (x, y, heading))
    followers = [i for i in team.formation.rows if i != lead]

    def largest(slot_of: dict[int, tuple[float, float]]) -> float:
        return max(math.dist(poses[i][:2], slot_of[i]) for i in followers)

    best = min(largest(dict(zip(p, (written[i] for i in followers), strict=True)))
               for p in itertools.permutations(followers))
    return largest(mine), best, largest(written)


def test_scenario_assign_field():
    with pytest.raises(sc.ScenarioError, match="assign: expected one of auto, fixed"):
        sc.from_dict({"assign": "sometimes", "team": [{"formation": "line", "robots": [1, 2, 3]}]})
    assert sc.from_dict({"team": [{"formation": "line", "robots": [1, 2, 3]}]}).assign == "auto"


def test_stall_watch_swaps_a_held_follower_only_after_the_window():
    f, poses = line_crossed()
    w = assign.StallWatch(window=2.0)
    got = [w.check(0.5 * k, [f], poses, [None]) for k in range(5)]
    assert got[:4] == [[], [], [], []]  # 0 .. 1.5 s: not long enough
    ((k, a),) = got[4]
    assert k == 0 and a.mapping == {2: 3, 3: 2}
    # a team in formation is never touched, however long it stands still
    g = a.formation
    w2 = assign.StallWatch(window=2.0)
    assert all(w2.check(0.5 * k, [g], poses, [None]) == [] for k in range(10))


def test_stall_watch_waits_longer_after_each_swap_of_one_s():
    """A team that stays stalled whatever it is matched to: the second swap of the same S
    waits backoff times the window (2 s, then 4 s, then 8 s); a new S from outside starts
    again at 2 s."""
    f = fm.preset("line")
    # 2 and 3 crossed under every matching in turn: each check puts them across their rows
    w = assign.StallWatch(window=2.0, tabu=0.0)
    cur, swaps = f, []
    for k in range(40):
        t = 0.5 * k
        left = [i for i in (2, 3) if cur.rows[i].dpsi > 0][0]
        right = 5 - left
        poses = {1: (0.0, 0.0, 0.0), left: (0.0, -1.5, 0.0), right: (0.0, 1.5, 0.0)}
        for _, a in w.check(t, [cur], poses, [None]):
            cur, swaps = a.formation, swaps + [t]
    # the first after 2 s, the next 4 s after the checks start again (at 2.5 s), then 8 s
    assert swaps[:3] == [2.0, 6.5, 15.0]
    assert w.swaps[0] == 3
    other = fm.from_rows([[0, 0, 0.2], [1, P / 2, 1.6], [1, -P / 2, 1.6]], None, "wider")
    w.check(20.0, [other], {1: (0.0, 0.0, 0.0), 2: (0.0, 9.0, 0.0), 3: (0.0, -9.0, 0.0)}, [None])
    assert w.swaps[0] == 0  # a new S from outside: back to the plain window


def test_stall_watch_in_vision_gives_no_more_followers_a_leader_beyond_the_camera():
    """With cameras of range `sight`, a matching that leaves more followers than now with a
    leader farther than that is not taken, however much travel it saves."""
    f = fm.generate("column", 3)  # 1 <- 2 <- 3
    poses = {1: (0.0, 0.0, 0.0), 2: (-0.2, 1.1, 0.0), 3: (-0.4, -2.4, 0.0)}
    a = assign.assign_followers(f, poses)
    assert a.better_by(assign.GAIN) and a.mapping == {2: 3, 3: 2}
    # 3 behind 2 at 3.5 m now; swapped, 3 behind the lead at 2.4 m and 2 behind 3 at 3.5 m
    assert assign.blind(f, poses, 2.0) == 1 and assign.blind(a.formation, poses, 2.0) == 2
    for sight, swapped in ((math.inf, True), (2.0, False), (4.0, True)):
        w = assign.StallWatch(window=2.0, sight=sight)
        got = [w.check(0.5 * k, [f], poses, [None]) for k in range(6)]
        assert any(got) == swapped, sight


def test_stall_watch_leaves_a_follower_that_makes_progress():
    f = fm.preset("line")
    w = assign.StallWatch(window=2.0)
    for k in range(10):  # robot 3 in place; robot 2 comes from behind, 0.1 m a check nearer
        p = {1: (0.0, 0.0, 0.0), 2: (-2.0 + 0.1 * k, 1.5, 0.0), 3: (0.0, -1.5, 0.0)}
        assert w.check(0.5 * k, [f], p, [None]) == []


@pytest.mark.e2e
def test_lockstep_swarm_publishes_the_swapped_ids(spawn, free_port, tmp_path):
    """Through the real processes: the S the supervisor publishes first has robots 2 and 3
    swapped, an `assignment` event says so, and robots 2 and 3 end up where the rows want."""
    path = tmp_path / "s.toml"
    path.write_text("""
duration = 8.0
clock = "lockstep"
seed = 4
[[team]]
formation = "line"
robots = [1, 2, 3]
target = [20.0, 0.0]
start = { layout = "poses", poses = [[0, 0, 0], [0, -1.5, 0], [0, 1.5, 0]] }
""")
    rec = tmp_path / "r.mcap"
    child = spawn([sys.executable, "-m", "swarm.cli", "up", "--listen",
                   f"tcp/127.0.0.1:{free_port}", "--quiet", "--scenario", str(path),
                   "--record", str(rec)])
    assert child.wait(timeout=90) == 0, child.err[-10:]
    run = load(rec)
    first = run.formations[0][1].teams[0]["rows"]
    assert first[3][0] == 1 and first[3][1] == pytest.approx(P / 2)
    assert first[2][0] == 1 and first[2][1] == pytest.approx(-P / 2)
    ev = [e for e, _ in run.live_events() if e.kind == "assignment"]
    assert len(ev) == 1 and ev[0].info["mapping"] == "2>3,3>2" and ev[0].info["why"] == "start"
    # where the rows want them at the end: robot 3 on the lead robot's left (+y, the team
    # heads along +x), robot 2 on its right, each within 10 % of l = 1.5 m of its slot (by
    # hand, tests/helpers/recordings.formed_by_hand); crossing over would put them the other way
    end = run.truth[-1].robots
    print(f"at {run.truth[-1].t:.2f} s: " + ", ".join(f"robot {i} at ({end[i][0]:.2f}, "
                                                        f"{end[i][1]:.2f})" for i in (1, 2, 3)))
    assert end[3][1] > end[1][1] + 1.0 and end[2][1] < end[1][1] - 1.0, end
    assert formed_by_hand(run)[-1][1], end
    # the same start with --assign fixed keeps the rows as written
    rec2 = tmp_path / "r2.mcap"
    child = spawn([sys.executable, "-m", "swarm.cli", "up", "--listen",
                   f"tcp/127.0.0.1:{find_free_port()}",
                   "--quiet", "--scenario", str(path), "--record", str(rec2), "--assign", "fixed",
                   "--duration", "0.5"])
    assert child.wait(timeout=90) == 0, child.err[-10:]
    rows = load(rec2).formations[0][1].teams[0]["rows"]
    assert rows[2][1] == pytest.approx(P / 2)


@pytest.mark.e2e
def test_lockstep_stall_swap_through_the_world(spawn, free_port, tmp_path):
    """A stall swap in lockstep goes world -> supervisor -> world at a fixed tick: the run
    carries on with the new S (the world takes it from the reply), records a `stalled`
    assignment, and its truth equals the one-process loop's byte for byte (seed 4 of
    hexagon-random-ids swaps first at 12.5 s)."""
    scen = ROOT / "scenarios" / "hexagon-random-ids.toml"
    rec = tmp_path / "r.mcap"
    child = spawn([sys.executable, "-m", "swarm.cli", "up", "--listen",
                   f"tcp/127.0.0.1:{free_port}", "--quiet", "--scenario", str(scen),
                   "--seed", "4", "--duration", "13", "--record", str(rec)])
    assert child.wait(timeout=120) == 0, child.err[-10:]
    run = load(rec)
    stalled = [e for e, _ in run.live_events() if e.kind == "assignment" and e.info["why"] == "stalled"]
    assert stalled, "no stall swap in 13 s"
    s = dataclasses.replace(sc.load(scen), seed=4, duration=13.0)
    loop = AssignedLoop(s)
    expected = [loop.tick() for _ in range(round(s.duration / s.dt))]
    got = [x.data for x in samples(rec, ["swarm/world/truth"])]
    assert got == expected
