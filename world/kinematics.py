"""Differential-drive kinematics: the unicycle step, wheels, odometry and contacts.

Poses are float arrays (N, 3) of [x, y, phi] in the world frame, phi in (-pi, pi].
"""

from __future__ import annotations

import numpy as np

from world import neighbours
from world.obstacles import disc_clearance, pairwise_clearance

try:
    import cython
except ImportError:  # plain Python, no Cython installed: its decorators, doing nothing
    from swarm import cython_shim as cython

if cython.compiled:  # C's own: the functions numpy's and Python's math call, the same numbers
    from cython.cimports.libc.math import INFINITY, cos, fabs, sin, sqrt
else:
    from math import cos, fabs, sin, sqrt
    from math import inf as INFINITY

_TOL = 1e-12  # m; a gap that shrinks by less than this is not a new collision
# compiled, the world steps its robots one at a time (free_step) where it is cheaper than
# numpy's arrays; as plain Python a loop would be slower, and the arrays are used
SCALAR = bool(cython.compiled)
TWO_PI = 2 * np.pi


def loop_array(a) -> np.ndarray:
    """a as a writeable float array, which is what a compiled loop takes (a typed memoryview
    of a read-only array is refused); copied only where it is read-only."""
    a = np.asarray(a, float)
    return a if a.flags.writeable else a.copy()


