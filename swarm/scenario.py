"""Scenario files (TOML; the files in scenarios/ are worked examples) -> validated frozen dataclasses.

Validated once, here, at the edge, before any process starts: every mistake raises
ScenarioError with one line naming the field in the file's own numbering, tables and list
entries counted from 1 (`team[1].start.layout: ...`, `obstacle[2].points: edges 1 and 3
cross`). Each field is checked where it is read; what depends on several fields (robots'
bodies on obstacles and on each other at the start, targets, the events in time order) is
checked at the end by `check_whole`, again after command-line overrides (`override`).
Processes receive the file path and load it themselves, so a robot on another host needs
only the same file.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swarm import formation as fm
from swarm import plugins, shapes
from swarm.bodies import BODIES, body, is_platform, platform_names
from swarm.errors import InputError
from swarm.params import STANDING, Params


class ScenarioError(InputError):
    pass


@dataclass(frozen=True)
class Start:
    layout: str = "line"  # "line", "column", "random", "poses"
    at: tuple[float, float] = (0.0, 0.0)
    heading: float = 0.0
    spacing: float = 1.0
    size: tuple[float, float] = (6.0, 6.0)
    poses: tuple[tuple[float, float, float], ...] = ()
    order: str | tuple[int, ...] = "robots"  # "robots", "slots" or ids, for line and column


@dataclass(frozen=True)
class Team:
    formation: fm.Formation
    robots: tuple[int, ...]
    target: tuple[float, float] | None
    start: Start


@dataclass(frozen=True)
class Event:
    t: float
    kill: int | None = None
    stop: int | None = None
    resume: int | None = None
    formation: Any = None  # a preset/generator name or inline rows
    team: int = 1
    target: tuple[float, float] | None = None
    # a kill whose body is then taken out of the arena, as the paper's simulated failures
    # seem to be (Fig. 28 shows no detour round the failed lead robot, which robot 6 of
    # S_hex1 drives straight at); a plain kill leaves the body where it stopped
    remove: int | None = None
    number: int = 0  # its place in the file, from 1 (events run sorted by t): for messages

    @property
    def action(self) -> str:
        for a in ("kill", "stop", "resume", "remove", "formation", "target"):
            if getattr(self, a) is not None:
                return a
        return "none"


@dataclass(frozen=True)
class TermSpec:
    """A `[[term]]`: a heading or speed term a plugin registers (docs/extending.md), with its
    own parameters, applied by the robots listed (all when None)."""

    name: str
    params: dict = field(default_factory=dict)
    robots: tuple[int, ...] | None = None
    number: int = 0  # its place in the file, from 1

    def applies_to(self, rid: int) -> bool:
        return self.robots is None or rid in self.robots


MAX_RADIO_DELAY = 5.0  # s: a follower keeps that long of its leader's broadcasts
MAX_TRACKER_LATENCY = 5.0  # s: the supervisor keeps that long of the world's truth


@dataclass(frozen=True)
class Radio:
    loss: float = 0.0  # probability that a pose broadcast is lost on a link
    delay: float = 0.0  # s, added to each broadcast on each link
    jitter: float = 0.0  # s: the delay is uniform in delay +- jitter (agents/cycle.latency)
    # sim-time windows [t0, t1) in which every broadcast on every link is lost (a radio
    # outage; `swarm chaos` draws them): a function of the tick, so a lockstep run repeats
    outages: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class Vision:
    # the camera's errors of Sect. 5.3 (world/sensors.py camera); off, it reads true
    # distances and bearings: how far the estimate carries without them
    noise: bool = True
    range: float | None = None  # m; None: the platform's (Body.camera_range)
    occluding_obstacles: bool = False  # True: obstacles hide robots too, not only robots


POSE_SOURCES = ("reported", "tracker")


@dataclass(frozen=True)
class Tracker:
    # an overhead tracker (swarm/supervisor/knowledge.py): the truth of `latency` s ago, each
    # coordinate with Gaussian noise of std `noise` (None: a thirtieth of the body's
    # diameter, Scenario.tracker_noise) and the heading with `heading_noise`
    noise: float | None = None  # m
    heading_noise: float = 0.02  # rad
    latency: float = 0.1  # s


@dataclass(frozen=True)
class Scenario:
    teams: tuple[Team, ...]
    duration: float | None = None
    dt: float = 0.02
    dt_jitter: tuple[float, float] | None = None
    clock: str = "lockstep"
    sensing: str = "radio"
    seed: int = 1
    robot: str = "paper-sim"
    obstacles: tuple[dict, ...] = ()
    events: tuple[Event, ...] = ()
    on_failure: str = "reassign"
    radio: Radio = field(default_factory=Radio)
    vision: Vision = field(default_factory=Vision)
    params: dict = field(default_factory=dict)
    # (scale error, heading bias rad/m) as written; None: the platform's (`drift`)
    odometry_drift: tuple[float, float] | None = None
    name: str = "scenario"
    # [arena] as read: ((width, height), centre, wall thickness); its four walls are the
    # last four of `obstacles`
    arena: tuple[tuple[float, float], tuple[float, float], float] | None = None
    source: str | None = None  # the file it was loaded from, to name in later errors
    # "auto": the supervisor matches followers to slots by where they stand (swarm/assign.py);
    # "fixed": the ids keep the rows as written
    assign: str = "auto"
    terms: tuple[TermSpec, ...] = ()  # extra heading / speed terms, in file order
    # what the supervisor plans from, as written; None: by the sensing (`poses_from`)
    pose_source: str | None = None
    tracker: Tracker = field(default_factory=Tracker)

    @property
    def drift(self) -> tuple[float, float]:
        """The odometry drift of the run: the scenario's, else the platform's wheels'."""
        if self.odometry_drift is not None:
            return self.odometry_drift
        return tuple(body(self.robot).odometry_drift)

    @property
    def poses_from(self) -> str:
        """Where the supervisor's poses come from: the scenario's `pose_source`, else the
        robots' broadcasts in radio mode and the overhead tracker in vision mode."""
        if self.pose_source is not None:
            return self.pose_source
        return "tracker" if self.sensing == "vision" else "reported"

    @property
    def camera_range(self) -> float:
        """How far the cameras see, m: `[vision] range`, else the platform's."""
        r = self.vision.range
        return body(self.robot).camera_range if r is None else r

    @property
    def tracker_noise(self) -> float:
        """The tracker's position noise, m: as written, else a thirtieth of the body."""
        t = self.tracker.noise
        return body(self.robot).diameter / 30 if t is None else t

    @property
    def robots(self) -> list[int]:
        return [r for t in self.teams for r in t.robots]

    def team_of(self, rid: int) -> int:
        for k, t in enumerate(self.teams):
            if rid in t.robots:
                return k
        raise ScenarioError(f"robot {rid} is in no team (robots: {self.robots})")

    def initial_poses(self) -> dict[int, tuple[float, float, float]]:
        """Every robot's start pose (a copy: the caller's to change)."""
        return dict(self._start)

    @functools.cached_property
    def _start(self) -> dict[int, tuple[float, float, float]]:
        # once per scenario: every robot of a run asks for it, and a layout costs O(N)
        out: dict[int, tuple[float, float, float]] = {}
        for k, t in enumerate(self.teams):
            out.update(_layout(t, np.random.default_rng([self.seed, 7919, k]),
                               body(self.robot).diameter, f"team[{k + 1}].start"))
        return out

    def obstacle_names(self) -> list[str]:
        """How errors name each of `obstacles`: as the file numbers them, or as a wall."""
        n = len(self.obstacles) - (4 if self.arena else 0)
        walls = ["arena (north wall)", "arena (south wall)", "arena (east wall)",
                 "arena (west wall)"]
        return [f"obstacle[{k}]" for k in range(1, n + 1)] + (walls if self.arena else [])

    def formation_teams(self) -> list[dict]:
        return [{"lead": t.formation.lead, "target": t.target, "rows": t.formation.to_wire_rows(),
                 "name": t.formation.name} for t in self.teams]


