"""One validator for scenarios: every bad field exits 2 with one line naming it, in the file's
numbering, through the loader, `swarm scenario check` and `swarm up`; the plane geometry of
`swarm.shapes` it rests on; and every shipped scenario passes."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm import scenario as sc
from swarm import shapes
from tests.helpers import ROOT
from world.obstacles import Obstacle

SCEN = ROOT / "scenarios"

BASE = """duration = 20.0
[[team]]
formation = "triangle"
robots = [1, 2, 3]
target = [10.0, 0.0]
start = { layout = "line", spacing = 1.0 }
"""
# the line start puts robot 1 at (0, 1), robot 2 at (0, 0), robot 3 at (0, -1)
TEAM2 = '[[team]]\nformation = "triangle"\nrobots = [4, 5, 6]\n'


def poly(points: str, n: int = 1) -> str:
    far = '[[obstacle]]\nkind = "circle"\ncenter = [5.0, 5.0]\nradius = 0.3\n' * (n - 1)
    return far + f'[[obstacle]]\nkind = "polygon"\npoints = {points}\n'


def circle(center: str, radius: str = "0.3", extra: str = "") -> str:
    return f'[[obstacle]]\nkind = "circle"\ncenter = {center}\nradius = {radius}\n{extra}'


def base(**replace: str) -> str:
    text = BASE
    for old, new in replace.items():
        text = text.replace({"start": 'start = { layout = "line", spacing = 1.0 }',
                             "target": "target = [10.0, 0.0]", "robots": "robots = [1, 2, 3]",
                             "formation": 'formation = "triangle"',
                             "duration": "duration = 20.0"}[old], new)
    return text


# (case, file text, what the error line must start with, after the file's path)
BAD = [
    ("self-crossing polygon", BASE + poly("[[5, 0], [6, 1], [6, 0], [5, 1]]", 2),
     "obstacle[2].points: edges 1 and 3 cross"),
    ("polygon touching itself", BASE + poly("[[5, 0], [7, 0], [7, 2], [6, 0], [5, 2]]"),
     "obstacle[1].points: edges 1 and 3 touch"),
    ("collinear polygon", BASE + poly("[[5, 0], [6, 0], [7, 0]]"),
     "obstacle[1].points: no area: its points lie on one line"),
    ("repeated point", BASE + poly("[[5, 0], [6, 0], [6, 0], [6, 1]]"),
     "obstacle[1].points: points 2 and 3 are the same"),
    ("two points", BASE + poly("[[5, 0], [6, 0]]"),
     "obstacle[1].points: a polygon needs 3 to 256 points, got 2"),
    ("too many points", BASE + poly(str([[5 + math.cos(a), math.sin(a)]
                                         for a in np.linspace(0, 6, 257)])),
     "obstacle[1].points: a polygon needs 3 to 256 points, got 257"),
    ("point not a pair", BASE + poly('[[5, 0], [6, 0], "x"]'),
     "obstacle[1].points[3]: expected two numbers"),
    ("nan point", BASE + poly("[[5, 0], [6, nan], [6, 1]]"),
     "obstacle[1].points[2]: expected a finite number, got nan"),
    ("zero radius", BASE + circle("[5.0, 0.0]", "0"), "obstacle[1].radius: must be > 0"),
    ("negative radius", BASE + circle("[5.0, 0.0]", "-1.0"), "obstacle[1].radius: must be > 0"),
    ("rect of no size", BASE + '[[obstacle]]\nkind = "rect"\ncenter = [5, 0]\nsize = [1, 0]\n',
     "obstacle[1].size: both sides must be > 0"),
    ("infinite centre", BASE + circle("[inf, 0.0]"), "obstacle[1].center: expected a finite"),
    ("huge centre", BASE + circle("[1e7, 0.0]"), "obstacle[1].center: at most 1e+06 in magnitude"),
    ("bad angle", BASE + '[[obstacle]]\nkind = "rect"\ncenter = [5, 0]\nsize = [1, 1]\n'
                         'angle = "north"\n', "obstacle[1].angle: expected a finite number"),
    ("field of another kind", BASE + '[[obstacle]]\nkind = "rect"\ncenter = [5, 0]\n'
                                     'size = [1, 1]\nradius = 2\n',
     "obstacle[1].radius: not a field of a rect"),
    ("unknown kind", BASE + '[[obstacle]]\nkind = "box"\n', "obstacle[1].kind: expected one of"),
    ("missing kind", BASE + "[[obstacle]]\ncenter = [5, 0]\n", "obstacle[1].kind: missing"),
    ("missing centre", BASE + '[[obstacle]]\nkind = "circle"\nradius = 1\n',
     "obstacle[1].center: missing for a circle"),
    ("obstacle not a table", BASE.replace("duration = 20.0", "duration = 20.0\nobstacle = 5"),
     "obstacle: expected [[obstacle]] tables"),
    ("obstacle on a line start", BASE + circle("[0.0, 0.1]", "0.1"),
     "obstacle[1]: overlaps robot 2 at its start (0.00, 0.00), team[1].start"),
    ("obstacle on a random start",
     base(start='start = { layout = "random", at = [5.0, 0.0], size = [3.0, 3.0] }')
     + '[[obstacle]]\nkind = "rect"\ncenter = [5, 0]\nsize = [2.5, 2.5]\n',
     "obstacle[1]: overlaps robot"),
    ("moving obstacle on a start at t = 0",
     BASE + circle("[9.0, 9.0]") + circle("[0.2, -1.0]", "0.1", "velocity = [1.0, 0.0]\n"),
     "obstacle[2]: overlaps robot 3 at its start (0.00, -1.00)"),
    ("robots overlapping in a line", base(start='start = { layout = "line", spacing = 0.2 }'),
     "team[1].start.spacing: robots 1 and 2 overlap at the start (0.200 m apart, a "
     "paper-sim body is 0.3 m wide)"),
    ("robots overlapping as posed",
     base(start='start = { layout = "poses", poses = [[0, 0, 0], [3, 0, 0], [3.1, 0.1, 0]] }'),
     "team[1].start.poses[3]: robots 2 and 3 overlap"),
    ("robots of two teams overlapping",
     BASE + TEAM2 + 'start = { layout = "column", at = [0.1, 1.0], heading = 3.14 }\n',
     "team[2].start: robot 4 overlaps robot 1 of team[1]"),
    ("target in an obstacle", BASE + '[[obstacle]]\nkind = "rect"\ncenter = [10, 0.2]\n'
                                     'size = [1, 1]\n',
     "team[1].target: a robot at (10, 0) would overlap obstacle[1]"),
    ("event target in an obstacle", BASE + circle("[4.0, 4.0]", "1.0")
     + "[[event]]\nt = 5.0\ntarget = [4.5, 4.0]\n",
     "event[1].target: a robot at (4.5, 4) would overlap obstacle[1]"),
    ("arena walls of no thickness", BASE + "[arena]\nsize = [30, 30]\nthickness = 0.0\n",
     "arena.thickness: must be > 0"),
    ("target outside the arena", base(target="target = [3.0, 0.0]") + "[arena]\nsize = [4, 4]\n",
     "team[1].target: (3, 0) is not inside the arena (4 x 4 m at (0, 0)) for a 0.3 m body"),
    ("robot outside the arena", base(target="target = [0.5, 0.0]") + "[arena]\nsize = [4, 1]\n",
     "team[1].start: robot 1 at (0.00, 1.00) is not inside the arena"),
    ("arena of no size", BASE + "[arena]\nsize = [0, 4]\n", "arena.size: both sides must be > 0"),
    ("arena key", BASE + "[arena]\nsize = [9, 9]\nwidth = 3\n", "arena.width: unknown key"),
    ("unknown top-level key", BASE.replace("duration", "duraton"), "duraton: unknown key"),
    ("unknown team key", base(robots="robots = [1, 2, 3]\ncolour = 'red'"),
     "team[1].colour: unknown key"),
    ("key the layout ignores",
     base(start='start = { layout = "line", spacing = 1.0, size = [2, 2] }'),
     "team[1].start.size: not used by the line layout"),
    ("poses with the wrong count", base(start='start = { layout = "poses", poses = [[0, 0, 0]] }'),
     "team[1].start.poses: expected 3 [x, y, phi] entries"),
    ("random box of no size", base(start='start = { layout = "random", size = [0, 3] }'),
     "team[1].start.size: both sides must be > 0"),
    ("random box too small", base(start='start = { layout = "random", size = [0.5, 0.5] }'),
     "team[1].start.size: 3 robots 1 m apart do not fit"),
    ("order of other ids", base(start='start = { layout = "line", order = [1, 2, 9] }'),
     "team[1].start.order: must list each of the team's robots once"),
    ("heading a bool", base(start='start = { layout = "line", heading = true }'),
     "team[1].start.heading: expected a number, got True"),
    ("robots a string", base(robots='robots = "1, 2, 3"'), "team[1].robots: expected a list"),
    ("robot twice", base(robots="robots = [1, 2, 2]"), "team[1].robots: robot 2 appears twice"),
    ("robot in two teams", BASE + TEAM2.replace("[4, 5, 6]", "[3, 5, 6]"),
     "team[2].robots: robot 3 is in two teams"),
    ("unknown formation", base(formation='formation = "blob"'), "team[1].formation: unknown name"),
    ("target of three numbers", base(target="target = [1.0, 2.0, 3.0]"),
     "team[1].target: expected 2 numbers"),
    ("no team", "duration = 5.0\n", "team: at least one [[team]] is needed"),
    ("dt a string", 'dt = "fast"\n' + BASE, "dt: expected a number, got 'fast'"),
    ("dt too long", "dt = 2.0\n" + BASE, "dt: must be <= 1"),
    ("duration shorter than dt", base(duration="duration = 0.01"), "duration: shorter than one"),
    ("negative duration", base(duration="duration = -5.0"), "duration: must be > 0"),
    ("dt_jitter upside down", "dt_jitter = [0.08, 0.04]\n" + BASE, "dt_jitter: expected [min, max]"),
    ("negative seed", "seed = -1\n" + BASE, "seed: must be >= 0, got -1"),
    ("seed a float", "seed = 1.5\n" + BASE, "seed: expected an integer"),
    ("unknown clock", 'clock = "wall"\n' + BASE, "clock: expected one of lockstep, realtime"),
    ("unknown platform", 'robot = "roomba"\n' + BASE, "robot: expected one of paper-sim"),
    ("unknown re-planning", 'on_failure = "panic"\n' + BASE, "on_failure: expected one of"),
    ("name a number", "name = 3\n" + BASE, "name: expected a non-empty string"),
    ("odometry drift", "odometry_drift = [-1.5, 0.0]\n" + BASE,
     "odometry_drift: the scale error must be in (-1, 1)"),
    ("event at a negative time", BASE + "[[event]]\nt = -1.0\nkill = 1\n",
     "event[1].t: must be >= 0, got -1.0"),
    ("event after the end", BASE + "[[event]]\nt = 1.0\nstop = 2\n[[event]]\nt = 30.0\nkill = 1\n",
     "event[2].t: 30 s is after the end of the run (duration 20 s)"),
    ("event of an unknown robot", BASE + "[[event]]\nt = 1.0\nkill = 9\n",
     "event[1].kill: robot 9 is not in any team"),
    ("event of an unknown team", BASE + '[[event]]\nt = 1.0\nformation = "line"\nteam = 2\n',
     "event[1].team: expected 1 to 1 (the [[team]] tables), got 2"),
    ("team on a robot event", BASE + "[[event]]\nt = 1.0\nkill = 1\nteam = 1\n",
     "event[1].team: only for a formation or target event"),
    ("event after a kill", BASE + "[[event]]\nt = 9.0\nresume = 1\n[[event]]\nt = 2.0\nremove = 1\n",
     "event[1].resume: robot 1 is gone by then (event[2], remove at t = 2 s)"),
    ("event formation too large", BASE + '[[event]]\nt = 1.0\nformation = "hexagon"\n',
     "event[1].formation: 'hexagon' needs 6 robots, team 1 has 3 then"),
    ("event with two actions", BASE + "[[event]]\nt = 1.0\nkill = 1\nstop = 2\n",
     "event[1]: exactly one of kill, stop, resume, remove, formation, target, got kill, stop"),
    ("event key", BASE + "[[event]]\nt = 1.0\nkill = 1\nwhy = 'test'\n", "event[1].why: unknown key"),
    ("radio loss above 1", BASE + "[radio]\nloss = 1.5\n", "radio.loss: must be <= 1, got 1.5"),
    ("radio delay negative", BASE + "[radio]\ndelay = -0.1\n", "radio.delay: must be >= 0"),
    ("radio too slow", BASE + "[radio]\ndelay = 4.0\njitter = 2.0\n",
     "radio.delay: delay + jitter at most 5 s"),
    ("vision noise not a boolean", BASE + '[vision]\nnoise = "off"\n',
     "vision.noise: expected true or false, got 'off'"),
    ("vision key", BASE + "[vision]\nfov = 3.0\n",
     "vision.fov: unknown key (known: noise, occluding_obstacles, range)"),
    ("vision range", BASE + "[vision]\nrange = 0\n", "vision.range: expected metres above 0, got 0"),
    ("vision occlusion flag", BASE + "[vision]\noccluding_obstacles = 1\n",
     "vision.occluding_obstacles: expected true or false, got 1"),
    ("vision time constant", BASE + "[params]\nvision_tau_min = 0.0\n",
     "params.vision_tau_min: must be > 0"),
    ("pose source unknown", 'pose_source = "truth"\n' + BASE,
     "pose_source: expected one of reported, tracker, got 'truth'"),
    ("reported poses in vision mode", 'sensing = "vision"\npose_source = "reported"\n' + BASE,
     "pose_source: reported needs the robots' pose broadcasts"),
    ("tracker noise negative", BASE + "[tracker]\nnoise = -0.01\n", "tracker.noise: must be >= 0"),
    ("tracker too late", BASE + "[tracker]\nlatency = 6.0\n", "tracker.latency: at most 5 s"),
    ("tracker key", BASE + "[tracker]\nrate = 30\n",
     "tracker.rate: unknown key (known: heading_noise, latency, noise)"),
    ("params out of range", BASE + "[params]\nv_cruise = -0.1\n", "params.v_cruise: must be > 0"),
    ("params gamma", BASE + "[params]\ngamma = 4.0\n", "params.gamma: must be in (0, pi) rad"),
    ("params noise negative", BASE + "[params]\nq_stoch = -1e-3\n", "params.q_stoch: must be >= 0"),
    ("params unknown", BASE + "[params]\nspeed = 1.0\n", "params.speed: unknown parameter"),
    ("params line rule", BASE + '[params]\nline_rule = "fast"\n',
     "params.line_rule: expected paper or invariant"),
    ("params switch a number", BASE + "[params]\nblind_contact = 1\n",
     "params.blind_contact: expected true or false, got 1"),
    ("params gap negative", BASE + "[params]\ngap_width = -1.0\n", "params.gap_width: must be >= 0"),
]


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, field", [c[1:] for c in BAD], ids=[c[0] for c in BAD])
def test_loader_names_the_bad_field(tmp_path, text, field):
    path = write(tmp_path, text)
    with pytest.raises(sc.ScenarioError) as e:
        sc.load(path)
    msg = str(e.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: {field}"), msg


def test_the_table_covers_many_distinct_fields():
    fields = {c[2].split(":")[0] for c in BAD}
    assert len(fields) >= 40, sorted(fields)


def test_good_variants_of_the_bad_ones_load(tmp_path):
    """The checks are not too eager: touching bodies, a robot next to an obstacle, a target by
    a moving obstacle, concave polygons, a collinear extra vertex, an infinite reverse speed
    and an endless wait to drive round."""
    ok = (base(start='start = { layout = "line", spacing = 0.3 }')
          + circle("[0.0, 1.5]", "0.35") + circle("[10.0, 0.0]", "0.5", "velocity = [0.0, 0.2]\n")
          + poly("[[5, 0], [7, 0], [7, 1], [6, 1], [6, 2], [5, 2]]")
          + poly("[[18, 0], [19, 0], [20, 0], [19, 1]]")
          + "[params]\nv_reverse_max = inf\nround_after = inf\n")
    s = sc.load(write(tmp_path, ok))
    assert len(s.obstacles) == 4 and s.params["v_reverse_max"] == math.inf
    assert s.params["round_after"] == math.inf


def cli(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "swarm.cli", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


@pytest.mark.parametrize("case", ["self-crossing polygon", "obstacle on a random start",
                                  "robots of two teams overlapping", "event of an unknown team",
                                  "params out of range"])
def test_scenario_check_exits_2_with_one_line(tmp_path, case):
    _, text, field = next(c for c in BAD if c[0] == case)
    path = write(tmp_path, text)
    r = cli("scenario", "check", str(path))
    assert r.returncode == 2
    assert r.stdout == ""
    assert r.stderr.splitlines() == [r.stderr.strip()]
    assert r.stderr.startswith(f"swarm scenario: error: {path}: {field}"), r.stderr


def test_every_shipped_scenario_passes_the_check():
    files = sorted(SCEN.glob("*.toml"))
    r = cli("scenario", "check", *map(str, files))
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""
    assert r.stdout.count(": valid\n") == len(files)
    assert "team 2: triangle, robots 4, 5, 6 (lead 4), target (0, 0), start column" in r.stdout
    assert "events: 2: t = 40 s kill 1; t = 40 s formation hex3 (team 1)" in r.stdout


def test_scenario_check_json_and_overrides(tmp_path):
    r = cli("scenario", "check", "--json", str(SCEN / "cluttered.toml"))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["duration"] == 110.0 and d["clock"] == "lockstep" and d["seed"] == 1
    assert d["obstacles"] == {"count": 28, "kinds": {"rect": 28}, "moving": 0}
    assert d["teams"][0]["formation"] == "hex1" and d["teams"][0]["robots"] == [1, 2, 3, 4, 5, 6]
    assert sorted(d["teams"][0]["poses"]) == ["1", "2", "3", "4", "5", "6"]
    assert all(p[0] == 0.0 and p[2] == 0.0 for p in d["teams"][0]["poses"].values())  # a line
    # the khepera line is 0.15 m apart: a 0.3 m body would overlap; one file bad of two
    good, khepera = SCEN / "hex1-line.toml", SCEN / "khepera-line-obstacle.toml"
    r = cli("scenario", "check", "--robot", "paper-sim", str(good), str(khepera))
    assert r.returncode == 2 and ": valid" in r.stdout
    assert r.stderr.strip() == (f"swarm scenario: error: {khepera}: team[1].start.spacing: robots "
                                "1 and 2 overlap at the start (0.150 m apart, a paper-sim body is "
                                "0.3 m wide)")
    r = cli("scenario", "check", "--seed", "-4", str(good))
    assert r.returncode == 2 and "--seed: must be >= 0, got -4" in r.stderr


def test_scenario_check_help():
    r = cli("scenario", "check", "--help")
    assert r.returncode == 0 and "without starting any process" in r.stdout


def test_shipped_scenarios_are_listed_and_run_by_name(tmp_path):
    """The package holds the worked scenarios (a wheel install has no checkout): `swarm
    scenario list` names each, and a name loads the file it names from any folder."""
    r = cli("scenario", "list", "--json")
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert [d["name"] for d in rows] == sorted(p.stem for p in sc.SHIPPED.glob("*.toml"))
    assert len(rows) >= 20 and all(d["about"] for d in rows)
    two = next(d for d in rows if d["name"] == "two-teams")
    assert two["robots"] == 6 and two["formations"] == ["triangle", "triangle"]
    by_name = subprocess.run([sys.executable, "-m", "swarm.cli", "scenario", "check", "--json",
                              "hexagon-random"], capture_output=True, text=True, timeout=60,
                             cwd=tmp_path)  # no scenarios/ here
    assert by_name.returncode == 0, by_name.stderr
    d = json.loads(by_name.stdout)
    assert d == {**json.loads(cli("scenario", "check", "--json",
                                  str(SCEN / "hexagon-random.toml")).stdout),
                 "file": "hexagon-random"}
    # a name that is not shipped, nor a file, is the loader's one line (exit 2)
    r = cli("scenario", "check", "no-such-scenario")
    assert r.returncode == 2
    assert r.stderr.strip() == ("swarm scenario: error: no-such-scenario: cannot read (No such "
                                "file or directory)")


def _pids(needle: str) -> list[str]:
    r = subprocess.run(["pgrep", "-f", needle], capture_output=True, text=True)
    return r.stdout.split()


def test_swarm_up_with_a_bad_scenario_exits_2_before_any_process(tmp_path, free_port):
    _, text, field = BAD[0]
    path = write(tmp_path, text, "crossing-polygon.toml")
    r = cli("up", "--scenario", str(path), "--listen", f"tcp/127.0.0.1:{free_port}", timeout=30)
    assert r.returncode == 2
    assert r.stderr.strip() == f"swarm up: error: {path}: {field}"
    assert not _pids(str(path)) and not _pids(f"127.0.0.1:{free_port}")
    # an override makes a good file bad: checked again before anything starts
    r = cli("up", "--scenario", str(SCEN / "khepera-line-obstacle.toml"), "--robot", "paper-sim",
            "--listen", f"tcp/127.0.0.1:{free_port}", timeout=30)
    assert r.returncode == 2 and "team[1].start.spacing: robots 1 and 2 overlap" in r.stderr
    assert not _pids(f"127.0.0.1:{free_port}")


def test_override_checks_each_option_and_the_starts_again():
    s = sc.load(SCEN / "hex1-random.toml")
    for seed in range(5):
        assert sc.override(s, seed=seed).seed == seed
    with pytest.raises(sc.ScenarioError, match=r"^--dt: must be <= 1"):
        sc.override(s, dt=3.0)
    with pytest.raises(sc.ScenarioError, match=r"^--duration: must be > 0"):
        sc.override(s, duration=-1.0)
    # the same file with a box in the middle of the random box: some seed lands on it
    s2 = sc.from_dict({"team": [{"formation": "hex1", "robots": [1, 2, 3, 4, 5, 6],
                                 "start": {"layout": "random", "size": [8.0, 8.0],
                                           "spacing": 1.2}}],
                       "obstacle": [{"kind": "rect", "center": [2.5, 2.5], "size": [2.0, 2.0]}],
                       "seed": 3})
    errors = []
    for seed in range(20):
        try:
            sc.override(s2, seed=seed)
        except sc.ScenarioError as e:
            errors.append(str(e))
    assert errors and all(e.startswith("obstacle[1]: overlaps robot") for e in errors)
    assert all(e.endswith(")") and "(random layout, seed " in e for e in errors)


def test_world_and_loader_give_the_same_line():
    """One validator: the world's parse of the same obstacle names it the same way."""
    d = {"kind": "polygon", "points": [[5, 0], [6, 1], [6, 0], [5, 1]]}
    with pytest.raises(ValueError) as world:
        Obstacle.from_dict(d, 2)
    with pytest.raises(sc.ScenarioError) as loader:
        sc.from_dict({"team": [{"formation": "column", "robots": [1]}],
                      "obstacle": [{"kind": "circle", "center": [9, 9], "radius": 1}, d]})
    assert str(world.value) == str(loader.value) == "obstacle[2].points: edges 1 and 3 cross"


