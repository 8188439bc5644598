"""Sensor models: IR ranges by ray casting, and the camera of vision mode (tagged robots in
range and in view, each at a distance and bearing).

Solids are the segment loops and circles of `obstacles.geometry()` plus the robots' discs. A
ray that starts inside a solid reads 0 (a sensor buried in an obstacle, say one that moved
onto the robot, sees it at once). For a disc that is a test of the start point; for the loops
of counter-clockwise segments it is their winding number about the start point, which holds
for concave and overlapping solids alike and needs no edge within range.
"""

from __future__ import annotations

import functools

import numpy as np

from swarm.bodies import Body
from world import neighbours
from world.kinematics import loop_array, wrap_angle
from world.obstacles import inside_solids, loop_bounds

try:
    import cython
except ImportError:  # plain Python, no Cython installed: its decorators, doing nothing
    from swarm import cython_shim as cython

if cython.compiled:  # C's own: the functions numpy's and Python's math call, the same numbers
    from cython.cimports.libc.math import INFINITY, cos, sin, sqrt
else:
    from math import cos, sin, sqrt
    from math import inf as INFINITY

_EPS_S = 1e-9  # slack along an edge, so a ray through a shared corner cannot slip between
_EPS_IN = 1e-9  # relative; a start point this close to a circle counts as on it, not in it


def _segment_hits(ox, oy, dx, dy, seg):
    """Distance along each ray to each segment it meets, either side; inf where it misses.

    ox..dy broadcast against the columns of seg (..., 4); the result has the broadcast shape.
    """
    ax, ay, bx, by = seg[..., 0], seg[..., 1], seg[..., 2], seg[..., 3]
    ex, ey = bx - ax, by - ay
    denom = dx * ey - dy * ex
    wx, wy = ax - ox, ay - oy
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = (wx * ey - wy * ex) / denom
        s = (wx * dy - wy * dx) / denom
    # a ray along an edge meets it nowhere in particular: the edges at its ends answer
    ok = (denom * denom > 1e-24 * (ex * ex + ey * ey)) & (s >= -_EPS_S) & (s <= 1 + _EPS_S)
    return np.where(ok & (t >= -1e-12), np.maximum(t, 0.0), np.inf)


def _circle_hits(ox, oy, dx, dy, circ, max_range):
    """Nearest entry into solid discs, broadcast like `_segment_hits`; 0 when starting inside."""
    cx, cy, r = circ[..., 0], circ[..., 1], circ[..., 2]
    fx, fy = ox - cx, oy - cy
    b = fx * dx + fy * dy
    c = fx * fx + fy * fy - r * r
    disc = b * b - c
    inside = c < -_EPS_IN * r * r
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    ok = inside | ((disc >= -_EPS_IN * r * r) & (t >= -1e-12) & (t <= max_range))
    return np.where(ok, np.where(inside, 0.0, np.maximum(t, 0.0)), np.inf)


def ray_cast(origins, angles, max_range: float, segments, circles,
             solid: bool = True) -> np.ndarray:
    """(R,) distance along each ray to the first thing it meets; max_range when none.

    With `solid`, segments are taken as the closed counter-clockwise loops `geometry()` builds,
    and a ray that starts inside one reads 0. Without, every segment is a bare two-sided wall
    (loose segments, any winding). Circles are solid discs either way.
    """
    origins = np.asarray(origins, float).reshape(-1, 2)
    angles = np.asarray(angles, float).reshape(-1)
    segments = np.asarray(segments, float).reshape(-1, 4)
    circles = np.asarray(circles, float).reshape(-1, 3)
    ox, oy = origins[:, 0:1], origins[:, 1:2]
    dx, dy = np.cos(angles)[:, None], np.sin(angles)[:, None]
    d = np.full(len(origins), np.inf)
    if len(segments):
        d = _segment_hits(ox, oy, dx, dy, segments).min(axis=1)
        if solid:
            d[inside_solids(origins, segments)] = 0.0
    if len(circles):
        d = np.minimum(d, _circle_hits(ox, oy, dx, dy, circles, max_range).min(axis=1))
    return np.minimum(d, max_range)


def ray_offsets(width: float, k: int) -> np.ndarray:
    """Directions of a sensor's k rays about its axis: the centres of k equal slices of its
    cone, so neighbouring sensors 30 deg apart and 30 deg wide never share a ray."""
    return ((np.arange(k) + 0.5) / k - 0.5) * width