# --- layouts --------------------------------------------------------------------------------


def _ordered(t: Team) -> list[int]:
    o = t.start.order
    if o == "robots":
        return list(t.robots)
    if o == "slots":  # left to right across the heading, by each robot's slot
        slots = t.formation.slots()
        return sorted(t.robots, key=lambda i: -slots[i][1])
    return list(o)


def _layout(t: Team, rng: np.random.Generator, diameter: float, where: str) -> dict[int, tuple]:
    s = t.start
    ax, ay, h = s.at[0], s.at[1], s.heading
    c, si = math.cos(h), math.sin(h)
    ids = _ordered(t)
    n = len(ids)
    if s.layout == "poses":
        return {i: tuple(p) for i, p in zip(t.robots, s.poses, strict=True)}
    if s.layout == "line":  # side by side across the heading, the first on the left
        off = [((n - 1) / 2 - k) * s.spacing for k in range(n)]
        return {i: (ax - si * o, ay + c * o, h) for i, o in zip(ids, off, strict=True)}
    if s.layout == "column":
        return {i: (ax - c * k * s.spacing, ay - si * k * s.spacing, h) for k, i in enumerate(ids)}
    # random: uniform in the box, centres at least `spacing` apart (and never closer than two
    # diameters), headings within 45 deg of the given one
    pts: list[tuple[float, float]] = []
    gap = max(2 * diameter, s.spacing)
    for _ in range(100000):
        if len(pts) == n:
            break
        x = ax + rng.uniform(-s.size[0] / 2, s.size[0] / 2)
        y = ay + rng.uniform(-s.size[1] / 2, s.size[1] / 2)
        if all(math.hypot(x - px, y - py) >= gap for px, py in pts):
            pts.append((x, y))
    if len(pts) < n:
        raise ScenarioError(f"{where}.size: {n} robots {gap:g} m apart do not fit in a "
                            f"{s.size[0]:g} x {s.size[1]:g} m box")
    if s.order != "robots":
        # left to right across the heading, as the ids are ordered (by slot, or as listed)
        pts.sort(key=lambda p: -(-si * (p[0] - ax) + c * (p[1] - ay)))
    return {i: (x, y, h + rng.uniform(-math.pi / 4, math.pi / 4))
            for i, (x, y) in zip(ids, pts, strict=True)}


# --- loading --------------------------------------------------------------------------------

# Every top-level key the format knows. A new one: add it here, read it in `from_dict` (a
# `_Reader` names its errors), give `Scenario` a field, and check in `check_whole` whatever it
# must agree with elsewhere in the file.
_TOP = {"duration", "dt", "dt_jitter", "clock", "sensing", "seed", "robot", "team", "obstacle",
        "event", "on_failure", "radio", "vision", "params", "arena", "odometry_drift", "name", "assign",
        "term", "pose_source", "tracker"}
_LAYOUT_KEYS = {  # which [team.start] keys each layout reads; any other is a mistake
    "line": {"at", "heading", "spacing", "order"},
    "column": {"at", "heading", "spacing", "order"},
    "random": {"at", "heading", "spacing", "size", "order"},
    "poses": {"poses"},
}
MAX_DT = 1.0  # s: a cycle longer than this is no control loop
MAX_SEED = 2**63 - 1  # numpy's generators and the radio's hash take any int >= 0; msgpack int64
MAX_COORD = shapes.MAX_COORD
_TOUCH = 1e-9  # m: bodies this close count as touching, not overlapping (rounding of layouts)


