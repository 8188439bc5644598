"""Obstacle shapes: the one validator of an obstacle map and the plane geometry it needs.

Used by the scenario loader (before any process starts), by the world (`world/obstacles.py`)
and by the wire decoder of `WorldInfo.obstacles`, so that a shape one of them accepts the
others accept too, and every error names the field the same way. Pure: numpy, no I/O.

Numbering follows the file: obstacles, points and edges count from 1, edge k joining point k
to point k + 1 and the last edge joining the last point back to point 1.

A polygon must be simple: at least 3 points, no point repeated, some area, and no two edges
meeting except neighbours at their shared point. Touching counts as meeting: a boundary that
touches itself encloses two solids joined at a point, which the world's winding test and its
ray casts do not describe.
"""

from __future__ import annotations

import math
from numbers import Real
from typing import Any

import numpy as np

KINDS = ("circle", "rect", "polygon")
MAX_POINTS = 256  # per polygon; keeps the O(n^2) crossing test cheap
MAX_COORD = 1e6  # m; beyond it products of coordinates lose the precision the tests need
FIELDS = {
    "circle": ("kind", "center", "radius", "velocity"),
    "rect": ("kind", "center", "size", "angle", "velocity"),
    "polygon": ("kind", "points", "velocity"),
}
_OPTIONAL = {"angle", "velocity"}

Pair = tuple[float, float]


class ShapeError(ValueError):
    """A bad obstacle; the message starts with the field, e.g. `obstacle[2].points: ...`."""


# --- validation ----------------------------------------------------------------------------


