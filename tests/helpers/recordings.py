"""The recordings tests share: a synthetic one whose numbers are known by construction, the
count of truth samples on disk, why two runs that should repeat differ, and the report's
"good formation" rule written again by hand (to check the report and the sweep against)."""

from __future__ import annotations

import math
from pathlib import Path

from swarm import messages as m
from swarm.errors import InputError
from swarm.formation import preset, world_slots
from swarm.recording import Run, samples
from swarm.supervisor.recorder import Recorder

T0 = 1_800_000_000_000_000_000  # ns: log time of sim time 0 (log time = sim time here)
DT, TICKS = 0.02, 1000  # 20 s
KILL_AT = 15.0  # robot 3 fails; robot 2 is thrown 0.5 m off its slot until 1 s after it
OBSTACLE = {"kind": "rect", "center": [11.0, 4.0], "size": [2.0, 2.0], "velocity": [0.0, 0.0]}
GAP = range(100, 103)  # ticks missing from robot 1's commands


def error_at(t: float) -> float:
    """Each follower's position error at t: 1 m falling at 0.1 m/s to 0 at 10 s."""
    return max(0.0, 1.0 - 0.1 * t)


def synthetic(path: Path, chunk_size: int = 64 * 1024) -> Path:
    """Three robots in S_triangle (spacing 1.5 m), the lead at 1 m/s along +x, the followers
    off their slots outwards by error_at(t); robot 3 killed at KILL_AT, S v2 without it."""
    rec = Recorder(path, {"scenario": "synthetic"}, chunk_size=chunk_size)
    tri = preset("triangle")
    two = {1: tri.rows[1], 2: tri.rows[2]}

    def put(key, msg, t, extra_ns=0):
        rec.write(key, msg.to_wire(), T0 + int(round(t * 1e9)) + extra_ns)

    def formation(version, rows, t):
        team = {"lead": 1, "target": (30.0, 0.0), "name": "triangle",
                "rows": {i: (r.leader, r.dpsi, r.l) for i, r in rows.items()}}
        put("swarm/formation", m.FormationMsg(version, (team,)), t)
        put("swarm/event", m.Event(t, "formation", None, {"version": version}), t, 1000)

    put("swarm/world/info", m.WorldInfo(0.0, "paper-sim", 0.3, "radio", "lockstep", DT, (1, 2, 3),
                                        (OBSTACLE,)), 0)
    formation(1, tri.rows, 0.0)
    for rid in (1, 2, 3):
        put("swarm/event", m.Event(0.0, "robot_up", rid), 0.0, 2000 + rid)
    frozen = None
    for k in range(TICKS):
        t = k * DT
        slots = world_slots(tri, (t, 0.0, 0.0))
        e = error_at(t)
        poses = {1: (t, 0.0, 0.0, 1.0),
                 2: (slots[2][0], slots[2][1] + (0.5 if KILL_AT < t < KILL_AT + 1 else e), 0.0, 1.0),
                 3: (slots[3][0], slots[3][1] - e, 0.0, 1.0)}
        if t >= KILL_AT:
            frozen = frozen or (poses[3][0], poses[3][1], 0.0, 0.0)
            poses[3] = frozen
        put("swarm/world/truth", m.Truth(k, t, poses, ((11.0, 4.0),)), t)
        for rid in (1, 2, 3):
            if (rid == 3 and t >= KILL_AT) or (rid == 1 and k in GAP):
                continue
            put(f"swarm/robot/{rid}/cmd", m.Cmd(k, 1.0, 0.0), t, 10_000 + rid)
        fixed = k % 5 == 0  # the robots search their fixed points every 5th tick
        put("swarm/robot/2/state", m.State(k, t, 0.0, 1.0, 0.0, "oblique", 1, False, 0.0, 1.0,
                                           (0.01,) if fixed else (), (3.1,) if fixed else ()), t, 20_000)
        if k == round(KILL_AT / DT):
            put("swarm/event", m.Event(t, "kill", 3, {"source": "scenario"}), t, 30_000)
            put("swarm/event", m.Event(t, "robot_lost", 3, {"how": "scenario"}), t, 40_000_000)
            formation(2, two, t)
    end = TICKS * DT
    put("swarm/event", m.Event(end, "world_stats", None, {"ticks": TICKS}), end)
    for rid in (1, 2):  # the shutdown: not failures
        put("swarm/event", m.Event(end - DT, "robot_lost", rid, {"how": "liveliness"}), end, rid)
    rec.close()
    return path