class _Reader:
    """Typed access to one TOML table, with errors that name the field."""

    def __init__(self, d: Any, where: str, known: set[str]):
        if not isinstance(d, dict):
            raise ScenarioError(f"{where}: expected a table, got {_short(d)}")
        extra = sorted(set(d) - known)
        if extra:
            raise ScenarioError(f"{where}{'.' if where else ''}{extra[0]}: unknown key "
                                f"(known: {', '.join(sorted(known))})")
        self.d, self.where = d, where

    def name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def num(self, key: str, default=None, lo=None, positive=False, hi=None):
        if key not in self.d:
            return default
        return _number(self.d[key], self.name(key), lo, positive, hi)

    def integer(self, key: str, default=None, lo=None, hi=None):
        if key not in self.d:
            return default
        x = self.d[key]
        if isinstance(x, bool) or not isinstance(x, int):
            raise ScenarioError(f"{self.name(key)}: expected an integer, got {_short(x)}")
        if lo is not None and x < lo:
            raise ScenarioError(f"{self.name(key)}: must be >= {lo}, got {x}")
        if hi is not None and x > hi:
            raise ScenarioError(f"{self.name(key)}: must be <= {hi}, got {x}")
        return x

    def choice(self, key: str, options, default):
        x = self.d.get(key, default)
        if isinstance(x, bool) or x not in options:
            if x is None:
                raise ScenarioError(f"{self.name(key)}: missing (one of {', '.join(options)})")
            raise ScenarioError(f"{self.name(key)}: expected one of {', '.join(options)}, "
                                f"got {_short(x)}")
        return x

    def vec(self, key: str, n: int = 2, default=None, what: str = "[x, y]"):
        if key not in self.d:
            return default
        return _vec(self.d[key], self.name(key), n, what)

    def text(self, key: str, default: str) -> str:
        x = self.d.get(key, default)
        if not isinstance(x, str) or not x:
            raise ScenarioError(f"{self.name(key)}: expected a non-empty string, got {_short(x)}")
        return x


def _number(x: Any, name: str, lo=None, positive=False, hi=None) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        raise ScenarioError(f"{name}: expected a number, got {_short(x)}")
    if abs(x) > MAX_COORD:
        raise ScenarioError(f"{name}: at most {MAX_COORD:g} in magnitude, got {x!r}")
    if positive and not x > 0:
        raise ScenarioError(f"{name}: must be > 0, got {x!r}")
    if lo is not None and x < lo:
        raise ScenarioError(f"{name}: must be >= {lo:g}, got {x!r}")
    if hi is not None and x > hi:
        raise ScenarioError(f"{name}: must be <= {hi:g}, got {x!r}")
    return float(x)


def _vec(x: Any, name: str, n: int, what: str) -> tuple[float, ...]:
    if not isinstance(x, list) or len(x) != n:
        raise ScenarioError(f"{name}: expected {n} numbers {what}, got {_short(x)}")
    return tuple(_number(e, name) for e in x)


def _unprefixed(e: Exception) -> str:
    """A formation error's message without its own `formation: `, which the field names."""
    return str(e).removeprefix("formation: ")


def _short(x: Any) -> str:
    s = repr(x)
    return s if len(s) <= 60 else s[:57] + "..."


SHIPPED = Path(__file__).resolve().parent / "scenarios"  # the worked examples, in the package


def locate(path: str | Path) -> Path:
    """A scenario file by its path, or a shipped one by its name (`hexagon-random`, or
    `scenarios/hexagon-random.toml` as the docs write it) where no such file is here: an
    installed swarm runs the worked examples without a source checkout."""
    p = Path(path)
    if p.exists() or len(p.parts) > 2 or (len(p.parts) == 2 and p.parts[0] != "scenarios"):
        return p
    shipped = SHIPPED / (p.name if p.suffix == ".toml" else f"{p.name}.toml")
    return shipped if shipped.is_file() else p


def load(path: str | Path) -> Scenario:
    path = locate(path)
    data = load_data(path)
    try:
        return dataclasses.replace(from_dict(data, name=path.stem), source=str(path))
    except ScenarioError as e:
        raise ScenarioError(f"{path}: {e}") from None


def load_data(path: str | Path) -> dict:
    """A scenario file's TOML as read, not yet checked (`from_dict` checks it)."""
    path = locate(path)
    try:
        return tomllib.loads(path.read_text())
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read ({e.strerror})") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{path}: not valid TOML (not UTF-8 text)") from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: not valid TOML ({e})") from None


def from_dict(data: dict, name: str = "scenario") -> Scenario:
    r = _Reader(data, "", _TOP)
    robot = _platform(data.get("robot", "paper-sim"), "robot")
    dt = r.num("dt", 0.02, positive=True, hi=MAX_DT)
    duration = r.num("duration", None, positive=True)
    if duration is not None and duration < dt:
        raise ScenarioError(f"duration: shorter than one cycle (dt = {dt:g} s), got {duration:g}")
    jit = r.vec("dt_jitter", 2, None, "[min, max]")
    if jit is not None and not 0 < jit[0] <= jit[1] <= MAX_DT:
        raise ScenarioError(f"dt_jitter: expected [min, max] with 0 < min <= max <= {MAX_DT:g}, "
                            f"got {list(jit)}")
    teams_raw = data.get("team")
    if not isinstance(teams_raw, list) or not teams_raw:
        raise ScenarioError("team: at least one [[team]] is needed")
    teams = tuple(_team(t, k) for k, t in enumerate(teams_raw, 1))
    seen: set[int] = set()
    for k, t in enumerate(teams, 1):
        dup = seen & set(t.robots)
        if dup:
            raise ScenarioError(f"team[{k}].robots: robot {min(dup)} is in two teams")
        seen |= set(t.robots)
    obstacles = [_obstacle(o, k) for k, o in enumerate(_list(data, "obstacle"), 1)]
    arena = _arena(data["arena"]) if "arena" in data else None
    if arena:
        obstacles += _walls(*arena)
    events = tuple(_event(e, k, seen, len(teams)) for k, e in enumerate(_list(data, "event"), 1))
    terms = tuple(_term(d, k, seen) for k, d in enumerate(_list(data, "term"), 1))
    s = Scenario(
        teams=teams, duration=duration, dt=dt, dt_jitter=jit,
        clock=r.choice("clock", ["lockstep", "realtime"], "lockstep"),
        sensing=r.choice("sensing", ["radio", "vision"], "radio"),
        seed=r.integer("seed", 1, lo=0, hi=MAX_SEED), robot=robot,
        obstacles=tuple(obstacles), events=tuple(sorted(events, key=lambda e: e.t)),
        on_failure=r.choice("on_failure", ["keep", "reassign", "reshape"], "reassign"),
        radio=_radio(data.get("radio", {})), vision=_vision(data.get("vision", {})),
        params=_params(data.get("params", {})),
        odometry_drift=_drift(r), name=r.text("name", name), arena=arena,
        assign=r.choice("assign", ["auto", "fixed"], "auto"), terms=terms,
        pose_source=None if "pose_source" not in data else r.choice("pose_source",
                                                                    list(POSE_SOURCES), None),
        tracker=_tracker(data.get("tracker", {})),
    )
    _check_events(s, events)
    check_whole(s)
    return s


