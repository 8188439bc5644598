"""Scenario files (TOML, DESIGN.md) -> validated frozen dataclasses.

Validated once, here, at the edge: every mistake raises ScenarioError naming the field
(`team[1].start.layout: ...`). Processes receive the file path and load it themselves, so a
robot on another host needs only the same file.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swarm import formation as fm
from swarm.bodies import BODIES
from swarm.errors import InputError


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

    @property
    def action(self) -> str:
        for a in ("kill", "stop", "resume", "remove", "formation", "target"):
            if getattr(self, a) is not None:
                return a
        return "none"


MAX_RADIO_DELAY = 5.0  # s: a follower keeps that long of its leader's broadcasts


@dataclass(frozen=True)
class Radio:
    loss: float = 0.0  # probability that a pose broadcast is lost on a link
    delay: float = 0.0  # s, added to each broadcast on each link
    jitter: float = 0.0  # s: the delay is uniform in delay +- jitter (agents/cycle.latency)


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
    params: dict = field(default_factory=dict)
    odometry_drift: tuple[float, float] = (0.0, 0.0)  # (scale error, heading bias rad/m)
    name: str = "scenario"

    @property
    def robots(self) -> list[int]:
        return [r for t in self.teams for r in t.robots]

    def team_of(self, rid: int) -> int:
        for k, t in enumerate(self.teams):
            if rid in t.robots:
                return k
        raise ScenarioError(f"robot {rid} is in no team (robots: {self.robots})")

    def initial_poses(self) -> dict[int, tuple[float, float, float]]:
        out: dict[int, tuple[float, float, float]] = {}
        for k, t in enumerate(self.teams):
            out.update(_layout(t, np.random.default_rng([self.seed, 7919, k]),
                               BODIES[self.robot].diameter))
        return out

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


def _layout(t: Team, rng: np.random.Generator, diameter: float) -> dict[int, tuple]:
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
    for _ in range(100000):
        if len(pts) == n:
            break
        x = ax + rng.uniform(-s.size[0] / 2, s.size[0] / 2)
        y = ay + rng.uniform(-s.size[1] / 2, s.size[1] / 2)
        gap = max(2 * diameter, s.spacing)
        if all(math.hypot(x - px, y - py) >= gap for px, py in pts):
            pts.append((x, y))
    if len(pts) < n:
        raise ScenarioError(f"start.size: {n} robots do not fit in a {s.size} box")
    if s.order != "robots":
        # left to right across the heading, as the ids are ordered (by slot, or as listed)
        pts.sort(key=lambda p: -(-si * (p[0] - ax) + c * (p[1] - ay)))
    return {i: (x, y, h + rng.uniform(-math.pi / 4, math.pi / 4))
            for i, (x, y) in zip(ids, pts, strict=True)}


# --- loading --------------------------------------------------------------------------------

_TOP = {"duration", "dt", "dt_jitter", "clock", "sensing", "seed", "robot", "team", "obstacle",
        "event", "on_failure", "radio", "params", "arena", "odometry_drift", "name"}


class _Reader:
    """Typed access to one TOML table, with errors that name the field."""

    def __init__(self, d: Any, where: str, known: set[str]):
        if not isinstance(d, dict):
            raise ScenarioError(f"{where}: expected a table")
        extra = sorted(set(d) - known)
        if extra:
            raise ScenarioError(f"{where}{'.' if where else ''}{extra[0]}: unknown key "
                                f"(known: {', '.join(sorted(known))})")
        self.d, self.where = d, where

    def name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def num(self, key: str, default=None, lo=None, positive=False):
        if key not in self.d:
            return default
        x = self.d[key]
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise ScenarioError(f"{self.name(key)}: expected a number, got {x!r}")
        if positive and not x > 0:
            raise ScenarioError(f"{self.name(key)}: must be > 0, got {x!r}")
        if lo is not None and x < lo:
            raise ScenarioError(f"{self.name(key)}: must be >= {lo}, got {x!r}")
        return float(x)

    def integer(self, key: str, default=None):
        if key not in self.d:
            return default
        x = self.d[key]
        if isinstance(x, bool) or not isinstance(x, int):
            raise ScenarioError(f"{self.name(key)}: expected an integer, got {x!r}")
        return x

    def choice(self, key: str, options, default):
        x = self.d.get(key, default)
        if x not in options:
            raise ScenarioError(f"{self.name(key)}: expected one of {', '.join(options)}, got {x!r}")
        return x

    def vec(self, key: str, n: int = 2, default=None):
        if key not in self.d:
            return default
        x = self.d[key]
        if (not isinstance(x, list) or len(x) != n or
                any(isinstance(e, bool) or not isinstance(e, int | float) or not math.isfinite(e)
                    for e in x)):
            raise ScenarioError(f"{self.name(key)}: expected {n} numbers, got {x!r}")
        return tuple(float(e) for e in x)


def load(path: str | Path) -> Scenario:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read ({e.strerror})") from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: not valid TOML ({e})") from None
    try:
        return from_dict(data, name=path.stem)
    except ScenarioError as e:
        raise ScenarioError(f"{path}: {e}") from None


def from_dict(data: dict, name: str = "scenario") -> Scenario:
    r = _Reader(data, "", _TOP)
    robot = r.choice("robot", list(BODIES), "paper-sim")
    teams_raw = data.get("team")
    if not isinstance(teams_raw, list) or not teams_raw:
        raise ScenarioError("team: at least one [[team]] is needed")
    teams = tuple(_team(t, k + 1) for k, t in enumerate(teams_raw))
    seen: set[int] = set()
    for k, t in enumerate(teams):
        dup = seen & set(t.robots)
        if dup:
            raise ScenarioError(f"team[{k + 1}].robots: robot {min(dup)} is in two teams")
        seen |= set(t.robots)
    obstacles = [_obstacle(o, k + 1) for k, o in enumerate(_list(data, "obstacle"))]
    if "arena" in data:
        obstacles += _walls(data["arena"])
    events = tuple(sorted((_event(e, k + 1, seen, len(teams)) for k, e in
                           enumerate(_list(data, "event"))), key=lambda e: e.t))
    dt = r.num("dt", 0.02, positive=True)
    jit = r.vec("dt_jitter")
    if jit is not None and not 0 < jit[0] <= jit[1]:
        raise ScenarioError(f"dt_jitter: expected [min, max] with 0 < min <= max, got {list(jit)}")
    radio = _Reader(data.get("radio", {}), "radio", {"loss", "delay", "jitter"})
    loss = radio.num("loss", 0.0, lo=0.0)
    if loss > 1:
        raise ScenarioError(f"radio.loss: a probability in [0, 1], got {loss}")
    delay, jitter = radio.num("delay", 0.0, lo=0.0), radio.num("jitter", 0.0, lo=0.0)
    if delay + jitter > MAX_RADIO_DELAY:
        raise ScenarioError(f"radio.delay: delay + jitter at most {MAX_RADIO_DELAY:g} s, "
                            f"got {delay + jitter:g}")
    params = data.get("params", {})
    _check_params(params)
    seed = r.integer("seed", 1)
    return Scenario(
        teams=teams, duration=r.num("duration", None, positive=True), dt=dt, dt_jitter=jit,
        clock=r.choice("clock", ["lockstep", "realtime"], "lockstep"),
        sensing=r.choice("sensing", ["radio", "vision"], "radio"), seed=seed, robot=robot,
        obstacles=tuple(obstacles), events=events,
        on_failure=r.choice("on_failure", ["keep", "reassign", "reshape"], "reassign"),
        radio=Radio(loss, delay, jitter),
        params=dict(params), odometry_drift=r.vec("odometry_drift", 2, (0.0, 0.0)),
        name=str(data.get("name", name)),
    )


def _list(data: dict, key: str) -> list:
    x = data.get(key, [])
    if not isinstance(x, list):
        raise ScenarioError(f"{key}: expected [[{key}]] tables")
    return x


def _team(d: Any, k: int) -> Team:
    where = f"team[{k}]"
    r = _Reader(d, where, {"formation", "robots", "target", "start", "scale"})
    robots = d.get("robots")
    if (not isinstance(robots, list) or not robots or
            any(isinstance(i, bool) or not isinstance(i, int) or i <= 0 for i in robots)):
        raise ScenarioError(f"{where}.robots: expected a list of positive robot ids, got {robots!r}")
    if len(set(robots)) != len(robots):
        raise ScenarioError(f"{where}.robots: an id appears twice")
    if "formation" not in d:
        raise ScenarioError(f"{where}.formation: missing (a preset name or rows)")
    try:
        f = fm.resolve(d["formation"], robots, r.num("scale", 1.0, positive=True))
    except fm.FormationError as e:
        raise ScenarioError(f"{where}.formation: {e}") from None
    return Team(f, tuple(robots), r.vec("target"), _start(d.get("start", {}), where, robots))


def _start(d: Any, where: str, robots: list[int]) -> Start:
    where = f"{where}.start"
    r = _Reader(d, where, {"layout", "at", "heading", "spacing", "size", "poses", "order"})
    layout = r.choice("layout", ["line", "column", "random", "poses"], "line")
    poses: tuple = ()
    if layout == "poses":
        raw = d.get("poses")
        if not isinstance(raw, list) or len(raw) != len(robots):
            raise ScenarioError(f"{where}.poses: expected {len(robots)} [x, y, phi] entries")
        poses = tuple(_Reader({"p": p}, where, {"p"}).vec("p", 3) for p in raw)
    order = d.get("order", "robots")
    if isinstance(order, list):
        if sorted(order) != sorted(robots):
            raise ScenarioError(f"{where}.order: must list the team's robots, got {order!r}")
        order = tuple(order)
    elif order not in ("robots", "slots"):
        raise ScenarioError(f"{where}.order: expected robots, slots or a list of ids, got {order!r}")
    return Start(layout, r.vec("at", 2, (0.0, 0.0)), r.num("heading", 0.0),
                 r.num("spacing", 1.0, positive=True), r.vec("size", 2, (6.0, 6.0)), poses, order)


def _obstacle(d: Any, k: int) -> dict:
    where = f"obstacle[{k}]"
    r = _Reader(d, where, {"kind", "center", "size", "radius", "points", "velocity", "angle"})
    kind = r.choice("kind", ["rect", "circle", "polygon"], None)
    out: dict[str, Any] = {"kind": kind, "velocity": r.vec("velocity", 2, (0.0, 0.0))}
    need = {"rect": ("center", "size"), "circle": ("center", "radius"), "polygon": ("points",)}[kind]
    for key in need:
        if key not in d:
            raise ScenarioError(f"{where}.{key}: missing for a {kind}")
    if kind == "rect":
        out.update(center=r.vec("center"), size=r.vec("size"), angle=r.num("angle", 0.0))
        if min(out["size"]) <= 0:
            raise ScenarioError(f"{where}.size: both sides must be > 0")
    elif kind == "circle":
        out.update(center=r.vec("center"), radius=r.num("radius", positive=True))
    else:
        pts = d["points"]
        if not isinstance(pts, list) or len(pts) < 3:
            raise ScenarioError(f"{where}.points: a polygon needs at least 3 [x, y] points")
        out["points"] = tuple(_Reader({"p": p}, f"{where}.points", {"p"}).vec("p") for p in pts)
    return out


def _walls(d: Any) -> list[dict]:
    r = _Reader(d, "arena", {"size", "center", "thickness"})
    w, h = r.vec("size") or (0, 0)
    if not (w > 0 and h > 0):
        raise ScenarioError("arena.size: expected [width, height] > 0")
    cx, cy = r.vec("center", 2, (0.0, 0.0))
    th = r.num("thickness", 0.1, positive=True)
    walls = [((cx, cy + (h + th) / 2), (w + 2 * th, th)), ((cx, cy - (h + th) / 2), (w + 2 * th, th)),
             ((cx + (w + th) / 2, cy), (th, h)), ((cx - (w + th) / 2, cy), (th, h))]
    return [{"kind": "rect", "center": c, "size": s, "angle": 0.0, "velocity": (0.0, 0.0)}
            for c, s in walls]


def _event(d: Any, k: int, robots: set[int], nteams: int) -> Event:
    where = f"event[{k}]"
    r = _Reader(d, where, {"t", "kill", "stop", "resume", "remove", "formation", "team",
                           "target"})
    if "t" not in d:
        raise ScenarioError(f"{where}.t: missing (the simulated time of the event)")
    acts = [a for a in ("kill", "stop", "resume", "remove", "formation", "target") if a in d]
    if len(acts) != 1:
        raise ScenarioError(f"{where}: exactly one of kill, stop, resume, remove, formation, "
                            "target")
    ids = {a: r.integer(a) for a in ("kill", "stop", "resume", "remove")}
    for a, i in ids.items():
        if i is not None and i not in robots:
            raise ScenarioError(f"{where}.{a}: robot {i} is not in any team")
    team = r.integer("team", 1)
    if not 1 <= team <= nteams:
        raise ScenarioError(f"{where}.team: there are {nteams} teams, got {team}")
    form = d.get("formation")
    if form is not None and not isinstance(form, str | list):
        raise ScenarioError(f"{where}.formation: a name or rows, got {form!r}")
    return Event(r.num("t", lo=0.0), ids["kill"], ids["stop"], ids["resume"], form, team,
                 r.vec("target"), ids["remove"])


def _check_params(p: Any) -> None:
    from dataclasses import fields

    from agents.params import Params  # noqa: PLC0415 - only its field names, for validation

    if not isinstance(p, dict):
        raise ScenarioError("params: expected a table")
    known = {f.name: f.type for f in fields(Params)}
    for k, v in p.items():
        if k not in known:
            raise ScenarioError(f"params.{k}: unknown parameter (known: {', '.join(sorted(known))})")
        if k == "line_rule":
            if v not in ("paper", "invariant"):
                raise ScenarioError(f"params.line_rule: expected paper or invariant, got {v!r}")
        elif k == "standing":
            from agents.params import STANDING  # noqa: PLC0415

            if v not in STANDING:
                raise ScenarioError(f"params.standing: expected one of {', '.join(STANDING)}, "
                                    f"got {v!r}")
        elif isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ScenarioError(f"params.{k}: expected a number, got {v!r}")


def default(n: int = 6, formation: str = "hexagon", duration: float | None = None,
            **overrides) -> Scenario:
    """What `swarm up --n N --formation NAME` runs: a line start matched to the slots, 1 m
    apart, a target straight ahead beyond where the lead robot gets in the run, no obstacles."""
    reach = 0.4 * (duration or 250.0) * 1.2 + 5.0
    data = {"team": [{"formation": formation, "robots": list(range(1, n + 1)),
                      "target": [round(reach, 1), 0.0],
                      "start": {"layout": "line", "spacing": 1.0, "order": "slots"}}]}
    if duration is not None:
        data["duration"] = duration
    data.update({k: v for k, v in overrides.items() if v is not None})
    return from_dict(data, name=f"{formation}-{n}")
