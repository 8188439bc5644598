"""Foxglove views of a run: the `/viz/scene` and `/viz/metrics` JSON channels of a recording.

Foxglove cannot decode msgpack, so the recorder derives, from the samples it records, a
`foxglove.SceneUpdate` (robots to scale with their heading, leader links, desired slots,
obstacles where they are now, targets, trails) at most every SCENE_PERIOD of sim time, and a
metrics message (formation error per team, tick, sim time) at every truth tick. Entities keep
fixed ids and replace themselves; the trails are sent only when they grow (every TRAIL_PERIOD).
`Viz.feed` is pure bookkeeping: no I/O, and a bad payload is skipped, never raised.
"""

from __future__ import annotations

import functools
import json
import math
from collections import deque
from dataclasses import dataclass

from swarm import formation as fm
from swarm import messages as m
from swarm.viz_schema import METRICS, SCENE, SCHEMAS  # noqa: F401 - SCHEMAS re-exported

SCENE_PERIOD = 0.1  # s of sim time between scenes: 10 Hz is smooth enough to watch
# s: a trail point every half second, the last 20 s; trails are most of a scene's bytes and
# of its cost to encode, and the recorder runs this in the supervisor's sample callback
TRAIL_PERIOD, TRAIL_LENGTH = 0.5, 20.0
FRAME = "world"
GOOD = 0.10  # "good formation": mean error under 10 % of the desired distance (Sect. 5)

# One colour per robot id, everywhere (plots too): matplotlib's tab10, id 1 first.
PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
           "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"]


def robot_color(rid: int) -> str:
    return PALETTE[(rid - 1) % len(PALETTE)]


@functools.lru_cache(maxsize=256)
def _rgba(hex_colour: str, a: float = 1.0) -> dict:  # shared, never mutated
    r, g, b = (int(hex_colour[i:i + 2], 16) / 255 for i in (1, 3, 5))
    return {"r": round(r, 3), "g": round(g, 3), "b": round(b, 3), "a": a}


# --- the deriver ----------------------------------------------------------------------------

def _stamp(ns: int) -> dict:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _pose_of(x: float, y: float, z: float = 0.0, yaw: float = 0.0) -> dict:
    return {"position": {"x": round(x, 4), "y": round(y, 4), "z": z},
            "orientation": {"x": 0.0, "y": 0.0, "z": round(math.sin(yaw / 2), 6),
                            "w": round(math.cos(yaw / 2), 6)}}


def _pt(x: float, y: float, z: float = 0.02) -> dict:
    return {"x": round(x, 4), "y": round(y, 4), "z": z}


def _line(points: list[dict], colour: dict, kind: int = 0, thickness: float = 0.03) -> dict:
    return {"type": kind, "pose": _pose_of(0, 0), "thickness": thickness, "scale_invariant": False,
            "points": points, "color": colour, "colors": [], "indices": []}


def _text(x: float, y: float, z: float, text: str, colour: dict, size: float = 0.25) -> dict:
    return {"pose": _pose_of(x, y, z), "billboard": True, "font_size": size,
            "scale_invariant": False, "color": colour, "text": text}


def _entity(eid: str, ns: int, metadata: dict | None = None, **prims) -> dict:
    e = {"timestamp": _stamp(ns), "frame_id": FRAME, "id": eid, "lifetime": {"sec": 0, "nsec": 0},
         "frame_locked": False,
         "metadata": [{"key": k, "value": str(v)} for k, v in (metadata or {}).items()]}
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        e[kind] = prims.get(kind, [])
    return e


GREY, WHITE, RED = _rgba("#9a9a9a", 0.8), _rgba("#ffffff", 0.7), _rgba("#e41a1c")