def _list(data: dict, key: str) -> list:
    x = data.get(key, [])
    if not isinstance(x, list):
        raise ScenarioError(f"{key}: expected [[{key}]] tables, got {_short(x)}")
    return x


def _team(d: Any, k: int) -> Team:
    where = f"team[{k}]"
    r = _Reader(d, where, {"formation", "robots", "target", "start", "scale"})
    robots = d.get("robots")
    if (not isinstance(robots, list) or not robots or
            any(isinstance(i, bool) or not isinstance(i, int) or i <= 0 for i in robots)):
        raise ScenarioError(f"{where}.robots: expected a list of positive robot ids, "
                            f"got {_short(robots)}")
    if len(set(robots)) != len(robots):
        dup = next(i for i in robots if robots.count(i) > 1)
        raise ScenarioError(f"{where}.robots: robot {dup} appears twice")
    if "formation" not in d:
        raise ScenarioError(f"{where}.formation: missing (a preset name or rows)")
    if not isinstance(d["formation"], str | list):
        raise ScenarioError(f"{where}.formation: a name or rows, got {_short(d['formation'])}")
    try:
        f = fm.resolve(d["formation"], robots, r.num("scale", 1.0, positive=True))
    except fm.FormationError as e:
        raise ScenarioError(f"{where}.formation: {_unprefixed(e)}") from None
    return Team(f, tuple(robots), r.vec("target"), _start(d.get("start", {}), where, robots))


def _start(d: Any, where: str, robots: list[int]) -> Start:
    where = f"{where}.start"
    r = _Reader(d, where, {"layout"} | set().union(*_LAYOUT_KEYS.values()))
    layout = r.choice("layout", list(_LAYOUT_KEYS), "line")
    unused = sorted(set(d) - {"layout"} - _LAYOUT_KEYS[layout])
    if unused:
        raise ScenarioError(f"{where}.{unused[0]}: not used by the {layout} layout (it reads "
                            f"{', '.join(sorted(_LAYOUT_KEYS[layout]))})")
    poses: tuple = ()
    if layout == "poses":
        raw = d.get("poses")
        if not isinstance(raw, list) or len(raw) != len(robots):
            raise ScenarioError(f"{where}.poses: expected {len(robots)} [x, y, phi] entries, "
                                f"one per robot, got {_short(raw)}")
        poses = tuple(_vec(p, f"{where}.poses[{i}]", 3, "[x, y, phi]")
                      for i, p in enumerate(raw, 1))
    order = d.get("order", "robots")
    if isinstance(order, list):
        if (any(isinstance(i, bool) or not isinstance(i, int) for i in order)
                or sorted(order) != sorted(robots)):
            raise ScenarioError(f"{where}.order: must list each of the team's robots once, "
                                f"got {_short(order)}")
        order = tuple(order)
    elif order not in ("robots", "slots"):
        raise ScenarioError(f"{where}.order: expected robots, slots or a list of ids, "
                            f"got {_short(order)}")
    size = r.vec("size", 2, (6.0, 6.0), "[width, height]")
    if not min(size) > 0:
        raise ScenarioError(f"{where}.size: both sides must be > 0, got {list(size)}")
    return Start(layout, r.vec("at", 2, (0.0, 0.0)), r.num("heading", 0.0),
                 r.num("spacing", 1.0, positive=True), size, poses, order)


def _obstacle(d: Any, k: int) -> dict:
    try:
        return shapes.check_obstacle(d, f"obstacle[{k}]")
    except shapes.ShapeError as e:
        raise ScenarioError(str(e)) from None


def _arena(d: Any) -> tuple:
    r = _Reader(d, "arena", {"size", "center", "thickness"})
    if "size" not in d:
        raise ScenarioError("arena.size: missing ([width, height] in m)")
    w, h = r.vec("size", 2, None, "[width, height]")
    if not (w > 0 and h > 0):
        raise ScenarioError(f"arena.size: both sides must be > 0, got {[w, h]}")
    return (w, h), r.vec("center", 2, (0.0, 0.0)), r.num("thickness", 0.1, positive=True)


def _walls(size, center, th) -> list[dict]:
    (w, h), (cx, cy) = size, center
    walls = [((cx, cy + (h + th) / 2), (w + 2 * th, th)), ((cx, cy - (h + th) / 2), (w + 2 * th, th)),
             ((cx + (w + th) / 2, cy), (th, h)), ((cx - (w + th) / 2, cy), (th, h))]
    return [{"kind": "rect", "center": c, "size": s, "angle": 0.0, "velocity": (0.0, 0.0)}
            for c, s in walls]


_ACTIONS = ("kill", "stop", "resume", "remove", "formation", "target")


