"""Who takes which row of S: assignment of robots to slots from where they stand.

Pure numpy/scipy, no transport, so that the supervisor, a one-process loop or a test calls
the very same functions.

- The slots of a team are placed in the world at the lead robot's position, the shape facing
  the team's heading: toward the team's target when it has one that is not close, else the
  lead robot's own heading. The lead role is not assigned: the lead stays the robot S names
  (the scenario's choice, and the robot the paper's experiments single out); only the
  followers are matched to the followers' slots. The shape (the rows) is kept; the ids change.
- The matching minimises the largest travel first, then the sum of travels among the
  matchings with that largest travel (bottleneck, then sum, as CAPT does): the robot furthest
  from any slot does not get further, and no two robots' paths cross needlessly.
- `StallWatch`: a team that is not formed, with a follower away from its slot that has made
  no progress for a while, gets its followers matched again (a robot held on the wrong side
  of the team by the others' bodies stays there otherwise, a stable wrong configuration).
  It acts only on the poses it is given, at the times it is called: called on the truth of
  fixed ticks, it is deterministic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from swarm import formation as fm

# The lengths below are for the paper's 30 cm robots; every other body scales them by its
# diameter (length_scale). In metres at Khepera scale (5.5 cm bodies, 15 cm rows) a swap had
# to cut 0.3 m, two rows, and 18 of 20 Khepera starts kept their ids, slots crossed
REFERENCE_DIAMETER = 0.30  # m
FAR_TARGET = 1.0  # m: a target nearer the lead robot than this gives no heading
# m: a largest travel within this of the least possible is as good (the sum decides): the
# strict bottleneck would trade a centimetre off the longest path for metres on the others
SLACK = 0.05
# m: a matching is taken only if it cuts the largest travel or the sum by more than this.
# Travel is not time to formation: from a line start matched to the slots, swapping two
# robots on one side (S_hexagon's 2 and 4) cuts the sum by 0.14 m and forms 2.3 s later
GAIN = 0.3
BIG = 1e12


def bottleneck_sum(cost: np.ndarray, slack: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of a matching of every row (robot) to a distinct column (slot), rows <=
    columns: the smallest possible largest cost (give or take `slack`), and among those the
    smallest sum. Ties go to the diagonal (robot k keeps slot k), so a matching that changes
    nothing stays as it is."""
    from scipy.optimize import linear_sum_assignment  # half a second: only when matching

    cost = np.asarray(cost, dtype=float)
    n, m = cost.shape
    if n == 0:
        return np.zeros(0, int), np.zeros(0, int)
    if n > m:
        raise ValueError(f"{n} robots for {m} slots")
    # a hair on every off-diagonal entry: equal costs prefer keeping the slot one has
    tie = np.ones((n, m)) * 1e-9
    tie[np.arange(n), np.arange(n)] = 0.0
    values = np.unique(cost)
    lo, hi = 0, len(values) - 1  # values[hi] is always feasible (every edge allowed)
    while lo < hi:
        mid = (lo + hi) // 2
        allowed = cost <= values[mid] + 1e-12
        r, c = linear_sum_assignment(np.where(allowed, 0.0, 1.0))
        if allowed[r, c].all():
            hi = mid
        else:
            lo = mid + 1
    limit = values[lo] + slack + 1e-12
    r, c = linear_sum_assignment(np.where(cost <= limit, cost + tie, BIG))
    return r, c


def length_scale(robot: str) -> float:
    """The lengths of this module for a platform: 1 for a 30 cm body."""
    from swarm.bodies import body

    return body(robot).diameter / REFERENCE_DIAMETER


def heading_of(lead_pose, target, scale: float = 1.0) -> float:
    """The direction the team's shape faces: toward a target that is not close, else the
    lead robot's heading."""
    if target is not None:
        dx, dy = target[0] - lead_pose[0], target[1] - lead_pose[1]
        if math.hypot(dx, dy) > FAR_TARGET * scale:
            return math.atan2(dy, dx)
    return float(lead_pose[2])


def placed_slots(f: fm.Formation, lead_pose, heading: float) -> dict[int, tuple[float, float]]:
    """Every robot's slot in the world: the lead robot's position, the shape facing `heading`."""
    return fm.world_slots(f, (lead_pose[0], lead_pose[1], heading))


