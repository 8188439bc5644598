"""`swarm report FILE.mcap [--json]`: the metrics of a recording (docs/recordings.md).

Rules, so that the numbers mean one thing:
- A team's time line is split where its own S changes (rows, lead or target; a new version
  that leaves the team as it was does not split it, nor one that only matches its followers
  to its slots again: `reassigned` counts those). A team is *formed* at a tick when every
  follower is within GOOD (10 %) of its own row's distance l_i of its slot, the slot placed
  by its leader's true pose (formation.team_good), and the shape is whole in the lead
  robot's frame: the mean distance of the followers from their slots, each slot placed
  through the chain from the lead's position and the shape turned about it to fit best,
  under 10 % of the median row distance (formation.shape_error; a chain bent link by link
  is not formed). In each piece `formed_at` is the first tick from which it stays formed for HOLD
  (1 s) of sim time; `held_from` the tick from which it stays formed to the end of the piece
  (at least HOLD): `held` is the verdict, formed and holding when that S ends. Errors "once
  formed" are over the rest of the piece after `formed_at`. The formation error (36), the
  mean of the followers' errors, is reported beside it.
- Clearances are surface to surface, bodies at their real size (WorldInfo diameter).
- A failure is a robot_lost event before the world's end (later ones are the shutdown). It
  failed at its kill event if there is one, else at its last truth movement; it is detected
  at the robot_lost event; the team has recovered once its error is good again (same rule).
- Re-formed after the obstacles: the way is the line from the lead robot's position at the
  start of a piece to the team's target; the *last obstacle* is the static one reaching
  farthest along it short of the target (a circle's centre plus its radius, a polygon's or
  rect's farthest corner). The team is *past* it at the first tick at which every robot of
  the team has its whole body beyond that reach; it has *re-formed* at the first tick from
  then on from which it is formed (the rule above, held 1 s), and `reformed_after_obstacles`
  is the time between the two (0 if it is formed as it comes out).
"""

from __future__ import annotations

import json
import math

import numpy as np

from agents.cycle import STATE_EVERY
from swarm import formation as fm
from swarm.recording import Run, Series, check_file, load, team_count, team_series
from world import obstacles as obs

GOOD, HOLD = fm.GOOD, 1.0
END_WINDOW = 10.0  # s: "ends formed" holds over this last stretch of a piece
MOVED = 1e-6  # m: a truth step shorter than this is standing still


def formed_at(t: np.ndarray, ok: np.ndarray, start: float, stop: float) -> float | None:
    """First tick time in [start, stop) from which `ok` (the team good, tick by tick) holds
    for HOLD seconds."""
    since = None
    for ti, good in zip(t, ok, strict=True):
        if ti < start - 1e-9 or ti >= stop - 1e-9:
            continue
        if not good:
            since = None
        elif since is None:
            since = ti
        if since is not None and ti - since >= HOLD - 1e-9:
            return float(since)
    return None


def held_from(t: np.ndarray, ok: np.ndarray, start: float, stop: float) -> float | None:
    """The tick time in [start, stop) from which `ok` holds to the end of that stretch:
    the first time it is formed for HOLD seconds after the last break, a break being a
    stretch out of formation that lasts HOLD or more (a shorter blip breaks nothing, as a
    shorter stretch in formation forms nothing). None if no forming follows the last break."""
    sel = (t >= start - 1e-9) & (t < stop - 1e-9)
    tt, oo = t[sel], ok[sel]
    if not len(tt):
        return None
    after = tt[0]
    k = 0
    while k < len(tt):
        if oo[k]:
            k += 1
            continue
        j = k
        while j < len(tt) and not oo[j]:
            j += 1
        if (tt[j] if j < len(tt) else tt[-1]) - tt[k] >= HOLD - 1e-9:
            after = tt[j] if j < len(tt) else math.inf
        k = j
    return formed_at(tt, oo, after, math.inf) if math.isfinite(after) else None