def _event(d: Any, k: int, robots: set[int], nteams: int) -> Event:
    where = f"event[{k}]"
    r = _Reader(d, where, {"t", "team", *_ACTIONS})
    if "t" not in d:
        raise ScenarioError(f"{where}.t: missing (the simulated time of the event)")
    acts = [a for a in _ACTIONS if a in d]
    if len(acts) != 1:
        raise ScenarioError(f"{where}: exactly one of {', '.join(_ACTIONS)}, got "
                            f"{', '.join(acts) or 'none'}")
    ids = {a: r.integer(a) for a in ("kill", "stop", "resume", "remove")}
    for a, i in ids.items():
        if i is not None and i not in robots:
            raise ScenarioError(f"{where}.{a}: robot {i} is not in any team")
    if "team" in d and acts[0] not in ("formation", "target"):
        raise ScenarioError(f"{where}.team: only for a formation or target event (robot "
                            "events name the robot)")
    team = r.integer("team", 1)
    if not 1 <= team <= nteams:
        raise ScenarioError(f"{where}.team: expected 1 to {nteams} (the [[team]] tables), "
                            f"got {team}")
    form = d.get("formation")
    if form is not None and not isinstance(form, str | list):
        raise ScenarioError(f"{where}.formation: a name or rows, got {_short(form)}")
    return Event(r.num("t", lo=0.0), ids["kill"], ids["stop"], ids["resume"], form, team,
                 r.vec("target"), ids["remove"], k)


def _platform(x: Any, name: str) -> str:
    """A platform name: built in, or a plugin's."""
    if isinstance(x, str) and x in BODIES:
        return x
    try:
        if isinstance(x, str) and x and is_platform(x):
            return x
        known = platform_names()
    except plugins.PluginError as e:
        raise ScenarioError(f"{name}: {e}") from None
    raise ScenarioError(f"{name}: expected one of {', '.join(known)}, got {_short(x)}")


def _term(d: Any, k: int, robots: set[int]) -> TermSpec:
    """A `[[term]]`, made once here so that a bad name or parameter is found before any
    process starts; each robot makes its own from the same table."""
    where = f"term[{k}]"
    r = _Reader(d, where, {"name", "params", "robots"})
    if "name" not in d:
        raise ScenarioError(f"{where}.name: missing (a term that a plugin registers)")
    name = r.text("name", "")
    ids = d.get("robots")
    if ids is not None:
        if (not isinstance(ids, list) or not ids
                or any(isinstance(i, bool) or not isinstance(i, int) for i in ids)):
            raise ScenarioError(f"{where}.robots: expected a list of robot ids, got {_short(ids)}")
        stray = sorted(set(ids) - robots)
        if stray:
            raise ScenarioError(f"{where}.robots: robot {stray[0]} is not in any team")
        ids = tuple(ids)
    params = d.get("params", {})
    if not isinstance(params, dict):
        raise ScenarioError(f"{where}.params: expected a table, got {_short(params)}")
    try:
        plugins.make_term(name, params)
    except plugins.TermParamError as e:
        raise ScenarioError(f"{where}.params.{e}") from None
    except plugins.PluginError as e:
        raise ScenarioError(f"{where}.name: {e}") from None
    except Exception as e:  # noqa: BLE001 - the term's own check of its values, on one line
        text = " ".join(str(e).split()) if isinstance(e, ValueError) else plugins.describe_error(e)
        key = text.partition(":")[0]
        raise ScenarioError(f"{where}.params.{text}" if key in params else
                            f"{where}.params: term {name!r}: {text}") from None
    return TermSpec(name, dict(params), ids, k)


def _radio(d: Any) -> Radio:
    r = _Reader(d, "radio", {"loss", "delay", "jitter", "outages"})
    loss = r.num("loss", 0.0, lo=0.0, hi=1.0)
    delay, jitter = r.num("delay", 0.0, lo=0.0), r.num("jitter", 0.0, lo=0.0)
    if delay + jitter > MAX_RADIO_DELAY:
        raise ScenarioError(f"radio.delay: delay + jitter at most {MAX_RADIO_DELAY:g} s, "
                            f"got {delay + jitter:g}")
    return Radio(loss, delay, jitter, outages(d.get("outages", []), "radio.outages"))


def outages(spec: Any, where: str) -> tuple[tuple[float, float], ...]:
    """Radio outage windows: [[t0, t1], ...] (TOML) or "t0-t1,t0-t1" (--radio-outages),
    each 0 <= t0 < t1, in sim seconds."""
    if isinstance(spec, str):
        try:
            spec = [[float(x) for x in part.split("-")] for part in spec.split(",") if part]
        except ValueError:
            raise ScenarioError(f"{where}: expected T0-T1,T0-T1 in seconds, got {_short(spec)}"
                                ) from None
    if not isinstance(spec, list):
        raise ScenarioError(f"{where}: expected a list of [t0, t1], got {_short(spec)}")
    out = []
    for k, w in enumerate(spec):
        if (not isinstance(w, list | tuple) or len(w) != 2
                or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in w)):
            raise ScenarioError(f"{where}[{k}]: expected [t0, t1], got {_short(w)}")
        t0, t1 = float(w[0]), float(w[1])
        if not (math.isfinite(t0) and math.isfinite(t1) and 0 <= t0 < t1):
            raise ScenarioError(f"{where}[{k}]: expected 0 <= t0 < t1, got {_short(w)}")
        out.append((t0, t1))
    return tuple(sorted(out))


def _vision(d: Any) -> Vision:
    _Reader(d, "vision", {"noise", "range", "occluding_obstacles"})  # a table, these keys
    flags = {}
    for key, default in (("noise", True), ("occluding_obstacles", False)):
        flags[key] = d.get(key, default)
        if not isinstance(flags[key], bool):
            raise ScenarioError(f"vision.{key}: expected true or false, got {_short(flags[key])}")
    rng = d.get("range")
    if rng is not None and (isinstance(rng, bool) or not isinstance(rng, (int, float))
                            or not math.isfinite(rng) or rng <= 0):
        raise ScenarioError(f"vision.range: expected metres above 0, got {_short(rng)}")
    return Vision(flags["noise"], None if rng is None else float(rng),
                  flags["occluding_obstacles"])


