"""What `swarm view` pushes to the browser, as compact JSON-able dicts; no I/O here.

The live source (live.py) and the recording player (replay.py) both build their
messages with these functions, so the page cannot tell them apart except by `mode`:

- `world`: the arena (obstacle shapes, body diameter, IR mounting angles and range);
- `formation`: the S in force (version, per team: lead, name, target, rows, spacing);
- `frame` (at most FPS a second): tick, sim time, robots as a flat [id, x, y, phi, ...]
  list, obstacle centres, IR ranges per robot, ghost slots, formation error per team, and
  the trail points sampled since the last frame;
- `status` (a few a second): tick rate, age of the last truth sample, each robot's mode,
  leader, alive and position error, and the replay clock.
Numbers are rounded to millimetres and milliradians: a frame of 100 robots is ~15 kB.
"""

from __future__ import annotations

import math
from collections import deque

from swarm import formation as fm
from swarm import messages as m
from swarm.bodies import body as platform_body

FPS = 25  # frames a second at most, to each browser
STATUS_PERIOD = 0.25  # s of wall time between two status messages
TRAIL_PERIOD, TRAIL_POINTS = 0.25, 48  # s of sim time between trail points; 12 s of trail
ERROR_PERIOD, ERROR_POINTS = 0.1, 900  # the strip chart: a point every 0.1 s, the last 90 s
LOG_LINES = 40  # events kept for a browser that connects late
PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
           "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"]  # swarm.viz, plots: id 1 first


def r3(x: float) -> float:
    return round(x, 3)


def teams_of(msg: m.FormationMsg | None) -> list[fm.Formation | None]:
    """One Formation per team of S (None for a team whose rows do not make one)."""
    out: list[fm.Formation | None] = []
    for team in msg.teams if msg else ():
        try:
            out.append(fm.Formation({i: fm.Row(*r) for i, r in team["rows"].items()},
                                    team.get("name") or "custom"))
        except fm.FormationError:
            out.append(None)
    return out


def world_msg(info: m.WorldInfo | None) -> dict | None:
    if info is None:
        return None
    try:
        body = platform_body(info.robot)
    except ValueError:  # a platform this process does not know (a plugin not given to it)
        body = None
    return {
        "robot": info.robot, "diameter": info.diameter, "sensing": info.sensing,
        "clock": info.clock, "dt": info.dt, "robots": list(info.robots),
        "sensors": [r3(a) for a in body.sensor_angles] if body else [],
        "range": body.range_max if body else 0.0,
        "obstacles": [{**_plain(o), "center": [r3(c) for c in _center(o)]} for o in info.obstacles],
    }


def _center(ob: dict) -> tuple[float, float]:
    """Where the world says an obstacle is (Truth.obstacles): a polygon's area centroid."""
    if "center" in ob:
        return ob["center"]
    pts = ob["points"]
    a = cx = cy = 0.0
    for (x0, y0), (x1, y1) in zip(pts, pts[1:] + pts[:1], strict=True):
        w = x0 * y1 - x1 * y0
        a, cx, cy = a + w, cx + (x0 + x1) * w, cy + (y0 + y1) * w
    if abs(a) < 1e-12:
        return (sum(p[0] for p in pts) / len(pts), sum(p[1] for p in pts) / len(pts))
    return (cx / (3 * a), cy / (3 * a))


def constants() -> dict:
    """What the page needs to know once: colours, rates, buffer lengths, formation presets."""
    return {"palette": PALETTE, "fps": FPS, "trail_points": TRAIL_POINTS,
            "error_points": ERROR_POINTS, "error_period": ERROR_PERIOD, "presets": presets(),
            "good": fm.GOOD}