def obstacle_reach(obstacles, origin, target) -> float | None:
    """How far along the way from `origin` to `target` (m, from origin) the static obstacle
    reaching farthest short of the target reaches; None if no obstacle lies ahead, short of
    the target (moving ones are left out: they have no place to be past)."""
    o, g = np.asarray(origin, float)[:2], np.asarray(target, float)[:2]
    length = float(np.linalg.norm(g - o))
    if not length > 0:
        return None
    u = (g - o) / length
    best = None
    for ob in obstacles:
        if any(ob.velocity):
            continue
        if ob.kind == "circle":
            reach = float((np.asarray(ob.center) - o) @ u) + ob.radius
        else:
            reach = float(((ob.outline(0.0) - o) @ u).max())
        if 0.0 < reach < length and (best is None or reach > best):
            best = reach
    return best


def passed_at(t: np.ndarray, pts: np.ndarray, origin, target, reach: float,
              radius: float) -> float | None:
    """First time in `t` at which every robot (pts: ticks x robots x 2, nan where absent) is
    with its whole body (radius) beyond `reach` along the way from origin to target."""
    o, g = np.asarray(origin, float)[:2], np.asarray(target, float)[:2]
    u = (g - o) / np.linalg.norm(g - o)
    along = (pts - o) @ u - radius
    past = np.where(np.isnan(along), np.inf, along).min(axis=1) >= reach
    past &= ~np.isnan(along).all(axis=1)
    return float(t[np.argmax(past)]) if past.any() else None


def after_obstacles(run: Run, seg: dict, target, t: np.ndarray, good: np.ndarray,
                    stop: float) -> tuple[float | None, float | None]:
    """(past the last obstacle at, re-formed so many seconds later) for one piece of a
    team's time line (module docstring); (None, None) where there is no obstacle ahead."""
    if target is None or run.info is None or not run.truth:
        return None, None
    ticks = [tr for tr in run.truth if seg["t_start"] - 1e-9 <= tr.t < stop - 1e-9]
    start = next((tr for tr in ticks if seg["lead"] in tr.robots), None)
    if start is None:
        return None, None
    origin = start.robots[seg["lead"]][:2]
    reach = obstacle_reach(obs.parse_obstacles(list(run.info.obstacles)), origin, target)
    if reach is None:
        return None, None
    nan = (math.nan, math.nan)
    pts = np.array([[tr.robots[r][:2] if r in tr.robots else nan for r in seg["robots"]]
                    for tr in ticks], float)
    t_past = passed_at(np.array([tr.t for tr in ticks]), pts, origin, target, reach,
                       run.info.diameter / 2)
    if t_past is None:
        return None, None
    t0 = formed_at(t, good, t_past, stop)
    return t_past, None if t0 is None else t0 - t_past


def _team_key(team: dict) -> tuple:
    return (team["lead"], team.get("target"), tuple(sorted(team["rows"].items())))


def _shape_key(team: dict) -> tuple:
    """What stays when the supervisor only matches followers to slots again (swarm/assign.py):
    lead, target, robots, and the rows up to which follower holds which."""
    rows = team["rows"]
    return (team["lead"], team.get("target"), tuple(sorted(rows)),
            tuple(sorted((round(r[1], 9), round(r[2], 9), r[0] == 0) for r in rows.values())))