def _tracker(d: Any) -> Tracker:
    r = _Reader(d, "tracker", {"noise", "heading_noise", "latency"})
    latency = r.num("latency", Tracker.latency, lo=0.0)
    if latency > MAX_TRACKER_LATENCY:
        raise ScenarioError(f"tracker.latency: at most {MAX_TRACKER_LATENCY:g} s, got {latency:g}")
    return Tracker(r.num("noise", None, lo=0.0), r.num("heading_noise", Tracker.heading_noise,
                                                        lo=0.0), latency)


def _drift(r: _Reader) -> tuple[float, float] | None:
    if "odometry_drift" not in r.d:
        return None  # the platform's
    scale_err, bias = r.vec("odometry_drift", 2, None, "[scale error, rad per m]")
    if not -1 < scale_err < 1:
        raise ScenarioError(f"odometry_drift: the scale error must be in (-1, 1), got {scale_err:g}")
    return scale_err, bias


# the range of each behaviour parameter (swarm/params.py); one not listed: any finite number
_POSITIVE = ("beta1", "beta2", "lambda_col", "lambda_lin", "lambda_obl", "t_delta", "alpha_obs",
             "alpha_col", "alpha_lin", "alpha_obl", "mu", "k_v", "t2c_obs", "v_cruise", "v_max",
             "lambda_tar", "leader_timeout", "v_stand", "v_approach", "slot_align",
             "vision_v_noise", "vision_v_heading", "vision_tau_min", "vision_tau_max",
             "vision_hold", "vision_tau_h")
_NON_NEGATIVE = ("q_stoch", "q_wander", "v_reverse_max", "slot_reverse", "reverse_near",
                 "arrival_radius", "lead_hold", "gap_width", "guard_ahead", "round_after")
_UNIT = ("track",)  # in [0, 1]


def _params(p: Any) -> dict:
    from dataclasses import fields

    if not isinstance(p, dict):
        raise ScenarioError(f"params: expected a table, got {_short(p)}")
    known = {f.name for f in fields(Params)}
    switches = {f.name for f in fields(Params) if f.type in ("bool", bool)}
    for k, v in p.items():
        name = f"params.{k}"
        if k not in known:
            raise ScenarioError(f"{name}: unknown parameter (known: {', '.join(sorted(known))})")
        if k == "line_rule":
            if v not in ("paper", "invariant"):
                raise ScenarioError(f"{name}: expected paper or invariant, got {_short(v)}")
        elif k == "standing":
            if v not in STANDING:
                raise ScenarioError(f"{name}: expected one of {', '.join(STANDING)}, got {_short(v)}")
        elif k in switches:
            if not isinstance(v, bool):
                raise ScenarioError(f"{name}: expected true or false, got {_short(v)}")
        elif k in ("v_reverse_max", "reverse_near", "round_after") and v == math.inf:
            pass  # no limit, as the paper's eq. (4); round_after: it stands for good
        elif k in _UNIT:
            if not 0 <= _number(v, name) <= 1:
                raise ScenarioError(f"{name}: must be in [0, 1], got {v!r}")
        elif k == "gamma":
            if not 0 < _number(v, name) < math.pi:
                raise ScenarioError(f"{name}: must be in (0, pi) rad, got {v!r}")
        else:
            _number(v, name, lo=0.0 if k in _NON_NEGATIVE else None, positive=k in _POSITIVE)
    return dict(p)


def default(n: int = 6, formation: str = "hexagon", duration: float | None = None,
            **overrides) -> Scenario:
    """What `swarm up --n N --formation NAME` runs: a line start matched to the slots, 1 m
    apart, a target straight ahead beyond where the lead robot gets in the run, no obstacles.
    The start is matched to the slots by construction (order = slots), so the ids stay as
    written (`--assign auto` matches them again by travel: for the hexagon that swaps robots 2
    and 4 and forms later, 20.1 s against 17.8 s)."""
    data = default_data(n, formation, duration, **overrides)
    path = formation_file(formation)
    name = f"{path.stem if path else formation}-{len(data['team'][0]['robots'])}"
    return from_dict(data, name=name)


def formation_file(formation: str) -> Path | None:
    """The formation file `--formation` names (TOML with rows, as `swarm formation set`
    takes), or None for a preset or generator name."""
    return Path(formation) if formation.endswith(".toml") else None


def default_data(n: int | None = 6, formation: str = "hexagon", duration: float | None = None,
                 **overrides) -> dict:
    """`default`'s scenario as the TOML data a file would hold. `formation` may be a
    formation file; n None: as many robots as it has rows (6 for a name)."""
    reach = 0.4 * (duration or 250.0) * 1.2 + 5.0
    spec: str | list = formation
    path = formation_file(formation)
    if path is not None:
        f = fm.load_file(path)
        if n is not None and n != len(f.rows):
            raise ScenarioError(f"--n: {path} has {len(f.rows)} rows, got --n {n}")
        spec, robots = [[r.leader, r.dpsi, r.l] for r in f.rows.values()], list(f.rows)
    else:
        robots = list(range(1, (6 if n is None else n) + 1))
    data = {"assign": "fixed", "team": [{"formation": spec, "robots": robots,
                      "target": [round(reach, 1), 0.0],
                      "start": {"layout": "line", "spacing": 1.0, "order": "slots"}}]}
    if duration is not None:
        data["duration"] = duration
    data.update({k: v for k, v in overrides.items() if v is not None})
    return data


# --- one field of the data set from outside (`swarm sweep --set KEY=V`) ----------------------

_STEP = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")
_TABLES = {"team": "[[team]]", "obstacle": "[[obstacle]]", "event": "[[event]]"}