def truth_on_disk(path: Path) -> int:
    try:
        return sum(1 for _ in samples(path, keys=["swarm/world/truth"]))
    except InputError:  # not created yet, or its magic not written yet
        return 0


def why_runs_differ(a, b, errs=()) -> str:
    """For a failed repeat: the first tick whose truth differs, each run's events (S
    versions, losses, silences) and the processes' warnings."""
    ta, tb = ([m.Truth.from_wire(s.data) for s in samples(r, ["swarm/world/truth"])] for r in (a, b))
    first = next((x.tick for x, y in zip(ta, tb, strict=False) if x != y), None)
    out = [f"first differing tick: {first} (of {len(ta)} and {len(tb)})"]
    for r in (a, b):
        evs = [m.Event.from_wire(s.data) for s in samples(r, ["swarm/event"])]
        out.append(f"{r.name}: " + "; ".join(
            f"{e.t:.2f} {e.kind} {e.robot if e.robot is not None else ''} "
            f"{e.info.get('version', '')}{e.info.get('how', '')}".rstrip() for e in evs))
    for k, err in enumerate(errs):
        out += [f"run {k}: {line}" for line in err[:40] if not line.startswith("swarm up:")]
    return "\n".join(out)


# --- "formed", by hand ----------------------------------------------------------------------
# The report's rule (tools/report.py, docs/recordings.md) written again from the paper's
# geometry, not with swarm.formation (team_good, shape_good, world_slots) or tools/report.py,
# so that a test comparing the report's times with these catches a fault in either.


def _behind(x: float, y: float, phi: float, dpsi: float, dist: float) -> tuple[float, float]:
    """The point `dist` behind-and-beside (x, y) heading phi, at dpsi off it."""
    return x - dist * math.cos(phi - dpsi), y - dist * math.sin(phi - dpsi)


def formed_by_hand(run: Run, team: int = 0, good: float = 0.10) -> list[tuple[float, bool]]:
    """(t, formed) at every truth tick. Formed: every follower of the team within `good` of
    its row's distance l of the slot its row gives it off its leader's true pose, and the
    shape whole: the mean distance of the followers from their slots placed through the
    chain from the lead robot's position, the shape turned about it to fit best, under
    `good` of the median l.
    The S is the highest version received by that tick's sim time."""
    out = []
    for tr in run.truth:
        s = max((f for at, f in run.formations if at <= tr.t + 1e-9), key=lambda f: f.version,
                default=None)
        if s is None or team >= len(s.teams):
            continue
        rows, lead = s.teams[team]["rows"], s.teams[team]["lead"]
        followers = [i for i, r in rows.items() if r[0] != 0]
        if not followers or any(i not in tr.robots or rows[i][0] not in tr.robots
                                for i in followers):
            out.append((tr.t, False))
            continue
        by_row = all(math.dist(tr.robots[i][:2], _behind(*tr.robots[rows[i][0]][:3], *rows[i][1:]))
                     < good * rows[i][2] for i in followers)
        lx, ly = tr.robots[lead][:2]
        slot = {lead: (0.0, 0.0)}
        while len(slot) < len(rows):  # down the chain, heading 0: each slot off its leader's
            for i in followers:
                if i not in slot and rows[i][0] in slot:
                    slot[i] = _behind(*slot[rows[i][0]], 0.0, *rows[i][1:])
        # the shape turned about the lead to fit best (least squares: atan2 of the summed
        # cross and dot products of slot and actual offsets)
        rel = {i: (tr.robots[i][0] - lx, tr.robots[i][1] - ly) for i in followers}
        turn = math.atan2(sum(slot[i][0] * rel[i][1] - slot[i][1] * rel[i][0] for i in followers),
                          sum(slot[i][0] * rel[i][0] + slot[i][1] * rel[i][1] for i in followers))
        c, sn = math.cos(turn), math.sin(turn)
        shape = sum(math.dist(rel[i], (c * slot[i][0] - sn * slot[i][1], sn * slot[i][0] + c * slot[i][1]))
                    for i in followers) / len(followers)
        ls = sorted(rows[i][2] for i in followers)
        median = (ls[(len(ls) - 1) // 2] + ls[len(ls) // 2]) / 2
        out.append((tr.t, by_row and shape < good * median))
    return out


def first_held(formed: list[tuple[float, bool]], hold: float = 1.0) -> float | None:
    """The first time from which `formed` is true at every tick for `hold` s of sim time."""
    since = None
    for t, ok in formed:
        since = (since if since is not None else t) if ok else None
        if since is not None and t - since >= hold - 1e-9:
            return since
    return None