@functools.lru_cache(maxsize=64)
def _rays(angles: tuple[float, ...], width: float, r: float, k: int):
    """A body's rays in its own frame, computed once: each ray's start on the rim
    (r cos, r sin of its sensor's angle) and its direction (cos, sin), (S * k,) each."""
    theta = np.asarray(angles, float)
    ray_ang = (theta[:, None] + ray_offsets(width, k)).reshape(-1)
    mount = np.repeat(theta, k)  # each ray starts at its sensor
    out = (r * np.cos(mount), r * np.sin(mount), np.cos(ray_ang), np.sin(ray_ang))
    for a in out:
        a.flags.writeable = False  # shared by every call
    return out


@functools.lru_cache(maxsize=64)
def _rays_rw(angles: tuple[float, ...], width: float, r: float, k: int):
    """`_rays` as writeable arrays, which is what a compiled loop takes (a typed memoryview
    of a read-only array is refused); only `_cast_scalar` has them, and only reads them."""
    return tuple(np.array(a) for a in _rays(angles, width, r, k))


def _mounts(cx, cy, phi, rays, k):
    """(x, y), (m, S) each: where each sensor sits, its first ray's start (as `_cast_numpy`
    computes the rays' starts, the same numbers)."""
    cphi, sphi = np.cos(phi)[:, None], np.sin(phi)[:, None]
    mc, ms = rays[0][::k], rays[1][::k]
    return cx[:, None] + cphi * mc - sphi * ms, cy[:, None] + sphi * mc + cphi * ms


def _pair_min(rows, vals, n):
    """(n, Q) row-wise minimum of vals (P, Q) grouped by rows (P,), which must be sorted;
    inf where a row has no pairs."""
    out = np.full((n, vals.shape[1]), np.inf)
    if len(rows):
        starts = np.flatnonzero(np.concatenate(([True], rows[1:] != rows[:-1])))
        out[rows[starts]] = np.minimum.reduceat(vals, starts, axis=0)
    return out


def _within(x, y, qx, qy, dist):
    """(len(x), len(qx)) True where point (x, y) is within dist (per q) of point q."""
    ddx, ddy = x[:, None] - qx, y[:, None] - qy
    return ddx * ddx + ddy * ddy <= dist * dist


def _buried(cx, cy, mx, my, r, segments):
    """(n, S) True where a sensor's mount point (mx, my) lies inside a solid of segments.

    Only robots whose disc reaches a solid's bounding circle are tested, against all edges:
    a sensor deep inside a large obstacle has no edge within range to tell it so.
    """
    out = np.zeros(mx.shape, bool)
    centres, radii = loop_bounds(segments)
    if len(centres):
        near = np.flatnonzero(_within(cx, cy, centres[:, 0], centres[:, 1], radii + r).any(axis=1))
        if len(near):
            pts = np.column_stack([mx[near].ravel(), my[near].ravel()])
            out[near] = inside_solids(pts, segments).reshape(len(near), -1)
    return out


_NONE = np.zeros(0)


@cython.cfunc
@cython.inline
@cython.locals(ox=cython.double, oy=cython.double, dx=cython.double, dy=cython.double,
               ax=cython.double, ay=cython.double, bx=cython.double, by=cython.double,
               ex=cython.double, ey=cython.double, denom=cython.double, wx=cython.double,
               wy=cython.double, t=cython.double, s=cython.double)
@cython.returns(cython.double)
def _segment_hit(ox, oy, dx, dy, ax, ay, bx, by):
    """`_segment_hits` of one ray and one segment, its arithmetic step for step."""
    ex, ey = bx - ax, by - ay
    denom = dx * ey - dy * ex
    if not denom * denom > 1e-24 * (ex * ex + ey * ey):  # (no division by 0 either)
        return INFINITY
    wx, wy = ax - ox, ay - oy
    t = (wx * ey - wy * ex) / denom
    s = (wx * dy - wy * dx) / denom
    if s >= -_EPS_S and s <= 1 + _EPS_S and t >= -1e-12:
        return t if t >= 0.0 else 0.0  # np.maximum(t, 0.0), -0.0 and all
    return INFINITY


@cython.cfunc
@cython.inline
@cython.locals(ox=cython.double, oy=cython.double, dx=cython.double, dy=cython.double,
               cx=cython.double, cy=cython.double, r=cython.double, max_range=cython.double,
               fx=cython.double, fy=cython.double, b=cython.double, c=cython.double,
               disc=cython.double, t=cython.double)