# --- geometry ------------------------------------------------------------------------------

SQUARE = [(0, 0), (1, 0), (1, 1), (0, 1)]
L_SHAPE = [(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]  # concave, notch at (1.5, 1.5)


@pytest.mark.parametrize("pts", [SQUARE, SQUARE[::-1], L_SHAPE, L_SHAPE[::-1],
                                 [(0, 0), (1, 0), (2, 0), (1, 1)],  # a straight extra vertex
                                 [(0, 0), (4, 0), (4, 4), (2, 1), (0, 4)]],  # deep notch
                         ids=["square", "square-cw", "L", "L-cw", "collinear-vertex", "notch"])
def test_simple_polygons_pass(pts):
    assert shapes.polygon_fault(pts) is None
    assert shapes.first_crossing(pts) is None


@pytest.mark.parametrize("pts, fault", [
    ([(0, 0), (1, 1), (1, 0), (0, 1)], "edges 1 and 3 cross"),  # a bow tie
    ([(0, 0), (4, 0), (4, 4), (0, 4), (0, 2), (6, 2)], "edges 2 and 5 cross"),
    ([(0, 0), (2, 0), (2, 2), (1, 0), (0, 2)], "edges 1 and 3 touch"),  # vertex on an edge
    ([(0, 0), (3, 0), (3, 1), (2, 0), (1, 0), (0, 1)], "edges 1 and 3 touch"),  # overlap
    ([(0, 0), (1, 0), (2, 0)], "no area: its points lie on one line"),
    ([(0, 0), (1, 1), (2, 2), (3, 3)], "no area: its points lie on one line"),
    ([(0, 0), (1, 0), (1, 1), (0, 0)], "points 1 and 4 are the same"),
    ([(0, 0), (1, 0)], "a polygon needs at least 3 points, got 2"),
])
def test_polygon_faults(pts, fault):
    assert shapes.polygon_fault(pts) == fault


def test_segments_meet():
    assert shapes.segments_meet((0, 0), (2, 2), (0, 2), (2, 0))  # crossing
    assert shapes.segments_meet((0, 0), (2, 0), (1, 0), (1, 5))  # T: touching
    assert shapes.segments_meet((0, 0), (2, 0), (1, 0), (3, 0))  # collinear overlap
    assert not shapes.segments_meet((0, 0), (1, 0), (2, 0), (3, 0))  # collinear, apart
    assert not shapes.segments_meet((0, 0), (1, 0), (0, 1), (1, 1))  # parallel


@given(st.integers(4, 40), st.floats(0.1, 100), st.data())
def test_convex_polygons_pass_and_swapping_two_neighbours_crosses(n, r, data):
    angles = sorted(data.draw(st.lists(st.floats(0, 2 * math.pi, exclude_max=True),
                                       min_size=n, max_size=n, unique=True)))
    if min(np.diff(angles + [angles[0] + 2 * math.pi])) < 1e-3:
        return  # near-duplicate points: rounding decides
    pts = [(r * math.cos(a), r * math.sin(a)) for a in angles]
    assert shapes.polygon_fault(pts) is None
    k = data.draw(st.integers(0, n - 1))
    pts[k], pts[(k + 1) % n] = pts[(k + 1) % n], pts[k]
    assert shapes.polygon_fault(pts) is not None


def test_area_centroid_and_inside():
    assert shapes.signed_area(SQUARE) == 1.0 and shapes.signed_area(SQUARE[::-1]) == -1.0
    assert shapes.signed_area(L_SHAPE) == 3.0
    cx = (4 * 1 - 1 * 1.5) / 3
    assert shapes.centroid(L_SHAPE) == pytest.approx((cx, cx))
    assert shapes.point_in_polygon((0.5, 1.5), L_SHAPE)
    assert not shapes.point_in_polygon((1.5, 1.5), L_SHAPE)  # in the notch
    assert not shapes.point_in_polygon((3, 0.5), L_SHAPE)


def test_signed_distance_and_disc_gap_of_each_kind():
    c = shapes.check_obstacle({"kind": "circle", "center": [0, 0], "radius": 1})
    r = shapes.check_obstacle({"kind": "rect", "center": [0, 0], "size": [2, 4],
                               "angle": math.pi / 2})  # 4 wide along x once turned
    p = shapes.check_obstacle({"kind": "polygon", "points": [list(q) for q in L_SHAPE],
                               "velocity": [1, 0]})
    assert shapes.signed_distance(c, (3, 0)) == pytest.approx(2)
    assert shapes.signed_distance(c, (0, 0)) == pytest.approx(-1)
    assert shapes.signed_distance(r, (3, 0)) == pytest.approx(1)
    assert shapes.signed_distance(r, (0, 0)) == pytest.approx(-1)
    assert shapes.signed_distance(r, (3, 2)) == pytest.approx(math.sqrt(2))
    assert shapes.signed_distance(p, (1.5, 1.5)) == pytest.approx(0.5)  # in the notch
    assert shapes.signed_distance(p, (0.5, 0.5)) == pytest.approx(-0.5)
    assert shapes.signed_distance(p, (2.5, 0.5), t=1.0) == pytest.approx(-0.5)  # it moved
    assert shapes.disc_gap(c, (3, 0), 0.5) == pytest.approx(1.5)
    assert shapes.disc_gap(c, (1.2, 0), 0.5) < 0


def test_check_obstacle_fills_defaults_and_may_ignore_extra_fields():
    d = shapes.check_obstacle({"kind": "rect", "center": [1, 2], "size": [3, 4]}, "x")
    assert d == {"kind": "rect", "center": (1.0, 2.0), "size": (3.0, 4.0), "angle": 0.0,
                 "velocity": (0.0, 0.0)}
    with pytest.raises(shapes.ShapeError, match=r"^obstacles\[3\]\.colour: not a field"):
        shapes.check_obstacle({"kind": "circle", "center": [0, 0], "radius": 1, "colour": 1},
                              "obstacles[3]")
    d = shapes.check_obstacle({"kind": "circle", "center": [0, 0], "radius": 1, "colour": 1},
                              allow_extra=True)
    assert "colour" not in d


def test_formation_file_wherever_a_formation_name_is(tmp_path):
    """`--formation FILE` (a formation file, as `swarm formation set` takes) runs a swarm of
    its rows: as many robots as it has (an --n that disagrees is one line, exit 2), the
    children of `swarm up` handed its absolute path."""
    import argparse

    from swarm.cli.launch import child_args

    (tmp_path / "tri.toml").write_text(
        'rows = [[0, 0.0, 0.2], [4, 0.5236, 1.5], [4, -0.5236, 1.5]]\nrobots = [4, 7, 9]\n')
    args = argparse.Namespace(scenario=None, n=None, formation="tri.toml", duration=3.0)
    r = subprocess.run([sys.executable, "-m", "swarm.cli", "up", "--engine", "inproc",
                        "--formation", "tri.toml", "--duration", "3", "--quiet", "--record",
                        "r.mcap"], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    from swarm.recording import load

    run = load(tmp_path / "r.mcap")
    assert sorted(run.truth[-1].robots) == [4, 7, 9]
    rows = run.formations[0][1].teams[0]["rows"]
    assert rows[7] == (4, pytest.approx(0.5236), pytest.approx(1.5))
    bad = subprocess.run([sys.executable, "-m", "swarm.cli", "up", "--engine", "inproc",
                          "--formation", "tri.toml", "--n", "4", "--quiet"],
                         capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert bad.returncode == 2
    assert bad.stderr.strip() == "swarm up: error: --n: tri.toml has 3 rows, got --n 4"
    kids = child_args(argparse.Namespace(**vars(args), prefix="swarm", clock=None, seed=None,
                                         sensing=None, dt=None, robot=None, assign=None),
                      "tcp/127.0.0.1:7447")
    assert "--n" not in kids
    assert kids[kids.index("--formation") + 1] == str((Path.cwd() / "tri.toml").resolve())


def test_a_switch_parameter_takes_true_and_false(tmp_path):
    """The platform's switches (blind_contact, track_round) are true / false in a file, as
    docs/scenarios.md gives them; a number there is refused above."""
    on = sc.load(write(tmp_path, BASE + "[params]\nblind_contact = true\ntrack_round = false\n"))
    assert on.params == {"blind_contact": True, "track_round": False}
