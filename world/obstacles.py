"""Obstacles of the arena and the clearance maths the world needs for contacts.

An `Obstacle` is the validated form of one entry of `messages.WorldInfo.obstacles` (and of a
scenario's `[[obstacle]]`). For ray casting and contacts the arena is flattened once per tick
by `geometry()` into plain arrays: edges of rects and polygons as segments, and circles.

Every rect and polygon becomes a closed loop of segments wound counter-clockwise, one loop
after another. The inside tests rely on that: a non-zero winding number tells that a point is
inside some solid, even where solids overlap; loose segments would count as solids.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral, Real
from typing import Any

import numpy as np

KINDS = ("circle", "rect", "polygon")
MAX_POINTS = 256  # per polygon; keeps the O(n^2) self-crossing check cheap
_FIELDS = {
    "circle": {"kind", "center", "radius", "velocity"},
    "rect": {"kind", "center", "size", "angle", "velocity"},
    "polygon": {"kind", "points", "velocity"},
}

Pair = tuple[float, float]


@dataclass(frozen=True)
class Obstacle:
    """One solid obstacle. `center` of a polygon is derived: its area centroid."""

    kind: str
    center: Pair = (0.0, 0.0)
    radius: float = 0.0  # circle
    size: Pair = (0.0, 0.0)  # rect: (width along its own x, height)
    angle: float = 0.0  # rect: rad, counter-clockwise
    points: tuple[Pair, ...] = ()  # polygon, in either winding, convex or not
    velocity: Pair = (0.0, 0.0)  # m/s, constant

    def __post_init__(self) -> None:
        # plain float tuples, so that equal obstacles compare and hash equal however built
        for name in ("center", "size", "velocity"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        object.__setattr__(self, "points", tuple(tuple(float(v) for v in p) for p in self.points))
        _check(self.kind, self.radius, self.size, self.points, "obstacle")
        if self.kind == "polygon":
            object.__setattr__(self, "center", _centroid(np.asarray(self.points, float)))

    @classmethod
    def from_dict(cls, d: Any, where: int | str | None = None) -> Obstacle:
        """Parse and validate one obstacle map; `where` (an index or a name) labels errors."""
        label = f"obstacle[{where}]" if isinstance(where, Integral) else (where or "obstacle")
        if not isinstance(d, dict):
            raise ValueError(f"{label}: expected a table of fields")
        kind = d.get("kind")
        if kind not in KINDS:
            raise ValueError(f"{label}.kind: must be one of {', '.join(KINDS)}, got {kind!r}")
        extra = sorted(str(k) for k in set(d) - _FIELDS[kind])
        if extra:
            raise ValueError(f"{label}.{extra[0]}: not a field of a {kind}")
        missing = sorted(_FIELDS[kind] - {"angle", "velocity"} - set(d))
        if missing:
            raise ValueError(f"{label}.{missing[0]}: missing")
        kw: dict[str, Any] = {"velocity": _pair(d.get("velocity", (0.0, 0.0)), f"{label}.velocity")}
        if kind == "circle":
            kw["center"] = _pair(d["center"], f"{label}.center")
            kw["radius"] = _number(d["radius"], f"{label}.radius")
        elif kind == "rect":
            kw["center"] = _pair(d["center"], f"{label}.center")
            kw["size"] = _pair(d["size"], f"{label}.size")
            kw["angle"] = _number(d.get("angle", 0.0), f"{label}.angle")
        else:
            pts = d["points"]
            if not isinstance(pts, list | tuple):
                raise ValueError(f"{label}.points: expected a list of [x, y]")
            kw["points"] = tuple(_pair(p, f"{label}.points[{i}]") for i, p in enumerate(pts))
        _check(kind, kw.get("radius", 0.0), kw.get("size", (0.0, 0.0)), kw.get("points", ()),
               label)
        return cls(kind=kind, **kw)

    def to_dict(self) -> dict:
        """The map of `WorldInfo.obstacles`, exactly the fields its decoder keeps."""
        d: dict[str, Any] = {"kind": self.kind}
        if self.kind == "circle":
            d["center"], d["radius"] = list(self.center), self.radius
        elif self.kind == "rect":
            d["center"], d["size"], d["angle"] = list(self.center), list(self.size), self.angle
        else:
            d["points"] = [list(p) for p in self.points]
        d["velocity"] = list(self.velocity)
        return d

    def center_at(self, t: float) -> Pair:
        return (self.center[0] + self.velocity[0] * t, self.center[1] + self.velocity[1] * t)

    def outline(self, t: float = 0.0) -> np.ndarray:
        """Vertices (n, 2) of a rect or polygon at time t, counter-clockwise."""
        if self.kind == "rect":
            return _rect_outlines([self], t)[0]
        if self.kind == "polygon":
            pts = np.asarray(self.points, float)
            if _area(pts) < 0:
                pts = pts[::-1]
            return pts + np.array(self.velocity) * t
        raise ValueError("obstacle: a circle has no outline")


def parse_obstacles(items: Any) -> tuple[Obstacle, ...]:
    if not isinstance(items, list | tuple):
        raise ValueError("obstacles: expected a list")
    return tuple(Obstacle.from_dict(d, i) for i, d in enumerate(items))


def geometry(obstacles, t: float) -> tuple[np.ndarray, np.ndarray]:
    """The arena at time t: segments (M, 4) [x1, y1, x2, y2] and circles (K, 3) [cx, cy, r]."""
    rects = [o for o in obstacles if o.kind == "rect"]
    loops = [_rect_outlines(rects, t)] if rects else []
    loops += [o.outline(t) for o in obstacles if o.kind == "polygon"]
    segs = [np.concatenate([v, np.roll(v, -1, axis=-2)], axis=-1).reshape(-1, 4) for v in loops]
    circs = [(*o.center_at(t), o.radius) for o in obstacles if o.kind == "circle"]
    segments = np.concatenate(segs) if segs else np.zeros((0, 4))
    return segments, np.array(circs, float).reshape(-1, 3)


def _rect_outlines(rects, t: float) -> np.ndarray:
    """Corners (R, 4, 2) of many rects at once, counter-clockwise; one obstacle at a time
    costs tens of microseconds in small numpy calls, and a world calls this every tick."""
    a = np.array([(*o.center_at(t), *o.size, o.angle) for o in rects], float)
    c, s = np.cos(a[:, 4:5]), np.sin(a[:, 4:5])
    lx = np.array([-0.5, 0.5, 0.5, -0.5]) * a[:, 2:3]
    ly = np.array([-0.5, -0.5, 0.5, 0.5]) * a[:, 3:4]
    return np.stack([a[:, 0:1] + c * lx - s * ly, a[:, 1:2] + s * lx + c * ly], axis=-1)


def point_segment_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distances (N, M) from each point to each segment."""
    return np.sqrt(_point_segment_sq(points, segments))