def formation_msg(msg: m.FormationMsg | None) -> dict | None:
    if msg is None:
        return None
    teams = []
    for team, f in zip(msg.teams, teams_of(msg), strict=True):
        teams.append({"lead": team["lead"], "name": team.get("name") or "custom",
                      "target": list(team["target"]) if team["target"] is not None else None,
                      "rows": {str(i): [r[0], r3(r[1]), r3(r[2])] for i, r in team["rows"].items()},
                      "spacing": r3(f.spacing()) if f else None})
    return {"version": msg.version, "teams": teams}


def _plain(x):
    if isinstance(x, tuple | list):
        return [_plain(e) for e in x]
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    return r3(x) if isinstance(x, float) else x


def team_errors(teams: list[fm.Formation | None], robots: dict) -> list[float | None]:
    out: list[float | None] = []
    for f in teams:
        e = fm.formation_error(f, robots) if f is not None else math.nan
        out.append(None if math.isnan(e) else round(e, 4))
    return out


def position_errors(teams: list[fm.Formation | None], robots: dict) -> dict[int, float]:
    out: dict[int, float] = {}
    for f in teams:
        if f is not None:
            out.update(fm.position_errors(f, robots))
    return out


def frame(tr: m.Truth, teams: list[fm.Formation | None], ir: dict[int, tuple],
          trail: list | None = None) -> dict:
    """One picture: truth poses, obstacle centres, IR ranges, ghost slots, errors."""
    flat, rays = [], []
    for rid, (x, y, phi, _v) in sorted(tr.robots.items()):
        flat += [rid, r3(x), r3(y), r3(phi)]
        reading = ir.get(rid)
        rays.append([r3(d) for d in reading] if reading is not None else None)
    slots = []
    for f in teams:
        if f is not None and f.lead in tr.robots:
            for rid, (sx, sy) in fm.world_slots(f, tr.robots[f.lead]).items():
                if rid != f.lead:
                    slots += [rid, r3(sx), r3(sy)]
    out = {"tick": tr.tick, "t": r3(tr.t), "r": flat, "ir": rays,
           "ob": [r3(c) for xy in tr.obstacles for c in xy], "sl": slots,
           "e": team_errors(teams, tr.robots),
           # good formation, team by team: every follower within 10 % of its own row's
           # distance of its slot (the strip chart's line at 10 % of the median is a guide)
           "g": [int(fm.team_good(f, tr.robots)) if f is not None else None for f in teams]}
    if trail:
        out["tr"] = trail
    return out


def trail_points(tr: m.Truth) -> list:
    return [c for rid, p in sorted(tr.robots.items()) for c in (rid, r3(p[0]), r3(p[1]))]


def status(tick: int | None, t: float | None, rate: float | None, age: float | None,
           robots: list[int], modes: dict[int, tuple[str, int]], alive: dict[int, bool],
           pos_err: dict[int, float], halted: set[int], note: str | None = None,
           **extra) -> dict:
    """The panel: per robot [id, mode, leader, alive (1, 0 or None if unknown), error, halted]."""
    rows = []
    for rid in robots:
        mode, leader = modes.get(rid, (None, None))
        a = alive.get(rid)
        e = pos_err.get(rid)
        rows.append([rid, mode, leader, None if a is None else int(a),
                     None if e is None or math.isnan(e) else round(e, 3), int(rid in halted)])
    return {"tick": tick, "t": None if t is None else r3(t),
            "rate": None if rate is None else round(rate, 1),
            "age": None if age is None else round(age, 1), "robots": rows, "note": note, **extra}