def wrap_angle(a):
    """Angles wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a, float), 2 * np.pi)


def unicycle_step(poses, speed, omega, dt: float) -> np.ndarray:
    """One forward-Euler step, as the paper integrates: position with the old heading."""
    poses = np.asarray(poses, float)
    phi = poses[..., 2]
    out = np.empty_like(poses)
    out[..., 0] = poses[..., 0] + speed * np.cos(phi) * dt
    out[..., 1] = poses[..., 1] + speed * np.sin(phi) * dt
    out[..., 2] = wrap_angle(phi + omega * dt)
    return out


def wheel_speeds(v, omega, wheel_base: float):
    """(v_left, v_right) of Appendix A, eqs. (45)-(46)."""
    half = wheel_base / 2 * np.asarray(omega, float)
    return v - half, v + half


def saturate(v, omega, wheel_base: float, max_speed: float):
    """(v, omega) scaled together so that no wheel exceeds max_speed; the curvature is kept."""
    v, omega = np.asarray(v, float), np.asarray(omega, float)
    vl, vr = wheel_speeds(v, omega, wheel_base)
    fastest = np.maximum(np.abs(vl), np.abs(vr))
    scale = np.where(fastest > max_speed, max_speed / np.maximum(fastest, 1e-300), 1.0)
    return v * scale, omega * scale


def odometry(ds_true, dphi_true, rng=None, scale_err: float = 0.0, bias_per_m: float = 0.0,
             noise: float = 0.0):
    """(ds, dphi) as a robot's wheel encoders report a true move (ds_true, dphi_true).

    scale_err: relative error of the distance (a wrong wheel radius), systematic.
    bias_per_m: heading drift in rad per metre travelled (unequal wheels), systematic.
    noise: relative std of each increment; the heading also gets `noise` rad per metre of
    travel, so a straight run drifts too. With all three zero the report is exact and rng
    may be None.
    """
    ds_true, dphi_true = np.asarray(ds_true, float), np.asarray(dphi_true, float)
    dist = np.abs(ds_true)
    ds = ds_true * (1.0 + scale_err)
    dphi = dphi_true + bias_per_m * dist
    if noise > 0:
        if rng is None:
            raise ValueError("odometry: noise > 0 needs a numpy Generator")
        ds = ds + noise * dist * rng.standard_normal(ds.shape)
        dphi = dphi + noise * (np.abs(dphi_true) + dist) * rng.standard_normal(dphi.shape)
    return ds, dphi


def resolve_contacts(old, new, radius: float, segments, circles, active_mask=None):
    """(poses, collided): new poses with every move into a collision undone.

    A robot whose new disc would overlap an obstacle, or another robot's disc, keeps its old
    position (its new heading stands) and is flagged. Overlaps that already existed block
    only moves that deepen them, so a robot can back out of one (a moving obstacle may have
    run into it). When two robots meet, both are flagged and the ones that moved stay back;
    undoing a move can put a robot in another's way, so this repeats until nothing changes.
    Robots outside `active_mask` are not in the world: they neither move back nor block.
    """
    old, new = np.asarray(old, float), np.asarray(new, float)
    n = len(new)
    active = np.ones(n, bool) if active_mask is None else np.asarray(active_mask, bool)
    out = new.copy()
    collided = np.zeros(n, bool)

    # no obstacles: nothing to hit but each other
    gap_new = (disc_clearance(new[:, :2], radius, segments, circles)
               if len(segments) or len(circles) else None)
    hit = active & (gap_new < 0) if gap_new is not None else None
    if hit is not None and hit.any():  # only these need their old clearance
        idx = np.flatnonzero(hit)
        gap_old = disc_clearance(old[idx, :2], radius, segments, circles)
        bad = idx[gap_new[idx] < np.minimum(gap_old, 0.0) - _TOL]
        out[bad, :2] = old[bad, :2]
        collided[bad] = True

    ai = np.flatnonzero(active)
    if len(ai) < 2:
        return out, collided
    if len(ai) <= neighbours.DENSE_MAX:  # a few robots: the whole gap matrix, at once
        def gaps(p):
            return pairwise_clearance(p, radius)

        def involved(bad):
            return bad.any(axis=1)
    else:
        # Robot pairs: each robot ends this tick at its old or its new place, so only pairs
        # whose new places are within 2 radii plus the two longest moves can touch; their
        # gaps are the matrix's, the same numbers, without the other pairs.
        step = np.hypot(new[ai, 0] - old[ai, 0], new[ai, 1] - old[ai, 1]).max()
        ci, cj = neighbours.close_pairs(new[ai, 0], new[ai, 1], 2 * radius + 2 * step + 1e-6,
                                        self_pairs=False)

        def gaps(p):
            dx, dy = p[ci, 0] - p[cj, 0], p[ci, 1] - p[cj, 1]
            return np.sqrt(dx * dx + dy * dy) - 2 * radius

        def involved(bad):
            out = np.zeros(len(ai), bool)
            out[ci[bad]] = True
            return out

    gap = gaps(out[ai, :2])
    if not (gap < 0).any():  # the usual tick: nobody touches anybody
        return out, collided
    limit = np.minimum(gaps(old[ai, :2]), 0.0) - _TOL
    moved = np.any(out[ai, :2] != old[ai, :2], axis=1)
    while True:
        touching = involved((gap < 0) & (gap < limit))
        collided[ai[touching]] = True
        back = touching & moved
        if not back.any():
            return out, collided
        out[ai[back], :2] = old[ai[back], :2]
        moved &= ~back
        gap = gaps(out[ai, :2])


@cython.boundscheck(False)
@cython.wraparound(False)
@cython.locals(poses=cython.double[:, :], speed=cython.double[:], omega=cython.double[:],
               here=cython.uchar[:], seg=cython.double[:, :], circ=cython.double[:, :],
               v=cython.double[:], w=cython.double[:], new=cython.double[:, :],
               dt=cython.double, wheel_base=cython.double, max_speed=cython.double,
               radius=cython.double, n=cython.Py_ssize_t, g=cython.Py_ssize_t,
               nc=cython.Py_ssize_t, i=cython.Py_ssize_t, j=cython.Py_ssize_t,
               active=cython.Py_ssize_t, half=cython.double, vl=cython.double,
               vr=cython.double, fastest=cython.double, scale=cython.double,
               phi=cython.double, a=cython.double, px=cython.double, py=cython.double,
               gap=cython.double, best=cython.double, ax=cython.double, ay=cython.double,
               bx=cython.double, by=cython.double, ex=cython.double, ey=cython.double,
               wx=cython.double, wy=cython.double, ee=cython.double, u=cython.double,
               qx=cython.double, qy=cython.double, q=cython.double, side=cython.double,
               wind=cython.int, dx=cython.double, dy=cython.double, c=cython.double,
               pi=cython.double, two_pi=cython.double)
def free_step(poses, speed, omega, dt, wheel_base, max_speed, radius, segments, circles, here,
              v, w, new):
    """`saturate` and `unicycle_step` of every robot into v, w and new (the robots not
    `here` left where they are), one robot at a time and with the same arithmetic: the same
    numbers. True when no robot here touches an obstacle or another robot here at its new
    place, so that `resolve_contacts` would leave every move as it is; False when it must
    look (it is then called on these very numbers)."""
    n, g, nc = poses.shape[0], segments.shape[0], circles.shape[0]
    seg, circ = segments, circles
    pi, two_pi = np.pi, TWO_PI
    active = 0
    for i in range(n):
        half = wheel_base / 2 * omega[i]
        vl, vr = speed[i] - half, speed[i] + half
        fastest = fabs(vl) if fabs(vl) >= fabs(vr) else fabs(vr)
        if fastest > max_speed:
            scale = max_speed / (fastest if fastest >= 1e-300 else 1e-300)
        else:
            scale = 1.0
        v[i], w[i] = speed[i] * scale, omega[i] * scale
        if not here[i]:
            new[i, 0], new[i, 1], new[i, 2] = poses[i, 0], poses[i, 1], poses[i, 2]
            continue
        active += 1
        phi = poses[i, 2]
        new[i, 0] = poses[i, 0] + v[i] * cos(phi) * dt
        new[i, 1] = poses[i, 1] + v[i] * sin(phi) * dt
        a = pi - (phi + w[i] * dt)
        new[i, 2] = pi - a % two_pi  # wrap_angle
    for i in range(n):  # disc_clearance at the new places: only its sign counts here
        if not here[i]:
            continue
        px, py = new[i, 0], new[i, 1]
        gap = INFINITY
        if g:
            best, wind = INFINITY, 0
            for j in range(g):
                ax, ay, bx, by = seg[j, 0], seg[j, 1], seg[j, 2], seg[j, 3]
                ex, ey = bx - ax, by - ay
                wx, wy = px - ax, py - ay
                ee = ex * ex + ey * ey
                ee = ee if ee >= 1e-300 else 1e-300
                u = (wx * ex + wy * ey) / ee
                u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)  # squared below: no -0.0 shows
                qx, qy = wx - u * ex, wy - u * ey
                q = qx * qx + qy * qy
                best = best if best <= q else q
                side = (bx - ax) * (py - ay) - (by - ay) * (px - ax)
                if ay <= py and by > py and side > 0:
                    wind += 1
                elif by <= py and ay > py and side < 0:
                    wind -= 1
            gap = -sqrt(best) if wind != 0 else sqrt(best)
        if nc:
            best = INFINITY
            for j in range(nc):
                dx, dy = px - circ[j, 0], py - circ[j, 1]
                c = sqrt(dx * dx + dy * dy) - circ[j, 2]
                best = best if best <= c else c
            gap = gap if gap <= best else best
        if gap - radius < 0:
            return False
    if active < 2:
        return True
    for i in range(n):  # pairwise_clearance of the robots here
        if not here[i]:
            continue
        for j in range(i + 1, n):
            if here[j]:
                dx, dy = new[i, 0] - new[j, 0], new[i, 1] - new[j, 1]
                if sqrt(dx * dx + dy * dy) - 2 * radius < 0:
                    return False
    return True


@cython.boundscheck(False)
@cython.wraparound(False)
@cython.locals(old=cython.double[:, :], new=cython.double[:, :], v=cython.double[:],
               odom=cython.double[:, :], enc=cython.double[:, :], dt=cython.double,
               scale_err=cython.double, bias=cython.double, i=cython.Py_ssize_t,
               ds_true=cython.double, a=cython.double, pi=cython.double,
               two_pi=cython.double, grow=cython.double)
def free_odometry(old, new, v, dt, scale_err, bias, odom, enc):
    """`odometry` of a tick where nobody was held back (each moved v dt), into odom, and
    added to the encoder counts enc: wrap_angle, odometry and the sum one robot at a time,
    with their arithmetic (scale error and heading bias; no noise)."""
    pi, two_pi = np.pi, TWO_PI
    grow = 1.0 + scale_err
    for i in range(old.shape[0]):
        ds_true = v[i] * dt
        a = pi - (new[i, 2] - old[i, 2])
        odom[i, 0] = ds_true * grow
        odom[i, 1] = (pi - a % two_pi) + bias * fabs(ds_true)
        enc[i, 0] += odom[i, 0]
        enc[i, 1] += odom[i, 1]
