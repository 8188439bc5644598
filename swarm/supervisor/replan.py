"""Re-planning S when robots fail or join (beyond the paper, which reassigns by hand).

`reassign` keeps the shape with the failed robots' slots left empty, as S_hex3 does:
survivors keep their slots and, where their leader still lives, their rows; a failed lead
is replaced by the survivor nearest its slot; each orphan takes a new leader among the
survivors already linked to the lead robot, near it and preferably ahead of it, with the
shortest chain. `reshape` puts the survivors on a regular shape of their number, as S_penta
does, choosing who goes where by minimal total travel (Hungarian assignment).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linear_sum_assignment

from swarm import formation as fm


def _rooted(rows: dict[int, fm.Row], lead: int) -> dict[int, int]:
    """Robots whose leader chain reaches the lead through `rows`, with their depth."""
    depth = {lead: 0}
    changed = True
    while changed:
        changed = False
        for i, r in rows.items():
            if i not in depth and r.leader in depth:
                depth[i] = depth[r.leader] + 1
                changed = True
    return depth


def reassign(current: fm.Formation, design_slots: dict[int, tuple[float, float]],
             active: set[int], stop: float | None = None) -> fm.Formation | None:
    """S for the `active` robots on the design's slots; None if no robot of it is active.
    Robots in `active` that the current S lacks (joiners) are fitted back onto their slots."""
    members = [i for i in design_slots if i in active]
    if not members:
        return None
    lead = current.lead
    stop = current.rows[lead].l if stop is None else stop
    if lead not in active:
        lx, ly = design_slots[lead]
        lead = min(members, key=lambda i: (math.hypot(design_slots[i][0] - lx,
                                                      design_slots[i][1] - ly), i))
    rows = {i: r for i, r in current.rows.items()
            if i in active and i != lead and r.leader in active}
    rows[lead] = fm.Row(0, 0.0, stop)
    depth = _rooted(rows, lead)
    # front to back: a robot whose leader lives keeps its row once that leader is linked
    # to the lead again; an orphan (or a joiner) takes a new leader
    todo = sorted((i for i in members if i not in depth),
                  key=lambda i: (-design_slots[i][0], abs(design_slots[i][1]), i))
    for i in todo:
        if i in depth:
            continue
        keep = rows.get(i)
        if keep is not None and keep.leader in depth:
            depth[i] = depth[keep.leader] + 1
        else:
            j = fm.pick_leader(i, design_slots, depth)
            rows[i] = fm.row_between(i, j, design_slots)
            depth[i] = depth[j] + 1
        depth.update({k: d for k, d in _rooted(rows, lead).items() if k not in depth})
    return fm.Formation({i: rows[i] for i in members}, current.name)


def reshape(current: fm.Formation, active: set[int], poses: dict[int, tuple],
            spacing: float | None = None, heading: float | None = None) -> fm.Formation | None:
    """S putting the active robots of the team on a regular polygon (a column for two), with
    the slots placed where the team stands and who goes where chosen by least total travel."""
    members = sorted(i for i in current.rows if i in active)
    if not members:
        return None
    n = len(members)
    spacing = spacing or current.spacing() or 1.5
    stop = current.rows[current.lead].l
    shape = fm.generate("polygon" if n >= 3 else "column", n, spacing, stop)
    slots = shape.slots()  # ids 1..n, lead 1 at the origin
    have = [i for i in members if i in poses]
    if len(have) < n:  # no positions known: keep robot order
        mapping = dict(zip(sorted(slots), members, strict=True))
    else:
        # lay the shape over the team: centroid on the survivors' centroid, facing their
        # mean heading; then least total travel decides who goes where (and who leads), so
        # that robots do not cross each other's paths to reach their slots
        if heading is None:
            heading = math.atan2(np.mean([math.sin(poses[i][2]) for i in members]),
                                 np.mean([math.cos(poses[i][2]) for i in members]))
        c, s = math.cos(heading), math.sin(heading)
        order = sorted(slots)
        mx = np.mean([slots[k][0] for k in order])
        my = np.mean([slots[k][1] for k in order])
        ax = float(np.mean([poses[i][0] for i in members]))
        ay = float(np.mean([poses[i][1] for i in members]))
        world = np.array([(ax + c * (slots[k][0] - mx) - s * (slots[k][1] - my),
                           ay + s * (slots[k][0] - mx) + c * (slots[k][1] - my)) for k in order])
        pos = np.array([poses[i][:2] for i in members])
        cost = np.linalg.norm(pos[:, None, :] - world[None, :, :], axis=2)
        r, cidx = linear_sum_assignment(cost)
        mapping = {order[cidx[k]]: members[r[k]] for k in range(n)}
    new_slots = {mapping[k]: slots[k] for k in slots}
    return fm.from_slots(new_slots, lead=mapping[1], stop=stop,
                         name=f"{'polygon' if n >= 3 else 'column'}-{n}")
