"""Obstacles of the arena and the clearance maths the world needs for contacts.

An `Obstacle` is the validated form of one entry of `messages.WorldInfo.obstacles` (and of a
scenario's `[[obstacle]]`). For ray casting and contacts the arena is flattened once per tick
by `geometry()` into plain arrays: edges of rects and polygons as segments, and circles.

Every rect and polygon becomes a closed loop of segments wound counter-clockwise, one loop
after another. The inside tests rely on that: a non-zero winding number tells that a point is
inside some solid, even where solids overlap; loose segments would count as solids.
"""

from __future__ import annotations

from dataclasses import dataclass
from numbers import Integral
from typing import Any

import numpy as np

from swarm import shapes
from swarm.shapes import KINDS, MAX_POINTS  # noqa: F401 - part of this module's interface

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
        shapes.check_obstacle(self.to_dict(), "obstacle")
        if self.kind == "polygon":
            object.__setattr__(self, "center", shapes.centroid(self.points))

    @classmethod
    def from_dict(cls, d: Any, where: int | str | None = None) -> Obstacle:
        """Parse and validate one obstacle map (`swarm.shapes.check_obstacle`); `where`, a
        number counted from 1 as in the scenario file or a name, labels errors."""
        label = f"obstacle[{where}]" if isinstance(where, Integral) else (where or "obstacle")
        return cls(**shapes.check_obstacle(d, label))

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
            if shapes.signed_area(pts) < 0:
                pts = pts[::-1]
            return pts + np.array(self.velocity) * t
        raise ValueError("obstacle: a circle has no outline")


def parse_obstacles(items: Any) -> tuple[Obstacle, ...]:
    if not isinstance(items, list | tuple):
        raise ValueError("obstacles: expected a list")
    return tuple(Obstacle.from_dict(d, i) for i, d in enumerate(items, 1))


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