def log_line(ev: m.Event) -> dict | None:
    """An event as a line of the page's log, or None for those not worth one."""
    if ev.ends_run():
        return None
    info, r = ev.info, f"R{ev.robot}" if ev.robot is not None else ""
    how = info.get("how") or info.get("source")
    if ev.kind == "formation":
        text = f"S version {info.get('version')} (lead R{info.get('leads', '?')}): {info.get('why', '')}"
    elif ev.kind == "robot_up":
        text = f"{r} up" + (" again" if info.get("back") else "")
    elif ev.kind == "robot_lost":
        text = f"{r} lost" + (f" ({how})" if how else "")
    elif ev.kind in ("kill", "stop", "resume"):
        verb = {"kill": "killed", "stop": "stopped", "resume": "resumed"}[ev.kind]
        text = f"{r} {verb}" + (f" ({how})" if how else "")
    elif ev.kind == "collision":
        text = f"{r} collided"
    else:
        rest = ", ".join(f"{k} {v}" for k, v in info.items())
        text = " ".join(x for x in (ev.kind.replace("_", " "), r, f"({rest})" if rest else "") if x)
    return {"t": r3(ev.t), "kind": ev.kind, "robot": ev.robot, "text": text}


class Log:
    """The event log: a line per event, except that a collision (reported at every tick of
    contact) makes one line until the robot has been REPEAT s of sim time without one."""

    REPEAT = 2.0

    def __init__(self):
        self.lines: deque[dict] = deque(maxlen=LOG_LINES)
        self.last: dict[tuple, float] = {}

    def feed(self, ev: m.Event) -> dict | None:
        line = log_line(ev)
        if line is None:
            return None
        if ev.kind in ("collision", "robot_silent"):
            key, prev = (ev.kind, ev.robot), self.last.get((ev.kind, ev.robot))
            self.last[key] = ev.t
            if prev is not None and 0 <= ev.t - prev < self.REPEAT:
                return None
        self.lines.append(line)
        return line


def presets() -> list[dict]:
    """The formation switcher's list: the generators (sized by the team) and the presets."""
    out = [{"name": g, "n": None, "desc": f"{g}, sized by the team"} for g in fm.GENERATORS]
    try:
        extra = fm.plugin_generators()
    except fm.FormationError:  # a broken plugin: the view still shows the builtins
        extra = {}
    out += [{"name": g, "n": None, "desc": f"{g}, sized by the team ({f.source})"}
            for g, f in extra.items()]
    out += [{"name": name, "n": len(rows), "desc": desc}
            for name, (desc, rows, _ids) in fm.PRESETS.items()]
    return out


class Trails:
    """Positions at the first sample on or after each multiple of TRAIL_PERIOD of sim time,
    the last TRAIL_POINTS of each robot."""

    def __init__(self):
        self.points: dict[int, list[float]] = {}
        self.next_t = -math.inf

    def reset(self) -> None:
        self.points.clear()
        self.next_t = -math.inf

    def feed(self, tr: m.Truth) -> list | None:
        """The new points [id, x, y, ...] if one is due at this truth sample."""
        if tr.t < self.next_t - TRAIL_PERIOD * 4:  # time went back: a new run, or a seek
            self.reset()
        if tr.t < self.next_t - 1e-9:
            return None
        self.next_t = (math.floor(tr.t / TRAIL_PERIOD + 1e-6) + 1) * TRAIL_PERIOD  # on a grid
        for rid, p in tr.robots.items():
            pts = self.points.setdefault(rid, [])
            pts += [r3(p[0]), r3(p[1])]
            del pts[:-2 * TRAIL_POINTS]
        return trail_points(tr)

    def snapshot(self) -> dict:
        return {str(rid): pts for rid, pts in self.points.items()}


class ErrorHistory:
    """The strip chart: (t, error per team) every ERROR_PERIOD of sim time."""

    def __init__(self):
        self.t: list[float] = []
        self.e: list[list[float | None]] = []

    def feed(self, t: float, errors: list[float | None]) -> None:
        if self.t and t < self.t[-1] - 1.0:
            self.t.clear()
            self.e.clear()
        if self.t and t < self.t[-1] + ERROR_PERIOD - 1e-9:
            return
        self.t.append(r3(t))
        self.e.append(errors)
        del self.t[:-ERROR_POINTS], self.e[:-ERROR_POINTS]

    def snapshot(self) -> dict:
        return {"t": list(self.t), "e": list(self.e)}