def _point_segment_sq(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    px, py = points[:, 0:1], points[:, 1:2]
    ax, ay, bx, by = (segments[:, k] for k in range(4))
    ex, ey = bx - ax, by - ay
    wx, wy = px - ax, py - ay
    ee = np.maximum(ex * ex + ey * ey, 1e-300)  # degenerate edges fall back to their end point
    u = np.clip((wx * ex + wy * ey) / ee, 0.0, 1.0)
    qx, qy = wx - u * ex, wy - u * ey
    return qx * qx + qy * qy


def inside_solids(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """(N,) True where a point is inside any loop of counter-clockwise segments.

    A non-zero winding number rather than crossing parity, so a point in two overlapping
    rects still counts as inside.
    """
    px, py = points[:, 0:1], points[:, 1:2]
    ax, ay, bx, by = (segments[:, k] for k in range(4))
    side = (bx - ax) * (py - ay) - (by - ay) * (px - ax)  # > 0: point left of the edge
    up = (ay <= py) & (by > py) & (side > 0)
    down = (by <= py) & (ay > py) & (side < 0)
    return (up.astype(np.int32) - down).sum(axis=1) != 0


def loop_bounds(segments: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounding circles (centres (L, 2), radii (L,)) of the loops in `segments`.

    A loop is a run of edges each starting where the previous one ends, as `geometry()` lays
    them out; two solids that happen to meet end to start merge into one larger circle, which
    is still a bound. Lets a caller test "inside a solid" only near the solids.
    """
    if not len(segments):
        return np.zeros((0, 2)), np.zeros(0)
    x, y = segments[:, 0], segments[:, 1]
    new = np.empty(len(segments), bool)
    new[0] = True
    new[1:] = (x[1:] != segments[:-1, 2]) | (y[1:] != segments[:-1, 3])
    loop = np.cumsum(new) - 1
    counts = np.bincount(loop)
    cx, cy = np.bincount(loop, x) / counts, np.bincount(loop, y) / counts
    ox, oy = x - cx[loop], y - cy[loop]
    radii = np.sqrt(np.maximum.reduceat(ox * ox + oy * oy, np.flatnonzero(new)))
    return np.column_stack([cx, cy]), radii


def disc_clearance(points, radius: float, segments, circles) -> np.ndarray:
    """(N,) gap from each disc's surface to the nearest obstacle surface; < 0 when overlapping."""
    points = np.asarray(points, float).reshape(-1, 2)
    segments = np.asarray(segments, float).reshape(-1, 4)
    circles = np.asarray(circles, float).reshape(-1, 3)
    gap = np.full(len(points), np.inf)
    if len(segments):
        d = np.sqrt(_point_segment_sq(points, segments).min(axis=1))
        gap = np.where(inside_solids(points, segments), -d, d)
    if len(circles):
        dx, dy = points[:, 0:1] - circles[:, 0], points[:, 1:2] - circles[:, 1]
        gap = np.minimum(gap, (np.sqrt(dx * dx + dy * dy) - circles[:, 2]).min(axis=1))
    return gap - radius


def pairwise_clearance(points, radius: float) -> np.ndarray:
    """(N, N) surface-to-surface gaps between equal robot discs; inf on the diagonal."""
    points = np.asarray(points, float).reshape(-1, 2)
    dx, dy = points[:, 0:1] - points[:, 0], points[:, 1:2] - points[:, 1]
    d = np.sqrt(dx * dx + dy * dy) - 2 * radius
    np.fill_diagonal(d, np.inf)
    return d


# --- validation ----------------------------------------------------------------------------


def _number(x: Any, label: str) -> float:
    if isinstance(x, bool) or not isinstance(x, Real) or not math.isfinite(float(x)):
        raise ValueError(f"{label}: expected a finite number, got {x!r}")
    return float(x)


def _pair(x: Any, label: str) -> Pair:
    if not isinstance(x, list | tuple | np.ndarray) or len(x) != 2:
        raise ValueError(f"{label}: expected two numbers [x, y]")
    return (_number(x[0], label), _number(x[1], label))


def _check(kind: str, radius: float, size: Pair, points: tuple, label: str) -> None:
    if kind not in KINDS:
        raise ValueError(f"{label}.kind: must be one of {', '.join(KINDS)}, got {kind!r}")
    if kind == "circle" and not radius > 0:
        raise ValueError(f"{label}.radius: must be > 0")
    if kind == "rect" and not (size[0] > 0 and size[1] > 0):
        raise ValueError(f"{label}.size: both sides must be > 0")
    if kind == "polygon":
        if not 3 <= len(points) <= MAX_POINTS:
            raise ValueError(f"{label}.points: need 3 to {MAX_POINTS} points, got {len(points)}")
        pts = np.asarray(points, float)
        if abs(_area(pts)) < 1e-12:
            raise ValueError(f"{label}.points: the polygon has no area")
        if _self_crossing(pts):
            raise ValueError(f"{label}.points: edges cross each other")


def _area(pts: np.ndarray) -> float:
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _centroid(pts: np.ndarray) -> Pair:
    x, y = pts[:, 0], pts[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    a6 = 3.0 * cr.sum()
    return (float(((x + xn) * cr).sum() / a6), float(((y + yn) * cr).sum() / a6))


def _self_crossing(pts: np.ndarray) -> bool:
    """True if two non-adjacent edges of the closed polygon properly cross or touch."""
    n = len(pts)
    a, b = pts, np.roll(pts, -1, axis=0)

    def orient(p, q, r):  # sign of the turn p -> q -> r, broadcast over edge pairs
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                       - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))

    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))  # the last edge is adjacent to the first
    i, j = i[keep], j[keep]
    if not len(i):
        return False
    a1, b1, a2, b2 = a[i], b[i], a[j], b[j]
    o1, o2 = orient(a1, b1, a2), orient(a1, b1, b2)
    o3, o4 = orient(a2, b2, a1), orient(a2, b2, b1)
    cross = (o1 * o2 <= 0) & (o3 * o4 <= 0)
    # collinear pairs pass the sign test without meeting: require overlapping extents
    lo1, hi1 = np.minimum(a1, b1), np.maximum(a1, b1)
    lo2, hi2 = np.minimum(a2, b2), np.maximum(a2, b2)
    boxes = np.all((lo1 <= hi2) & (lo2 <= hi1), axis=1)
    return bool(np.any(cross & boxes))