def segments(run: Run, k: int, s: Series) -> list[dict]:
    """The pieces of team k's time line, one per distinct S of that team."""
    out: list[dict] = []
    end_t = run.truth[-1].t if run.truth else 0.0
    for at, f in sorted(run.in_force(), key=lambda x: (x[0], x[1].version)):
        if k >= len(f.teams):
            continue
        team = f.teams[k]
        if out and _team_key(team) == out[-1]["_key"]:
            continue
        if out and _shape_key(team) == out[-1]["_shape"]:
            # the same team on the same slots, followers matched again: one piece, whose
            # time to formation runs on (each tick is judged against the S in force then)
            out[-1]["_key"] = _team_key(team)
            out[-1]["reassigned"] += 1
            continue
        if out:
            out[-1]["t_end"] = at
        out.append({"_key": _team_key(team), "_shape": _shape_key(team), "version": f.version,
                    "formation": team.get("name"), "lead": team["lead"],
                    "robots": sorted(team["rows"]), "t_start": at, "t_end": end_t,
                    "reassigned": 0, "_target": team.get("target")})
    for i, seg in enumerate(out):
        target = seg.pop("_target")
        del seg["_key"], seg["_shape"]
        stop = out[i + 1]["t_start"] if i + 1 < len(out) else math.inf  # half-open pieces
        sel = (s.t >= seg["t_start"] - 1e-9) & (s.t < stop - 1e-9)
        # a team of one has no row distance: NaN, without numpy's warning of an all-NaN slice
        sp = s.spacing[sel]
        spacing = float(np.nanmedian(sp)) if np.isfinite(sp).any() else math.nan
        seg.update(spacing=spacing, threshold=GOOD * spacing)
        t0 = formed_at(s.t, s.formed, seg["t_start"], stop)
        seg["formed_at"] = t0
        seg["time_to_formation"] = None if t0 is None else t0 - seg["t_start"]
        th = held_from(s.t, s.formed, seg["t_start"], stop)
        seg["held_from"], seg["held"] = th, th is not None
        seg["time_to_hold"] = None if th is None else th - seg["t_start"]
        # the per-link rule alone, for comparison with the older reports
        tl = formed_at(s.t, s.good, seg["t_start"], stop)
        seg["time_to_formation_link_rule"] = None if tl is None else tl - seg["t_start"]
        # the paper's own rule, for comparison: the mean error (36) under 10 % of the median
        # row distance (nan compares False: an undefined error is not good)
        tm = formed_at(s.t, s.relative < GOOD, seg["t_start"], stop)
        seg["time_to_formation_mean_rule"] = None if tm is None else tm - seg["t_start"]
        seg["past_obstacles_at"], seg["reformed_after_obstacles"] = after_obstacles(
            run, seg, target, s.t, s.formed, stop)
        after = sel & (s.t >= (t0 if t0 is not None else math.inf))
        e = s.error[after]
        e = e[~np.isnan(e)]
        seg["mean_error"] = float(e.mean()) if len(e) else None
        seg["max_error"] = float(e.max()) if len(e) else None
        fin = s.error[sel][~np.isnan(s.error[sel])]
        seg["final_error"] = float(fin[-1]) if len(fin) else None
        seg["good_at_end"] = bool(s.formed[sel][-1]) if sel.any() else False
        # "ends formed": formed at every sample of the piece's last 10 s
        tail = sel & (s.t >= min(stop, end_t) - END_WINDOW - 1e-9)
        seg["good_last_10s"] = bool(tail.any() and s.formed[tail].all())
        last = s.error[tail][~np.isnan(s.error[tail])]
        seg["mean_error_last_10s"] = float(last.mean()) if len(last) else None
        # the error once the piece is half over, formed or not (vision runs: the band it
        # stays in)
        half = sel & (s.t >= seg["t_start"] + (min(stop, end_t) - seg["t_start"]) / 2)
        late = s.error[half][~np.isnan(s.error[half])]
        seg["mean_error_late"] = float(late.mean()) if len(late) else None
        seg["max_error_late"] = float(late.max()) if len(late) else None
    return out


