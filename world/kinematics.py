"""Differential-drive kinematics: the unicycle step, wheels, odometry and contacts.

Poses are float arrays (N, 3) of [x, y, phi] in the world frame, phi in (-pi, pi].
"""

from __future__ import annotations

import numpy as np

from world import neighbours
from world.obstacles import disc_clearance, pairwise_clearance

_TOL = 1e-12  # m; a gap that shrinks by less than this is not a new collision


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