def rename(f: fm.Formation, mapping: dict[int, int]) -> fm.Formation:
    """The same rows with robot ids renamed by `mapping` (old -> new; unnamed ids stay), in
    id order."""
    mm = {i: mapping.get(i, i) for i in f.rows}
    mm[0] = 0
    rows = {mm[i]: fm.Row(mm[r.leader], r.dpsi, r.l) for i, r in f.rows.items()}
    return fm.Formation({i: rows[i] for i in sorted(rows)}, f.name)


@dataclass(frozen=True)
class Assignment:
    formation: fm.Formation
    mapping: dict[int, int]  # slot owner in the old S -> robot that takes its row; changes only
    worst: float  # m, the largest travel after
    worst_before: float  # m, ... with the ids as they were
    total: float = 0.0  # m, the sum of travels after
    total_before: float = 0.0  # m, ... with the ids as they were

    def better_by(self, gain: float) -> bool:
        """Whether the new matching cuts the largest travel or the sum by more than `gain`."""
        return bool(self.mapping) and (self.worst < self.worst_before - gain or
                                       self.total < self.total_before - gain)


def assign_followers(f: fm.Formation, poses: dict, target=None,
                     scale: float = 1.0) -> Assignment | None:
    """Match the followers of `f` to its followers' slots by their poses (x, y, phi, ...);
    None when the lead robot or a follower has no pose. `scale`: length_scale's."""
    lead = f.lead
    followers = [i for i in f.rows if i != lead]
    if lead not in poses or any(i not in poses for i in followers):
        return None
    slots = placed_slots(f, poses[lead], heading_of(poses[lead], target, scale))
    if not followers:
        return Assignment(f, {}, 0.0, 0.0)
    pos = np.array([poses[i][:2] for i in followers], dtype=float)
    sl = np.array([slots[i] for i in followers], dtype=float)
    cost = np.linalg.norm(pos[:, None, :] - sl[None, :, :], axis=2)
    r, c = bottleneck_sum(cost, SLACK * scale)
    mapping = {followers[c[k]]: followers[r[k]] for k in range(len(r))
               if followers[c[k]] != followers[r[k]]}
    worst, before = float(cost[r, c].max()), float(np.diag(cost).max())
    if before <= worst + SLACK * scale and float(np.trace(cost)) <= float(cost[r, c].sum()) + 1e-9:
        mapping = {}  # the ids as they are do as well
        r = c = np.arange(len(followers))
    return Assignment(rename(f, mapping) if mapping else f, mapping, float(cost[r, c].max()),
                      float(np.diag(cost).max()), float(cost[r, c].sum()),
                      float(np.trace(cost)))


def start_assignment(scenario) -> list[Assignment | None]:
    """Each team's assignment at the start, from the scenario's start poses: a function of
    the scenario alone (its seed included), so every run of it starts alike."""
    poses, scale = scenario.initial_poses(), length_scale(scenario.robot)
    return [assign_followers(t.formation, poses, t.target, scale) for t in scenario.teams]


def start_formations(scenario) -> list[tuple[fm.Formation, Assignment | None]]:
    """Each team's S at the start and the assignment that made it (None: as written, for
    `assign = "fixed"` or when matching changes nothing)."""
    if scenario.assign != "auto":
        return [(t.formation, None) for t in scenario.teams]
    out, gain = [], GAIN * length_scale(scenario.robot)
    for t, a in zip(scenario.teams, start_assignment(scenario), strict=True):
        ok = a is not None and a.better_by(gain)
        out.append((a.formation, a) if ok else (t.formation, None))
    return out


STALL_EVERY = 0.5  # s of sim time between two stall checks


def event_info(k: int, a: Assignment, why: str) -> dict:
    """What the `assignment` event records (scalars only, as events carry)."""
    return {"team": k + 1, "why": why, "mapping": mapping_text(a.mapping),
            "worst": round(a.worst, 4), "worst_before": round(a.worst_before, 4),
            "total": round(a.total, 4), "total_before": round(a.total_before, 4)}


def mapping_text(mapping: dict[int, int]) -> str:
    """'2>3,3>2': robot 3 takes the row robot 2 had, and robot 2 robot 3's."""
    return ",".join(f"{a}>{b}" for a, b in sorted(mapping.items()))


# --- the per-robot criterion, on leader-relative slots ------------------------------------


def stalled(history: list[tuple[float, dict[int, float]]], now: float, window: float,
            progress: float, limits: dict[int, float]) -> list[int]:
    """Followers whose error is above their limit now and came down by less than `progress`
    over the last `window` seconds (all entries of `history` are of one S)."""
    if not history or now - history[0][0] < window - 1e-9:
        return []
    past = [e for t, e in history if t <= now - window + 1e-9][-1]
    cur = history[-1][1]
    return sorted(i for i, e in cur.items()
                  if e > limits[i] and i in past and past[i] - e < progress)