def clearances(run: Run) -> dict:
    """Minimum robot-robot and robot-obstacle gaps over the run, and overlap episodes."""
    d = run.info.diameter if run.info else 0.0
    obstacles = obs.parse_obstacles(list(run.info.obstacles)) if run.info else ()
    best = {"robot_robot": None, "robot_obstacle": None}
    overlaps: list[dict] = []
    open_: dict[tuple, dict] = {}
    for tr in run.truth:
        ids = sorted(tr.robots)
        pts = np.array([tr.robots[i][:2] for i in ids]).reshape(-1, 2)
        now: dict[tuple, float] = {}
        if len(ids) > 1:
            gap = obs.pairwise_clearance(pts, d / 2)
            a, b = np.unravel_index(np.argmin(gap), gap.shape)
            if best["robot_robot"] is None or gap[a, b] < best["robot_robot"]["min"]:
                best["robot_robot"] = {"min": float(gap[a, b]), "t": tr.t, "robots": [ids[a], ids[b]]}
            for i, j in zip(*np.nonzero(np.triu(gap < 0, 1)), strict=True):
                now[("robot", ids[i], ids[j])] = float(gap[i, j])
        if obstacles and ids:
            segs, circs = obs.geometry(obstacles, tr.t)
            gap = obs.disc_clearance(pts, d / 2, segs, circs)
            i = int(np.argmin(gap))
            if best["robot_obstacle"] is None or gap[i] < best["robot_obstacle"]["min"]:
                best["robot_obstacle"] = {"min": float(gap[i]), "t": tr.t, "robot": ids[i]}
            for i in np.nonzero(gap < 0)[0]:
                now[("obstacle", ids[i])] = float(gap[i])
        for key in list(open_):  # an episode lasts while the same bodies overlap
            if key not in now:
                overlaps.append(open_.pop(key))
        for key, g in now.items():
            ep = open_.setdefault(key, {"kind": key[0], "robots": list(key[1:]), "t_start": tr.t,
                                        "t_end": tr.t, "depth": 0.0})
            ep["t_end"], ep["depth"] = tr.t, max(ep["depth"], -g)
    overlaps += open_.values()
    return {**best, "overlaps": sorted(overlaps, key=lambda e: e["t_start"])}


def failures(run: Run, series: list[Series]) -> list[dict]:
    out = []
    live = run.live_events()
    for ev, wall in live:
        if ev.kind != "robot_lost" or ev.robot is None:
            continue
        rid = ev.robot
        kill = next(((e, w) for e, w in live if e.kind == "kill" and e.robot == rid
                     and e.t <= ev.t + 1e-9), None)
        if kill is not None:
            failed, source = kill[0].t, "kill event"
        else:
            failed, source = _last_move(run, rid, ev.t), "last truth movement"
        f = {"robot": rid, "failed_at": failed, "source": source, "detected_at": ev.t,
             "how": ev.info.get("how"), "detection_s": ev.t - failed,
             "detection_wall_ms": (wall - kill[1]) / 1e6 if kill else None,
             "team": None, "recovered_at": None, "recovery_s": None}
        for k, s in enumerate(series):
            if rid in s.pos:
                f["team"] = k + 1
                t0 = formed_at(s.t, s.formed, failed, math.inf)
                if t0 is not None:
                    f["recovered_at"], f["recovery_s"] = t0, t0 - failed
        out.append(f)
    return out


def lost(run: Run) -> list[dict]:
    """Each spell a follower spent in mode "lost", its leader neither heard (radio, beyond
    leader_timeout) nor seen (a camera's, beyond vision_hold: hidden, or out of range):
    robot, from, to (None: to the end of the run), by its recorded states."""
    out = []
    for rid, states in sorted(run.states.items()):
        start = None
        for s in states:
            if s.mode == "lost" and start is None:
                start = s.t
            elif s.mode != "lost" and start is not None:
                out.append({"robot": rid, "from": start, "to": s.t})
                start = None
        if start is not None:
            out.append({"robot": rid, "from": start, "to": None})
    return out


def _last_move(run: Run, rid: int, before: float) -> float:
    last, prev = 0.0, None
    for tr in run.truth:
        if tr.t > before + 1e-9 or rid not in tr.robots:
            break
        p = tr.robots[rid][:2]
        if prev is not None and math.hypot(p[0] - prev[0], p[1] - prev[1]) > MOVED:
            last = tr.t
        prev = p
    return last