def with_field(data: dict, key: str, value: Any) -> dict:
    """A copy of scenario data with the field `key` set: `params.t_delta`, `duration`,
    `team[1].start.spacing` (lists of tables counted from 1, as errors name them). Only the
    path is checked here (ScenarioError naming it); `from_dict` then checks the value."""
    out = copy.deepcopy(data)
    steps = key.split(".")
    node: Any = out
    where = ""
    for k, step in enumerate(steps):
        m_ = _STEP.match(step)
        if not m_:
            raise ScenarioError(f"{key}: not a field name (like params.t_delta or "
                                f"team[1].start.spacing)")
        name, index = m_.group(1), m_.group(2)
        last = k == len(steps) - 1
        if not isinstance(node, dict):
            raise ScenarioError(f"{key}: {where} is not a table")
        where = f"{where}.{name}" if where else name
        if index is not None:
            items = node.get(name)
            if not isinstance(items, list) or not 1 <= int(index) <= len(items):
                have = len(items) if isinstance(items, list) else 0
                raise ScenarioError(f"{key}: no {name}[{index}], the scenario has {have} "
                                    f"{_TABLES.get(name, name)}")
            if last:
                items[int(index) - 1] = value
            else:
                node = items[int(index) - 1]
            where += f"[{index}]"
        elif last:
            node[name] = value
        else:
            node = node.setdefault(name, {})
    return out


def to_toml(data: dict) -> str:
    """Scenario data as a TOML file `load` reads back the same (tables inline)."""
    return "".join(f"{_toml_key(k)} = {_toml_value(v)}\n" for k, v in data.items())


def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")) if not math.isfinite(v) \
            else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise ScenarioError(f"cannot write {type(v).__name__} {_short(v)} as TOML")


# --- what depends on several fields ----------------------------------------------------------


def _check_events(s: Scenario, events: tuple[Event, ...]) -> None:
    """Events against the run, in time order as the supervisor applies them: within the
    duration, never naming a robot an earlier event killed, formations that the supervisor
    can put on the team then (its robots still alive)."""
    by_number = sorted(events, key=lambda e: (e.t, e.number))
    design = [t.formation for t in s.teams]
    dead: dict[int, Event] = {}
    for e in by_number:
        where = f"event[{e.number}]"
        if s.duration is not None and e.t > s.duration:
            raise ScenarioError(f"{where}.t: {e.t:g} s is after the end of the run "
                                f"(duration {s.duration:g} s)")
        rid = getattr(e, e.action) if e.action in ("kill", "stop", "resume", "remove") else None
        if rid is not None:
            if rid in dead:
                was = dead[rid]
                raise ScenarioError(f"{where}.{e.action}: robot {rid} is gone by then "
                                    f"(event[{was.number}], {was.action} at t = {was.t:g} s)")
            if e.action in ("kill", "remove"):
                dead[rid] = e
        elif e.action == "formation":
            design[e.team - 1] = _event_formation(e, design, set(dead), f"{where}.formation")


def _event_formation(e: Event, design: list, dead: set[int], where: str) -> fm.Formation:
    """The formation the supervisor would make of the event's spec
    (swarm/supervisor/authority.py, Authority.set_formation)."""
    k, spec = e.team - 1, e.formation
    team_ids = sorted(design[k].rows)
    alive = sorted(set(team_ids) - dead) or team_ids
    try:
        if isinstance(spec, str) and spec in fm.PRESETS:
            f = fm.preset(spec)
            if not set(f.rows) <= set(team_ids):
                if len(f.rows) > len(alive):
                    raise ScenarioError(f"{where}: {spec!r} needs {len(f.rows)} robots, team "
                                        f"{e.team} has {len(alive)} then")
                f = f.renumbered(alive[:len(f.rows)])
        elif isinstance(spec, str) and fm.is_generator(spec.partition("-")[0]):
            f = fm.resolve(spec, None if "-" in spec else alive)
            if "-" in spec and len(f.rows) <= len(alive):
                f = f.renumbered(alive[:len(f.rows)])
        elif isinstance(spec, str):
            f = fm.load_spec(spec)
        else:
            f = fm.from_rows(spec)
    except fm.FormationError as err:
        raise ScenarioError(f"{where}: {_unprefixed(err)}") from None
    others = {r for j, d in enumerate(design) if j != k for r in d.rows}
    if set(f.rows) & others:
        raise ScenarioError(f"{where}: robot {min(set(f.rows) & others)} is in another team")
    if set(f.rows) - set(team_ids):
        raise ScenarioError(f"{where}: robot {min(set(f.rows) - set(team_ids))} is not in "
                            f"team {e.team}")
    return f


def check_whole(s: Scenario) -> None:
    """What no single field tells: the robots' bodies at the start (drawn with the seed for
    a random layout) clear of every obstacle, as moving ones are at t = 0, inside the arena
    and clear of each other; each target (of a team or an event) a place a body can reach,
    clear of the obstacles that do not move and inside the arena; a pose source the sensing
    can feed."""
    if s.pose_source == "reported" and s.sensing == "vision":
        raise ScenarioError("pose_source: reported needs the robots' pose broadcasts, and in "
                            "vision mode they broadcast none (tracker plans from an overhead "
                            "tracker)")
    rad = body(s.robot).radius
    poses = s.initial_poses()
    names = s.obstacle_names()
    solids = list(zip(s.obstacles, names, strict=True))
    if s.arena:
        solids = solids[:-4]  # the walls: `_inside_arena` says it better
    for k, t in enumerate(s.teams, 1):
        how = f" (random layout, seed {s.seed})" if t.start.layout == "random" else ""
        for rid in t.robots:
            x, y = poses[rid][:2]
            if not _inside_arena(s, x, y, rad):
                raise ScenarioError(f"team[{k}].start: robot {rid} at ({x:.2f}, {y:.2f}) is "
                                    f"not inside the arena{_arena_text(s)}{how}")
            for o, name in solids:
                if shapes.disc_gap(o, (x, y), rad) < -_TOUCH:
                    raise ScenarioError(f"{name}: overlaps robot {rid} at its start "
                                        f"({x:.2f}, {y:.2f}), team[{k}].start{how}")
    _check_apart(s, poses)
    still = [(o, n) for o, n in solids if o["velocity"] == (0.0, 0.0)]
    goals = [(f"team[{k}].target", t.target) for k, t in enumerate(s.teams, 1)]
    goals += [(f"event[{e.number}].target", e.target) for e in s.events]
    for where, p in goals:
        if p is None:
            continue
        if not _inside_arena(s, p[0], p[1], rad):
            raise ScenarioError(f"{where}: ({p[0]:g}, {p[1]:g}) is not inside the arena"
                                f"{_arena_text(s)} for a {body(s.robot).diameter:g} m body")
        for o, name in still:
            if shapes.disc_gap(o, p, rad) < -_TOUCH:
                raise ScenarioError(f"{where}: a robot at ({p[0]:g}, {p[1]:g}) would overlap "
                                    f"{name}")