def check_obstacle(d: Any, label: str = "obstacle", allow_extra: bool = False) -> dict:
    """One obstacle map, validated: {"kind", "center" and "radius" | "center", "size" and
    "angle" | "points", and "velocity"}, floats in tuples, defaults filled in.

    Raises ShapeError naming `label.field`. `allow_extra` ignores unknown keys (a decoder
    that accepts fields of later versions) instead of refusing them.
    """
    if not isinstance(d, dict):
        raise ShapeError(f"{label}: expected a table of fields, got {d!r}")
    kind = d.get("kind")
    if kind not in KINDS:
        if "kind" not in d:
            raise ShapeError(f"{label}.kind: missing (one of {', '.join(KINDS)})")
        raise ShapeError(f"{label}.kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    if not allow_extra:
        extra = sorted(str(k) for k in set(d) - set(FIELDS[kind]))
        if extra:
            raise ShapeError(f"{label}.{extra[0]}: not a field of a {kind} "
                             f"(fields: {', '.join(FIELDS[kind])})")
    for key in FIELDS[kind]:
        if key not in d and key not in _OPTIONAL:
            raise ShapeError(f"{label}.{key}: missing for a {kind}")
    out: dict[str, Any] = {"kind": kind}
    if kind == "circle":
        out["center"] = pair(d["center"], f"{label}.center")
        out["radius"] = number(d["radius"], f"{label}.radius")
        if not out["radius"] > 0:
            raise ShapeError(f"{label}.radius: must be > 0, got {out['radius']:g}")
    elif kind == "rect":
        out["center"] = pair(d["center"], f"{label}.center")
        out["size"] = pair(d["size"], f"{label}.size")
        if not min(out["size"]) > 0:
            raise ShapeError(f"{label}.size: both sides must be > 0, got {list(out['size'])}")
        out["angle"] = number(d.get("angle", 0.0), f"{label}.angle")
    else:
        pts = d["points"]
        if not isinstance(pts, list | tuple):
            raise ShapeError(f"{label}.points: expected a list of [x, y], got {pts!r}")
        if not 3 <= len(pts) <= MAX_POINTS:
            raise ShapeError(f"{label}.points: a polygon needs 3 to {MAX_POINTS} points, "
                             f"got {len(pts)}")
        out["points"] = tuple(pair(p, f"{label}.points[{i}]") for i, p in enumerate(pts, 1))
        fault = polygon_fault(out["points"])
        if fault:
            raise ShapeError(f"{label}.points: {fault}")
    out["velocity"] = pair(d.get("velocity", (0.0, 0.0)), f"{label}.velocity")
    return out


def number(x: Any, label: str, limit: float = MAX_COORD) -> float:
    """A finite real (not a bool) of magnitude at most `limit`, as a float."""
    if isinstance(x, bool) or not isinstance(x, Real) or not math.isfinite(float(x)):
        raise ShapeError(f"{label}: expected a finite number, got {x!r}")
    if abs(x) > limit:
        raise ShapeError(f"{label}: at most {limit:g} in magnitude, got {x!r}")
    return float(x)


def pair(x: Any, label: str) -> Pair:
    if not isinstance(x, list | tuple | np.ndarray) or len(x) != 2:
        raise ShapeError(f"{label}: expected two numbers [x, y], got {_short(x)}")
    return (number(x[0], label), number(x[1], label))


def _short(x: Any) -> str:
    s = repr(x.tolist() if isinstance(x, np.ndarray) else x)
    return s if len(s) <= 60 else s[:57] + "..."


# --- polygons ------------------------------------------------------------------------------


def polygon_fault(points) -> str | None:
    """Why the closed polygon through `points` is not simple, or None if it is.

    The reasons, in the order they are looked for: fewer than 3 points, a point repeated,
    all points on one line, two edges that cross or touch (collinear overlap included), two
    neighbouring edges folding back on each other, no area.
    """
    pts = np.asarray(points, float).reshape(-1, 2)
    n = len(pts)
    if n < 3:
        return f"a polygon needs at least 3 points, got {n}"
    same = np.all(pts[:, None, :] == pts[None, :, :], axis=-1)
    i, j = np.nonzero(np.triu(same, k=1))
    if len(i):
        return f"points {i[0] + 1} and {j[0] + 1} are the same"
    far = pts[np.argmax(np.sum((pts - pts[0]) ** 2, axis=1))] - pts[0]
    rel = pts - pts[0]
    ext2 = float(np.sum(far * far))
    if np.all(np.abs(far[0] * rel[:, 1] - far[1] * rel[:, 0]) <= 1e-12 * ext2):
        return "no area: its points lie on one line"
    hit = first_crossing(pts)
    if hit:
        a, b, how = hit
        return f"edges {a} and {b} {how}"
    e = np.roll(pts, -1, axis=0) - pts  # edge k from point k to point k + 1
    en = np.roll(e, -1, axis=0)
    fold = (e[:, 0] * en[:, 1] - e[:, 1] * en[:, 0] == 0) & (np.sum(e * en, axis=1) < 0)
    if fold.any():
        k = int(np.argmax(fold))
        return f"edges {k + 1} and {(k + 1) % n + 1} fold back on each other"
    if abs(signed_area(pts)) <= 1e-12 * ext2:
        return "no area"
    return None


def first_crossing(pts) -> tuple[int, int, str] | None:
    """The first two non-neighbouring edges (numbered from 1) that meet, and whether they
    "cross" (each passes strictly through the other) or "touch"; None if none meet."""
    pts = np.asarray(pts, float).reshape(-1, 2)
    n = len(pts)
    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))  # the last edge neighbours the first
    i, j = i[keep], j[keep]
    if not len(i):
        return None
    a, b = pts, np.roll(pts, -1, axis=0)
    a1, b1, a2, b2 = a[i], b[i], a[j], b[j]
    o1, o2 = _orient(a1, b1, a2), _orient(a1, b1, b2)
    o3, o4 = _orient(a2, b2, a1), _orient(a2, b2, b1)
    # collinear pairs pass the sign test without meeting: require overlapping extents
    boxes = np.all((np.minimum(a1, b1) <= np.maximum(a2, b2))
                   & (np.minimum(a2, b2) <= np.maximum(a1, b1)), axis=1)
    meet = (o1 * o2 <= 0) & (o3 * o4 <= 0) & boxes
    if not meet.any():
        return None
    k = int(np.argmax(meet))
    proper = o1[k] * o2[k] < 0 and o3[k] * o4[k] < 0
    return int(i[k]) + 1, int(j[k]) + 1, "cross" if proper else "touch"