def tick_gaps(ticks: list[int], stride: int = 1) -> dict:
    """Gaps in a key's tick sequence. A key sent every `stride` ticks (a robot's state, see
    agents.cycle.STATE_EVERY) misses a sample only where two are more than `stride` apart."""
    u = sorted(set(ticks))
    gaps = [[a + 1, b - 1] for a, b in zip(u, u[1:], strict=False) if b - a > stride]
    missing = sum((b - a - 1) // stride for a, b in zip(u, u[1:], strict=False) if b - a > stride)
    return {"first": u[0], "last": u[-1], "missing": missing,
            "duplicates": len(ticks) - len(u), "gaps": gaps[:20]}


def messages(run: Run) -> dict:
    keys = {}
    for key, n in sorted(run.counts.items()):
        keys[key] = {"count": n}
        ticks = [t.tick for t in run.truth] if key.endswith("world/truth") else run.ticks.get(key)
        if ticks:
            keys[key].update(tick_gaps(ticks, STATE_EVERY if key.endswith("/state") else 1))
    return {"total": sum(run.counts.values()), "undecodable": run.bad, "keys": keys}


def analyse(path) -> dict:
    run = load(check_file(path))
    series = [team_series(run, k) for k in range(team_count(run))]
    events = [{"t": e.t, "kind": e.kind, "robot": e.robot} for e, _ in run.live_events()
              if e.kind == "collision"]
    cl = clearances(run)
    return {
        "file": str(path), "complete": run.end.complete, "read_error": run.end.error,
        "sim_s": run.truth[-1].t if run.truth else 0.0, "ticks": len(run.truth),
        "wall_s": (run.wall[1] - run.wall[0]) / 1e9,
        "robot": run.info.robot if run.info else None,
        "diameter": run.info.diameter if run.info else None,
        "rule": {"good": GOOD, "hold_s": HOLD,
                 "per": "follower, of its own row's distance; and the shape's error (turned to "
                        "fit about the lead), of the median distance",
                 "held": "formed to the end of the S"},
        "teams": [{"team": k + 1, "segments": segments(run, k, s)} for k, s in enumerate(series)],
        "clearance": {"robot_robot": cl["robot_robot"], "robot_obstacle": cl["robot_obstacle"]},
        "collisions": {"events": events, "overlaps": cl["overlaps"]},
        "failures": failures(run, series),
        "lost": lost(run),
        "messages": messages(run),
    }


def first_and_last(rep: dict) -> tuple[list[dict], list[dict]]:
    """Each team's first and last piece of its time line (of those with followers)."""
    firsts, lasts = [], []
    for team in rep["teams"]:
        segs = [s for s in team["segments"] if s.get("spacing")]
        if segs:
            firsts.append(segs[0])
            lasts.append(segs[-1])
    return firsts, lasts


def verdict(rep: dict) -> dict:
    """A run's verdict from its report: `formed`, every team's last S formed and holding at
    its end (`held`, module docstring); `time_to_formation`, the slowest team's first forming
    in its first S, from that S's start (None if a team never formed it); `held_from`, the
    latest sim time from which a team's last S held (None unless formed)."""
    firsts, lasts = first_and_last(rep)
    ttf = [s.get("time_to_formation") for s in firsts]
    formed = bool(lasts) and all(s.get("held") for s in lasts)
    return {"formed": formed,
            "time_to_formation": max(ttf) if ttf and None not in ttf else None,
            "held_from": max(s["held_from"] for s in lasts) if formed else None}


def _clean(x):
    """JSON has no nan: undefined numbers are null."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


# --- the table ------------------------------------------------------------------------------

def _f(x, fmt: str = ".2f", unit: str = "") -> str:
    return "-" if x is None else f"{x:{fmt}}{unit}"


def render(r: dict) -> str:
    state = "complete" if r["complete"] else f"cut off ({r['read_error']}), read to its last chunk"
    out = [f"{r['file']}: {state}; {r['sim_s']:.2f} s simulated ({r['ticks']} ticks) in "
           f"{r['wall_s']:.2f} s of recording; robots {r['robot']}, {_f(r['diameter'])} m", "",
           f"Formation (formed: every follower within {100 * GOOD:.0f} % of its own row's distance of "
           f"its slot and the shape's error under {100 * GOOD:.0f} % of the median distance, for "
           f"{HOLD:g} s; held: formed to the end of that S)",
           f"  {'team':<5}{'S':>3}  {'formation':<12}{'from':>8}{'to':>8}{'spacing':>9}{'formed at':>11}"
           f"{'to form':>10}{'held from':>11}{'mean once formed':>20}{'max once formed':>20}"]

    def rel(e, sp):
        return "-" if e is None else f"{e:.3f} m ({100 * e / sp:.1f} %)"
    for team in r["teams"]:
        for g in team["segments"]:
            sp = g["spacing"] or math.nan
            out.append(f"  {team['team']:<5}{g['version']:>3}  {str(g['formation']):<12}"
                       f"{g['t_start']:>7.2f}s{g['t_end']:>7.2f}s{_f(g['spacing'], '.2f', ' m'):>9}"
                       f"{_f(g['formed_at'], '.2f', ' s'):>11}{_f(g['time_to_formation'], '.2f', ' s'):>10}"
                       f"{_f(g['held_from'], '.2f', ' s') if g['held'] else 'not held':>11}"
                       f"{rel(g['mean_error'], sp):>20}{rel(g['max_error'], sp):>20}")
    passes = [(team["team"], g) for team in r["teams"] for g in team["segments"]
              if g.get("past_obstacles_at") is not None]
    if passes:
        out += ["", "After the obstacles (the whole team past the one reaching farthest toward "
                "its target; re-formed: formed from then on, the rule above)"]
    for k, g in passes:
        tr = g["reformed_after_obstacles"]
        out.append(f"  team {k} S{g['version']}: past the last obstacle at "
                   f"{g['past_obstacles_at']:.2f} s; " + (
                       "never re-formed" if tr is None else
                       f"re-formed {tr:.2f} s later, at {g['past_obstacles_at'] + tr:.2f} s"))
    c = r["clearance"]
    rr, ro = c["robot_robot"], c["robot_obstacle"]
    out += ["", "Clearance (surface to surface)",
            "  robot-robot:    " + ("-" if rr is None else
                                    f"{rr['min']:.3f} m at t = {rr['t']:.2f} s (robots {rr['robots'][0]}"
                                    f" and {rr['robots'][1]})"),
            "  robot-obstacle: " + ("no obstacles" if ro is None else
                                    f"{ro['min']:.3f} m at t = {ro['t']:.2f} s (robot {ro['robot']})")]
    col = r["collisions"]
    out += ["", f"Collisions: {len(col['events'])} collision events, {len(col['overlaps'])} overlaps"]
    out += [f"  t = {e['t']:.2f} s: robot {e['robot']} (event)" for e in col["events"][:10]]
    out += [f"  {o['t_start']:.2f}-{o['t_end']:.2f} s: {o['kind']} overlap, robots {o['robots']}, "
            f"{o['depth']:.3f} m deep" for o in col["overlaps"][:10]]
    out += ["", "Failures" + ("" if r["failures"] else ": none")]
    for f in r["failures"]:
        wall = "" if f["detection_wall_ms"] is None else f" ({f['detection_wall_ms']:.1f} ms wall)"
        out.append(f"  robot {f['robot']} (team {f['team']}) failed at {f['failed_at']:.2f} s "
                   f"({f['source']}); lost at {f['detected_at']:.2f} s by {f['how']}: detected "
                   f"after {f['detection_s']:.2f} s{wall}; team good again "
                   + ("never" if f["recovered_at"] is None else
                      f"at {f['recovered_at']:.2f} s, {f['recovery_s']:.2f} s after the failure"))
    spells = r.get("lost", [])
    out += ["", "Lost (a follower that neither hears nor sees its leader)"
            + ("" if spells else ": none")]
    out += [f"  robot {x['robot']}: {x['from']:.2f} s to "
            + ("the end" if x["to"] is None else f"{x['to']:.2f} s") for x in spells[:20]]
    m = r["messages"]
    out += ["", f"Messages: {m['total']} samples on {len(m['keys'])} keys, {m['undecodable']} undecodable",
            f"  {'key':<28}{'count':>7}{'ticks':>14}{'missing':>9}  gaps"]
    for key, k in m["keys"].items():
        ticks = f"{k['first']}-{k['last']}" if "first" in k else "-"
        gaps = ", ".join(f"{a}-{b}" if a != b else str(a) for a, b in k.get("gaps", [])[:5])
        out.append(f"  {key:<28}{k['count']:>7}{ticks:>14}{k.get('missing', '-'):>9}  {gaps}")
    return "\n".join(out)


def main(args) -> int:
    result = _clean(analyse(args.file))
    print(json.dumps(result, indent=2, allow_nan=False) if args.json else render(result))
    return 0