@cython.returns(cython.double)
def _circle_hit(ox, oy, dx, dy, cx, cy, r, max_range):
    """`_circle_hits` of one ray and one disc, its arithmetic step for step."""
    fx, fy = ox - cx, oy - cy
    b = fx * dx + fy * dy
    c = fx * fx + fy * fy - r * r
    disc = b * b - c
    if c < -_EPS_IN * r * r:
        return 0.0
    t = -b - sqrt(disc if disc >= 0.0 else 0.0)
    if disc >= -_EPS_IN * r * r and t >= -1e-12 and t <= max_range:
        return t if t >= 0.0 else 0.0
    return INFINITY


@cython.boundscheck(False)
@cython.wraparound(False)
@cython.locals(cx=cython.double[:], cy=cython.double[:], phi=cython.double[:],
               mc=cython.double[:], ms=cython.double[:], rc=cython.double[:],
               rs=cython.double[:], seg=cython.double[:, :], circ=cython.double[:, :],
               seg_mx=cython.double[:], seg_my=cython.double[:], seg_reach=cython.double[:],
               pair_start=cython.Py_ssize_t[:], pair_j=cython.Py_ssize_t[:],
               o=cython.double[:, :], k=cython.Py_ssize_t, r=cython.double,
               reach=cython.double, exclude_self=cython.bint, m=cython.Py_ssize_t,
               nq=cython.Py_ssize_t, g=cython.Py_ssize_t, nc=cython.Py_ssize_t,
               i=cython.Py_ssize_t, j=cython.Py_ssize_t, q=cython.Py_ssize_t,
               a=cython.Py_ssize_t, ns=cython.Py_ssize_t, nd=cython.Py_ssize_t,
               dense=cython.bint, cp=cython.double, sp=cython.double, ox=cython.double,
               oy=cython.double, dx=cython.double, dy=cython.double, t=cython.double,
               h=cython.double, ddx=cython.double, ddy=cython.double, dist=cython.double,
               near_seg=cython.Py_ssize_t[:], near_disc=cython.Py_ssize_t[:],
               robot_reach=cython.double, rr=cython.double)