@dataclass(frozen=True)
class _Team:
    """One team's S with what every tick needs precomputed (slots, spacing: a median)."""

    f: fm.Formation
    slots: dict[int, tuple[float, float]]  # lead frame
    spacing: float

    @classmethod
    def of(cls, team: dict) -> _Team | None:
        try:
            f = fm.Formation({i: fm.Row(*r) for i, r in team["rows"].items()}, team.get("name") or "custom")
        except fm.FormationError:
            return None
        return cls(f, f.slots(), f.spacing())

    def world_slots(self, lead_pose) -> dict[int, tuple[float, float]]:
        x, y, phi = lead_pose[0], lead_pose[1], lead_pose[2]
        c, s = math.cos(phi), math.sin(phi)
        return {i: (x + c * sx - s * sy, y + s * sx + c * sy) for i, (sx, sy) in self.slots.items()}

    def errors(self, poses: dict) -> dict[int, float]:
        """Eq. (34) for the followers present (as swarm.formation.position_errors)."""
        lead = self.f.lead
        if lead not in poses:
            return {}
        return {i: math.hypot(poses[i][0] - sx, poses[i][1] - sy)
                for i, (sx, sy) in self.world_slots(poses[lead]).items() if i != lead and i in poses}


class Viz:
    """Feed it every recorded sample; it answers with the /viz messages due, as JSON bytes."""

    def __init__(self, scene_period: float = SCENE_PERIOD):
        self.period = scene_period
        self.info: m.WorldInfo | None = None
        self.formation: m.FormationMsg | None = None
        self.teams: list[_Team | None] = []
        self.lost: set[int] = set()
        self.trails: dict[int, deque] = {}
        self.trails_changed = False
        self.shown: set[int] = set()  # robots drawn in the last scene
        self.next_scene = self.next_trail = -math.inf

    def feed(self, key: str, payload: bytes, log_ns: int) -> list[tuple[str, bytes]]:
        try:
            if key.endswith("world/truth"):
                return self._truth(m.Truth.from_wire(payload), log_ns)
            if key.endswith("world/info"):
                self.info = m.WorldInfo.from_wire(payload)
            elif key.endswith("/formation"):
                f = m.FormationMsg.from_wire(payload)
                if self.formation is None or f.version > self.formation.version:
                    self.formation = f
                    self.teams = [_Team.of(t) for t in f.teams]
            elif key.endswith("/event"):
                ev = m.Event.from_wire(payload)
                if ev.kind == "robot_lost" and ev.robot is not None:
                    self.lost.add(ev.robot)
                elif ev.kind == "robot_up" and ev.robot is not None:
                    self.lost.discard(ev.robot)
        except (m.DecodeError, fm.FormationError, ValueError):
            pass  # a bad sample is recorded as it came; it just draws nothing
        return []

    def _truth(self, tr: m.Truth, ns: int) -> list[tuple[str, bytes]]:
        if tr.t >= self.next_trail - 1e-9:
            self.next_trail = tr.t + TRAIL_PERIOD
            self.trails_changed = True
            for rid, p in tr.robots.items():
                trail = self.trails.setdefault(rid, deque(maxlen=int(TRAIL_LENGTH / TRAIL_PERIOD)))
                trail.append({"x": round(p[0], 2), "y": round(p[1], 2), "z": 0.02})  # cm will do
        out = [(METRICS, _dumps(self.metrics(tr)))]
        if tr.t >= self.next_scene - 1e-9:
            self.next_scene = tr.t + self.period
            out.append((SCENE, _dumps(self.scene(tr, ns))))
        return out

    def metrics(self, tr: m.Truth) -> dict:
        errs, rel, pos = [], [], {}
        for team in self.teams:
            pe = team.errors(tr.robots) if team is not None else {}
            e = sum(pe.values()) / len(pe) if pe else None
            errs.append(e)
            rel.append(e / team.spacing if e is not None and team.spacing > 0 else None)
            pos.update({str(r): v for r, v in pe.items()})
        return {"tick": tr.tick, "t": tr.t, "version": self.formation.version if self.formation else 0,
                "formation_error": errs, "relative_error": rel,
                "good": [r is not None and r < GOOD for r in rel], "position_error": pos,
                "alive": len(set(tr.robots) - self.lost)}

    def scene(self, tr: m.Truth, ns: int) -> dict:
        d = self.info.diameter if self.info else 0.3
        ents = [self._robot(rid, p, d, ns) for rid, p in sorted(tr.robots.items())]
        links, slots, targets = [], [], []
        for k, team in enumerate(self.teams):
            if team is None:
                continue
            f = team.f
            for rid, row in f.rows.items():
                if row.leader and rid in tr.robots and row.leader in tr.robots:
                    links += [_pt(*tr.robots[rid][:2], 0.05), _pt(*tr.robots[row.leader][:2], 0.05)]
            if f.lead in tr.robots:
                for rid, (sx, sy) in team.world_slots(tr.robots[f.lead]).items():
                    if rid != f.lead:
                        slots.append({"pose": _pose_of(sx, sy, 0.01), "size": {"x": d, "y": d, "z": 0.02},
                                      "color": _rgba(robot_color(rid), 0.35)})
            target = self.formation.teams[k].get("target") if self.formation else None
            if target is not None:
                tx, ty, s = target[0], target[1], 0.25
                cross = [_pt(tx - s, ty - s), _pt(tx + s, ty + s), _pt(tx - s, ty + s), _pt(tx + s, ty - s)]
                targets.append(_line(cross, RED, kind=2, thickness=0.05))
        link_lines = [_line(links, WHITE, kind=2, thickness=0.02)] if links else []
        ents.append(_entity("links", ns, lines=link_lines))
        ents.append(_entity("slots", ns, spheres=slots))
        ents.append(_entity("targets", ns, lines=targets))
        ents.append(self._obstacles(tr, ns))
        if self.trails_changed:  # only as often as they grow: they are half a scene's bytes
            self.trails_changed = False
            ents.append(_entity("trails", ns, lines=[
                _line([*trail, _pt(*tr.robots[rid][:2])], _rgba(robot_color(rid), 0.6), thickness=0.02)
                for rid, trail in sorted(self.trails.items()) if rid in tr.robots]))
        # Entities replace those of the same id; only a robot gone from the truth is deleted.
        gone, self.shown = self.shown - set(tr.robots), set(tr.robots)
        deletions = [{"timestamp": _stamp(ns), "type": 0, "id": f"robot/{rid}"} for rid in sorted(gone)]
        return {"deletions": deletions, "entities": ents}

    def _robot(self, rid: int, p, d: float, ns: int) -> dict:
        x, y, phi, v = p
        alive = rid not in self.lost
        colour = _rgba(robot_color(rid)) if alive else GREY
        body = {"pose": _pose_of(x, y, 0.075, phi), "size": {"x": d, "y": d, "z": 0.15},
                "bottom_scale": 1.0, "top_scale": 1.0, "color": colour}
        arrow = {"pose": _pose_of(x, y, 0.17, phi), "shaft_length": 0.7 * d, "shaft_diameter": 0.12 * d,
                 "head_length": 0.3 * d, "head_diameter": 0.3 * d, "color": WHITE}
        return _entity(f"robot/{rid}", ns, {"id": rid, "alive": alive, "speed": round(v, 3)},
                       cylinders=[body], arrows=[arrow] if alive else [],
                       texts=[_text(x, y, 0.45, f"R{rid}", colour)])

    def _obstacles(self, tr: m.Truth, ns: int) -> dict:
        cubes, cyls, lines = [], [], []
        for i, ob in enumerate(self.info.obstacles if self.info else ()):
            c0 = ob.get("center")
            cx, cy = tr.obstacles[i] if i < len(tr.obstacles) else (c0 or (0.0, 0.0))
            if ob["kind"] == "rect":
                w, h = ob["size"]
                cubes.append({"pose": _pose_of(cx, cy, 0.25, ob.get("angle", 0.0)),
                              "size": {"x": w, "y": h, "z": 0.5}, "color": _rgba("#4a6fa5", 0.9)})
            elif ob["kind"] == "circle":
                r = ob["radius"]
                cyls.append({"pose": _pose_of(cx, cy, 0.25), "size": {"x": 2 * r, "y": 2 * r, "z": 0.5},
                             "bottom_scale": 1.0, "top_scale": 1.0, "color": _rgba("#4a6fa5", 0.9)})
            else:  # polygon: its outline, moved as the world moves it
                vx, vy = ob.get("velocity", (0.0, 0.0))
                lines.append(_line([_pt(px + vx * tr.t, py + vy * tr.t, 0.05) for px, py in ob["points"]],
                                   _rgba("#4a6fa5"), kind=1, thickness=0.05))
        return _entity("obstacles", ns, cubes=cubes, cylinders=cyls, lines=lines)


def _dumps(obj: dict) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()