def blind(f: fm.Formation, poses: dict, sight: float) -> int:
    """How many followers of `f` stand farther than `sight` from their leader."""
    if math.isinf(sight):
        return 0
    return sum(1 for i, r in f.rows.items() if r.leader and i in poses and r.leader in poses
               and math.dist(poses[i][:2], poses[r.leader][:2]) > sight)


@dataclass
class StallWatch:
    """Called at fixed times with the truth of that moment: returns the teams whose
    followers are to be matched again. State: per team the errors seen since its S last
    changed or it was last formed."""

    # s without progress. 4 s re-matched robots still on their way (a swap every 4.5 s, each
    # restarting their approach): 20 seeds of the three random-ids scenarios formed within
    # 40 s 18, 18 and 20 times with 4 s, 19, 20 and 20 with 6 s, 19, 18 and 20 with 8 s
    window: float = 6.0
    progress: float = 0.1  # m: less than this coming down in the window is no progress
    gain: float = GAIN  # m: what a new matching must cut (Assignment.better_by)
    # s: a matching that brings back rows a team left this recently is not taken. Robots in
    # transit make the nearest slots change hands back and forth; undoing a swap a few
    # seconds later only restarts the wait (seen as 2>6, then 2>6 again 4.5 s on)
    tabu: float = 12.0
    # each swap of one S makes the next wait `backoff` times longer: a team that cannot
    # settle (a wide line seen by cameras) is otherwise matched again every window, each
    # match restarting every approach
    # (on the gauntlet's tuning seeds 1-12: 75 of 96 formed and held with 1, 76 with 2)
    backoff: float = 2.0
    scale: float = 1.0  # length_scale's: progress and gain are for a 30 cm body
    # m: in vision mode the camera's range. A matching that leaves more followers than now
    # with a leader beyond it is not taken: a follower given a leader it cannot see drives
    # to where it last saw that robot, seconds or minutes ago (gauntlet tuning seeds 1-100,
    # vision: in 9 of 22 failed runs a re-match lost followers their leader so)
    sight: float = math.inf
    history: dict[int, list] = field(default_factory=dict)
    swaps: dict[int, int] = field(default_factory=dict)  # team -> swaps since its S came
    mine: dict[int, tuple] = field(default_factory=dict)  # team -> rows its last swap made
    keys: dict[int, tuple] = field(default_factory=dict)
    left: dict[int, dict[tuple, float]] = field(default_factory=dict)  # rows -> when left

    def check(self, now: float, teams: list[fm.Formation | None], poses: dict,
              targets: list) -> list[tuple[int, Assignment]]:
        out = []
        for k, f in enumerate(teams):
            if f is None or len(f.rows) < 3:  # one follower has no one to swap with
                continue
            key = tuple(sorted(f.to_wire_rows().items()))
            if self.keys.get(k) != key:  # a new S: start watching afresh
                if key != self.mine.get(k):
                    self.swaps[k] = 0
                self.keys[k], self.history[k] = key, []
            errs = fm.row_errors(f, poses)
            followers = [i for i in f.rows if i != f.lead]
            if len(errs) < len(followers):
                self.history[k] = []
                continue
            limits = {i: fm.GOOD * f.rows[i].l for i in followers}
            hist = self.history[k]
            if all(errs[i] < limits[i] for i in followers):
                hist.clear()
                continue
            hist.append((now, errs))
            window = self.window * self.backoff ** self.swaps.get(k, 0)
            while len(hist) > 1 and hist[1][0] <= now - window + 1e-9:
                hist.pop(0)
            if not stalled(hist, now, window, self.progress * self.scale, limits):
                continue
            a = assign_followers(f, poses, targets[k] if k < len(targets) else None,
                                 self.scale)
            if a is None or not a.better_by(self.gain * self.scale):
                continue
            if blind(a.formation, poses, self.sight) > blind(f, poses, self.sight):
                continue
            left = self.left.setdefault(k, {})
            back = tuple(sorted(a.formation.to_wire_rows().items()))
            if now - left.get(back, -math.inf) < self.tabu:
                continue
            left[key] = now
            self.mine[k], self.swaps[k] = back, self.swaps.get(k, 0) + 1
            hist.clear()
            out.append((k, a))
        return out