def _cast_scalar(cx, cy, phi, rays, k, r, reach, segments, circles, exclude_self, pairs):
    """(m, S) of `_cast_numpy` one ray and one solid at a time, with the same broad phase and
    the same arithmetic on each (ray, solid): the same numbers, bit for bit. Compiled, it
    skips numpy's cost of each small array, which dominates a tick of a few robots."""
    mc, ms, rc, rs = rays
    m, nq = cx.shape[0], mc.shape[0]
    out = np.empty((m, nq // k))
    o = out
    seg, circ = segments, circles
    g, nc = seg.shape[0], circ.shape[0]
    seg_mx = seg_my = seg_reach = _NONE
    if g:  # the broad phase's numbers of each edge, as `_cast_numpy` has them
        sg = np.asarray(segments)
        e_x, e_y = sg[:, 2] - sg[:, 0], sg[:, 3] - sg[:, 1]
        seg_mx, seg_my = (sg[:, 0] + sg[:, 2]) / 2, (sg[:, 1] + sg[:, 3]) / 2
        seg_reach = r + reach + np.sqrt(e_x * e_x + e_y * e_y) / 2
    robot_reach = r + reach + r
    dense = pairs is None
    if not dense:
        pair_j, pair_start = pairs
    near_seg = np.empty(g, np.intp)
    near_disc = np.empty(nc + m, np.intp)  # < nc: an obstacle's disc; nc + j: robot j's
    for i in range(m):
        ns = 0
        for j in range(g):
            ddx, ddy, dist = cx[i] - seg_mx[j], cy[i] - seg_my[j], seg_reach[j]
            if ddx * ddx + ddy * ddy <= dist * dist:
                near_seg[ns] = j
                ns += 1
        nd = 0
        for j in range(nc):
            ddx, ddy, dist = cx[i] - circ[j, 0], cy[i] - circ[j, 1], r + reach + circ[j, 2]
            if ddx * ddx + ddy * ddy <= dist * dist:
                near_disc[nd] = j
                nd += 1
        if dense:
            for j in range(m):
                if exclude_self and j == i:
                    continue
                ddx, ddy = cx[i] - cx[j], cy[i] - cy[j]
                if ddx * ddx + ddy * ddy <= robot_reach * robot_reach:
                    near_disc[nd] = nc + j
                    nd += 1
        else:
            for a in range(pair_start[i], pair_start[i + 1]):
                near_disc[nd] = nc + pair_j[a]
                nd += 1
        cp, sp = cos(phi[i]), sin(phi[i])
        for q in range(nq):
            ox = cx[i] + cp * mc[q] - sp * ms[q]
            oy = cy[i] + sp * mc[q] + cp * ms[q]
            dx = cp * rc[q] - sp * rs[q]
            dy = sp * rc[q] + cp * rs[q]
            t = INFINITY
            for a in range(ns):
                j = near_seg[a]
                h = _segment_hit(ox, oy, dx, dy, seg[j, 0], seg[j, 1], seg[j, 2], seg[j, 3])
                t = t if t <= h else h
            rr = INFINITY
            for a in range(nd):
                j = near_disc[a]
                if j < nc:
                    h = _circle_hit(ox, oy, dx, dy, circ[j, 0], circ[j, 1], circ[j, 2], reach)
                else:
                    h = _circle_hit(ox, oy, dx, dy, cx[j - nc], cy[j - nc], r, reach)
                rr = rr if rr <= h else h
            t = t if t <= rr else rr
            t = t if t <= reach else reach
            if q % k == 0:
                o[i, q // k] = t
            elif not o[i, q // k] <= t:
                o[i, q // k] = t
    return out


def _cast_numpy(cx, cy, phi, rays, k, r, reach, segments, circles, exclude_self, pairs):
    """(m, S): each sensor's nearest hit among the obstacles and the other robots' discs, or
    reach, over its k rays (`pairs`: the robots' near pairs where there are too many robots
    for the dense matrix, as (j, start of each robot's run in j))."""
    m = len(cx)
    s_count = len(rays[0]) // k
    # Rays by the angle-addition formulas: two trig calls per robot, not per ray.
    cphi, sphi = np.cos(phi)[:, None], np.sin(phi)[:, None]
    mc, ms, rc, rs = rays
    ox, oy = cx[:, None] + cphi * mc - sphi * ms, cy[:, None] + sphi * mc + cphi * ms  # (n', Q)
    dx, dy = cphi * rc - sphi * rs, sphi * rc + cphi * rs

    # Broad phase: anything hit lies within r + range_max of the robot's centre, so only
    # (robot, edge) and (robot, disc) pairs whose bounding circles come that close are cast.
    t_seg = np.full(ox.shape, np.inf)
    if len(segments):
        mx, my = (segments[:, 0] + segments[:, 2]) / 2, (segments[:, 1] + segments[:, 3]) / 2
        ex, ey = segments[:, 2] - segments[:, 0], segments[:, 3] - segments[:, 1]
        i, j = np.nonzero(_within(cx, cy, mx, my, r + reach + np.sqrt(ex * ex + ey * ey) / 2))
        t_seg = _pair_min(i, _segment_hits(ox[i], oy[i], dx[i], dy[i], segments[j][:, None, :]),
                          m)
    discs = np.vstack([circles, np.column_stack([cx, cy, np.full(m, r)])])
    if pairs is None:  # a few robots: every disc against every robot at once
        near = _within(cx, cy, discs[:, 0], discs[:, 1], r + reach + discs[:, 2])
        if exclude_self:
            near[np.arange(m), len(circles) + np.arange(m)] = False
        i, j = np.nonzero(near)
    else:  # the obstacles' discs all against all (they are few), the robots' near pairs
        i, j = np.nonzero(_within(cx, cy, circles[:, 0], circles[:, 1],
                                  r + reach + circles[:, 2]))
        rj, start = pairs
        ri = np.repeat(np.arange(m), np.diff(start))
        if len(ri):
            i, j = np.concatenate([i, ri]), np.concatenate([j, rj + len(circles)])
            by = np.lexsort((j, i))  # by robot, then disc: as the matrix's nonzero() has them
            i, j = i[by], j[by]
    if len(i):
        t_disc = _pair_min(i, _circle_hits(ox[i], oy[i], dx[i], dy[i], discs[j][:, None, :],
                                           reach), m)
        t_seg = np.minimum(t_seg, t_disc)
    return np.minimum(t_seg, reach).reshape(m, s_count, k).min(axis=2)


# compiled, one ray at a time; plain Python, numpy's arrays (a loop in Python is slower)
_cast = _cast_scalar if cython.compiled else _cast_numpy


def ir_readings(poses, body: Body, segments, circles, rng=None, rays_per_sensor: int = 3,
                exclude_self: bool = True, active=None) -> np.ndarray:
    """(N, S) IR ranges of every robot, in metres from its rim, in [range_min, range_max].

    Each sensor sits on the rim at its mounting angle and casts `rays_per_sensor` rays over
    its width; it reads the nearest hit among obstacles and the other robots' discs, and
    range_max when it sees nothing. Robots outside `active` are not in the world: they are
    not seen, and their rows read range_max. With rng and body.noise > 0, a reading that saw
    something gets relative Gaussian noise (std = noise * d) and is clipped again.
    """
    poses = np.asarray(poses, float).reshape(-1, 3)
    segments = np.asarray(segments, float).reshape(-1, 4)
    circles = np.asarray(circles, float).reshape(-1, 3)
    n, r, reach = len(poses), body.radius, body.range_max
    s_count, k = len(body.sensor_angles), int(rays_per_sensor)
    if k < 1:
        raise ValueError("rays_per_sensor: must be >= 1")
    if active is None:  # everyone: the columns themselves, not copies picked row by row
        idx = None
        cx, cy, phi = poses[:, 0], poses[:, 1], poses[:, 2]
    else:
        idx = np.flatnonzero(np.asarray(active, bool).reshape(n))
        cx, cy, phi = poses[idx, 0], poses[idx, 1], poses[idx, 2]
    m = len(cx)
    key = (tuple(body.sensor_angles), body.sensor_width, r, k)
    rays = _rays_rw(*key) if cython.compiled else _rays(*key)
    if cython.compiled:
        cx, cy, phi = loop_array(cx), loop_array(cy), loop_array(phi)
        segments, circles = loop_array(segments), loop_array(circles)
    pairs = None
    if m > neighbours.DENSE_MAX:
        rj, ri = neighbours.close_pairs(cx, cy, r + reach + r, self_pairs=not exclude_self)[::-1]
        pairs = (rj, np.searchsorted(ri, np.arange(m + 1)))
    d = _cast(cx, cy, phi, rays, k, r, reach, segments, circles, exclude_self, pairs)
    if len(segments):  # no solid to be buried in otherwise
        d[_buried(cx, cy, *_mounts(cx, cy, phi, rays, k), r, segments)] = 0.0
    d = np.clip(d, body.range_min, reach)
    if rng is not None and body.noise > 0:
        z = rng.standard_normal(d.shape)  # drawn for every reading, so the stream is stable
        d = np.where(d < reach, np.clip(d * (1 + body.noise * z), body.range_min, reach), d)
    if idx is None:
        return d
    out = np.full((n, s_count), reach)
    out[idx] = d
    return out


def vision_reading(follower, leader, rng=None, dist_err: float = 0.10,
                   bearing_err: float = 0.05) -> tuple[float, float]:
    """(distance, bearing) of the leader as the follower's camera measures them.

    bearing is the leader's direction in the follower's frame, in (-pi, pi]. Sect. 5.3 quotes
    maximum errors of 10 % in distance and 5 % in direction; they are taken as bounded uniform
    noise: distance * (1 + U(-dist_err, dist_err)) and bearing + U(-1, 1) * bearing_err * pi,
    i.e. 5 % of a half turn, at most 9 deg. With rng None the reading is exact.
    """
    d, b = vision_readings(np.array([follower, leader], float), np.array([1, -1]), rng,
                           dist_err, bearing_err)
    return float(d[0]), float(b[0])


def vision_readings(poses, leaders, rng=None, dist_err: float = 0.10, bearing_err: float = 0.05):
    """(distances (N,), bearings (N,)) of each robot's leader, as `vision_reading`.

    leaders[i] is the row in poses of robot i's leader, or -1 for none (reads NaN). With rng,
    two uniforms are drawn per robot, whether it has a leader or not.
    """
    poses = np.asarray(poses, float).reshape(-1, 3)
    leaders = np.asarray(leaders, int).reshape(len(poses))
    has = leaders >= 0
    lead = poses[np.where(has, leaders, 0)]
    ddx, ddy = lead[:, 0] - poses[:, 0], lead[:, 1] - poses[:, 1]
    dist = np.sqrt(ddx * ddx + ddy * ddy)
    bearing = np.arctan2(ddy, ddx) - poses[:, 2]
    if rng is not None:
        u = rng.uniform(-1.0, 1.0, size=(2, len(poses)))
        dist = dist * (1 + dist_err * u[0])
        bearing = bearing + bearing_err * np.pi * u[1]
    bearing = wrap_angle(bearing)
    return np.where(has, dist, np.nan), np.where(has, bearing, np.nan)


def camera(poses, radius: float, view_range: float, rng=None, dist_err: float = 0.10,
           bearing_err: float = 0.05, present=None, segments=None, circles=None):
    """What each robot's omnidirectional camera sees of the others: (seen (N, N) bool,
    distances (N, N), bearings (N, N)); row i is robot i's camera, column j robot j's blob.

    Robot j is seen by i when it is present, within view_range (centre to centre), not
    wholly hidden behind a nearer robot (a blob partly in view is still found: robots are
    discs of `radius`, and j is hidden when a nearer disc covers all of its angular width as
    i sees it), and, when segments/circles are given, when the line of sight between their
    centres meets no obstacle (obstacles hide nothing unless a scenario says so: the paper's
    arena has shallow ones the camera looks over). Each blob carries Sect. 5.3's errors as
    `vision_reading` does; with rng, two uniforms are drawn for every pair whether it is
    seen or not, so that the stream of a run does not depend on who hides whom.
    """
    p = np.asarray(poses, float).reshape(-1, 3)
    n = len(p)
    here = np.ones(n, bool) if present is None else np.asarray(present, bool)
    dx = p[None, :, 0] - p[:, None, 0]  # (i, j): from i to j
    dy = p[None, :, 1] - p[:, None, 1]
    dist = np.hypot(dx, dy)
    seen = here[:, None] & here[None, :] & ~np.eye(n, dtype=bool) & (dist <= view_range)
    if n > 2 and seen.any():
        # k hides j from i when it is nearer and its angular half-width, as i sees it,
        # covers j's direction plus j's own half-width
        with np.errstate(divide="ignore", invalid="ignore"):
            ux, uy = dx / dist, dy / dist
            along = ux[:, :, None] * dx[:, None, :] + uy[:, :, None] * dy[:, None, :]  # i, j, k
            off = np.abs(ux[:, :, None] * dy[:, None, :] - uy[:, :, None] * dx[:, None, :])
            half = np.arcsin(np.clip(radius / dist, 0.0, 1.0))  # (i, j) and (i, k) alike
            apart = np.arctan2(off, along)
        blocks = ((along > 0) & (dist[:, None, :] < dist[:, :, None])
                  & (apart + half[:, :, None] <= half[:, None, :]) & here[None, None, :])
        idx = np.arange(n)
        blocks[:, idx, idx] = False  # j does not hide itself
        blocks[idx, :, idx] = False  # nor does the viewer
        seen &= ~blocks.any(axis=2)
    if segments is not None and len(segments) and seen.any():
        ii, jj = np.nonzero(seen)
        hit = _segment_hits(p[ii, 0:1], p[ii, 1:2], dx[ii, jj][:, None], dy[ii, jj][:, None],
                            segments)  # in units of the sight line's length
        seen[ii[(hit < 1.0).any(axis=1)], jj[(hit < 1.0).any(axis=1)]] = False
    if circles is not None and len(circles) and seen.any():
        ii, jj = np.nonzero(seen)
        cx, cy, r = circles[:, 0], circles[:, 1], circles[:, 2]
        wx, wy = cx[None, :] - p[ii, 0:1], cy[None, :] - p[ii, 1:2]
        ex, ey = dx[ii, jj][:, None], dy[ii, jj][:, None]
        s = np.clip((wx * ex + wy * ey) / (ex * ex + ey * ey), 0.0, 1.0)
        near = np.hypot(wx - s * ex, wy - s * ey) < r[None, :]
        seen[ii[near.any(axis=1)], jj[near.any(axis=1)]] = False
    bearing = np.arctan2(dy, dx) - p[:, None, 2]
    if rng is not None:
        u = rng.uniform(-1.0, 1.0, size=(2, n, n))
        dist = dist * (1 + dist_err * u[0])
        bearing = bearing + bearing_err * np.pi * u[1]
    return seen, dist, wrap_angle(bearing)