def _inside_arena(s: Scenario, x: float, y: float, rad: float) -> bool:
    if not s.arena:
        return True
    (w, h), (cx, cy), _ = s.arena
    return abs(x - cx) <= w / 2 - rad + _TOUCH and abs(y - cy) <= h / 2 - rad + _TOUCH


def _arena_text(s: Scenario) -> str:
    (w, h), (cx, cy), _ = s.arena
    return f" ({w:g} x {h:g} m at ({cx:g}, {cy:g}))"


def _check_apart(s: Scenario, poses: dict) -> None:
    """No two bodies overlap at the start; the error names what placed the second one."""
    bd = body(s.robot)
    ids = s.robots
    p = np.array([poses[i][:2] for i in ids], float)
    d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
    close = np.triu(d < bd.diameter - _TOUCH, k=1)
    if not close.any():
        return
    a, b = (ids[int(v)] for v in np.argwhere(close)[0])
    ka, kb = s.team_of(a) + 1, s.team_of(b) + 1
    apart = (f"{float(d[ids.index(a), ids.index(b)]):.3f} m apart, a {bd.name} body is "
             f"{bd.diameter:g} m wide")
    if ka != kb:
        raise ScenarioError(f"team[{kb}].start: robot {b} overlaps robot {a} of team[{ka}] at "
                            f"the start ({apart})")
    start = s.teams[kb - 1].start
    field_ = {"line": "spacing", "column": "spacing", "random": "spacing",
              "poses": f"poses[{s.teams[kb - 1].robots.index(b) + 1}]"}[start.layout]
    raise ScenarioError(f"team[{kb}].start.{field_}: robots {a} and {b} overlap at the start "
                        f"({apart})")


def override(s: Scenario, **changes) -> Scenario:
    """`s` with command-line values put in (clock, seed, sensing, dt, robot, duration, assign),
    each checked as in a file and named as its option, then `check_whole` again: another
    seed draws other random starts, another platform has another body."""
    known = {"clock", "seed", "sensing", "dt", "robot", "duration", "assign", "radio_outages"}
    extra = sorted(set(changes) - known)
    if extra:
        raise ScenarioError(f"--{extra[0]}: not a scenario option")
    r = _Reader({f"--{k}": v for k, v in changes.items()}, "", {f"--{k}" for k in known})
    checked = {
        "clock": lambda: r.choice("--clock", ["lockstep", "realtime"], None),
        "sensing": lambda: r.choice("--sensing", ["radio", "vision"], None),
        "seed": lambda: r.integer("--seed", lo=0, hi=MAX_SEED),
        "dt": lambda: r.num("--dt", positive=True, hi=MAX_DT),
        "robot": lambda: _platform(changes["robot"], "--robot"),
        "duration": lambda: r.num("--duration", positive=True),
        "assign": lambda: r.choice("--assign", ["auto", "fixed"], None),
        "radio_outages": lambda: dataclasses.replace(
            s.radio, outages=outages(changes["radio_outages"], "--radio-outages")),
    }
    out = dataclasses.replace(s, **{("radio" if k == "radio_outages" else k): checked[k]()
                                     for k in changes})
    try:
        check_whole(out)
    except ScenarioError as e:
        raise ScenarioError(f"{s.source}: {e}" if s.source else str(e)) from None
    return out


MAX_ROBOTS = 500  # --n, a process per robot
MAX_ROBOTS_INPROC = 2000  # --n with --engine inproc


def from_args(args) -> Scenario:
    """The scenario every process of a run builds the same way from the same arguments."""
    if getattr(args, "scenario", None):
        if getattr(args, "n", None) or getattr(args, "formation", None):
            raise InputError("--scenario: give either a scenario file or --n/--formation")
        s = load(args.scenario)
    else:
        n = getattr(args, "n", None)
        formation = getattr(args, "formation", None) or "hexagon"
        if n is None and formation_file(formation) is None:
            n = 6
        # a process each for at most 500; the one-process engine holds more
        top = MAX_ROBOTS_INPROC if getattr(args, "engine", None) == "inproc" else MAX_ROBOTS
        if n is not None and (n < 1 or n > top):
            more = (f" (up to {MAX_ROBOTS_INPROC} with --engine inproc)"
                    if top == MAX_ROBOTS and hasattr(args, "engine") else "")
            raise InputError(f"--n: between 1 and {top} robots, got {n}{more}")
        s = default(n, getattr(args, "formation", None) or "hexagon",
                       getattr(args, "duration", None))
    changes = {k: getattr(args, k) for k in ("clock", "seed", "sensing", "dt", "robot", "assign",
                                             "radio_outages")
               if getattr(args, k, None) is not None}
    if getattr(args, "duration", None) is not None:
        changes["duration"] = args.duration
    if "dt" in changes and not changes["dt"] > 0:
        raise InputError("--dt: must be > 0")
    return override(s, **changes) if changes else s  # checked again: seed, body change starts