def segments_meet(p1, p2, q1, q2) -> bool:
    """True if segment p1-p2 and segment q1-q2 share at least one point."""
    a1, b1, a2, b2 = (np.asarray(v, float).reshape(1, 2) for v in (p1, p2, q1, q2))
    o1, o2 = _orient(a1, b1, a2), _orient(a1, b1, b2)
    o3, o4 = _orient(a2, b2, a1), _orient(a2, b2, b1)
    boxes = np.all((np.minimum(a1, b1) <= np.maximum(a2, b2))
                   & (np.minimum(a2, b2) <= np.maximum(a1, b1)), axis=1)
    return bool(((o1 * o2 <= 0) & (o3 * o4 <= 0) & boxes)[0])


def _orient(p, q, r) -> np.ndarray:
    """Sign of the turn p -> q -> r (+1 left, -1 right, 0 straight), over rows."""
    return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                   - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))


def signed_area(pts) -> float:
    """Shoelace area: > 0 when the points wind counter-clockwise."""
    pts = np.asarray(pts, float).reshape(-1, 2)
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def centroid(pts) -> Pair:
    """Area centroid of a simple polygon."""
    pts = np.asarray(pts, float).reshape(-1, 2)
    x, y = pts[:, 0], pts[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    a6 = 3.0 * cr.sum()
    return (float(((x + xn) * cr).sum() / a6), float(((y + yn) * cr).sum() / a6))


def point_in_polygon(p, pts) -> bool:
    """True if p is strictly inside the simple polygon (crossing parity; on the boundary
    the answer is either, as it does not matter to a caller who also measures distance)."""
    pts = np.asarray(pts, float).reshape(-1, 2)
    x, y = float(p[0]), float(p[1])
    ax, ay = pts[:, 0], pts[:, 1]
    bx, by = np.roll(ax, -1), np.roll(ay, -1)
    straddle = (ay > y) != (by > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = ax + (y - ay) * (bx - ax) / (by - ay)
    return bool(np.count_nonzero(straddle & (x < xs)) % 2)


# --- distances -----------------------------------------------------------------------------


def signed_distance(obstacle: dict, p, t: float = 0.0) -> float:
    """Distance from point p to the surface of a validated obstacle (`check_obstacle`) at
    time t; negative inside."""
    vx, vy = obstacle["velocity"]
    x, y = float(p[0]) - vx * t, float(p[1]) - vy * t  # move the point, not the shape
    kind = obstacle["kind"]
    if kind == "circle":
        cx, cy = obstacle["center"]
        return math.hypot(x - cx, y - cy) - obstacle["radius"]
    if kind == "rect":
        cx, cy = obstacle["center"]
        c, s = math.cos(obstacle["angle"]), math.sin(obstacle["angle"])
        lx, ly = c * (x - cx) + s * (y - cy), -s * (x - cx) + c * (y - cy)
        qx, qy = abs(lx) - obstacle["size"][0] / 2, abs(ly) - obstacle["size"][1] / 2
        return math.hypot(max(qx, 0.0), max(qy, 0.0)) + min(max(qx, qy), 0.0)
    pts = np.asarray(obstacle["points"], float)
    d = _point_polygon_distance(x, y, pts)
    return -d if point_in_polygon((x, y), pts) else d


def _point_polygon_distance(x: float, y: float, pts: np.ndarray) -> float:
    a, b = pts, np.roll(pts, -1, axis=0)
    e, w = b - a, np.array([x, y]) - a
    u = np.clip(np.sum(w * e, axis=1) / np.maximum(np.sum(e * e, axis=1), 1e-300), 0.0, 1.0)
    q = w - u[:, None] * e
    return float(np.sqrt(np.min(np.sum(q * q, axis=1))))


def disc_gap(obstacle: dict, center, radius: float, t: float = 0.0) -> float:
    """Gap between a disc's surface and an obstacle's at time t; < 0 when they overlap."""
    return signed_distance(obstacle, center, t) - radius
