"""`python -m tools.s_integrity FILE.mcap [--json]`: whose S governed a recorded run.

The supervisor names its epoch in each `formation` event; every other S on the formation key
is foreign. For each foreign S: how long until the supervisor's next S (the override, in ms
and in world ticks), and whether any robot's state named a leader other than the
supervisor's S gives it while the foreign one was out. Also: which valid S has the highest
version at the end, the formation error of the last 10 s against the supervisor's S (on the
world's own truth: a run that was fuzzed holds junk truth samples too), and what the world
says it dropped.
"""

from __future__ import annotations

import argparse
import bisect
import json
import math
import sys

from swarm import formation as fm
from swarm import messages as m
from swarm.recording import samples

AHEAD = 1000  # ticks: a truth or state further ahead of the last truth is junk
GRACE_S = 0.2  # a state sent before an own S reached its robot may still name the old leader


def world_truth(path, raw: bool = False) -> list[tuple]:
    """(log time, truth) of the world's ticks, with `raw` also the payload: decodable, and
    each a little after the last (junk on the truth key, decodable or not, is left out)."""
    out: list[tuple] = []
    for s in samples(path, ["swarm/world/truth"]):
        try:
            tr = m.Truth.from_wire(s.data)
        except m.DecodeError:
            continue
        last = out[-1][1].tick if out else -1
        if last < tr.tick <= last + AHEAD:  # realtime may drop one under congestion
            out.append((s.log_time, tr, s.data) if raw else (s.log_time, tr))
    return out


def analyse(path, last_s: float = 10.0) -> dict:
    own_epochs: set[int] = set()
    events: list[tuple[int, m.Event]] = []
    forms: list[tuple[int, m.FormationMsg]] = []
    states: list[tuple[int, int, m.State]] = []
    for s in samples(path, ["swarm/event", "swarm/formation", "swarm/robot/*/state"]):
        try:
            if s.key.endswith("/event"):
                e = m.Event.from_wire(s.data)
                events.append((s.log_time, e))
                if e.kind == "formation" and isinstance(e.info.get("epoch"), int):
                    own_epochs.add(e.info["epoch"])
            elif s.key.endswith("/formation"):
                forms.append((s.log_time, m.FormationMsg.from_wire(s.data)))
            else:
                states.append((s.log_time, int(s.key.split("/")[-2]), m.State.from_wire(s.data)))
        except (m.DecodeError, ValueError):
            continue
    # the supervisor's own S: each the last S recorded before its `formation` event with
    # that epoch and version (a foreign S may copy both)
    mine: set[int] = set()
    for te, e in events:
        if e.kind != "formation":
            continue
        k = next((k for k in range(len(forms) - 1, -1, -1)
                  if forms[k][0] <= te and k not in mine
                  and (forms[k][1].epoch, forms[k][1].version)
                  == (e.info.get("epoch"), e.info.get("version"))), None)
        if k is not None:
            mine.add(k)
    own = [x for k, x in enumerate(forms) if k in mine]
    foreign = [x for k, x in enumerate(forms) if k not in mine]
    robots = {i for _, f in own for t in f.teams for i in t["rows"]}  # the swarm's, as S says

    def valid(f):
        try:
            fm.check_msg(f, robots)
            return True
        except fm.FormationError:
            return False

    # a valid foreign S is overridden by the supervisor's next S (an invalid one no process
    # takes, and none is due): how long until it came
    valid_foreign = [(t, f) for t, f in foreign if valid(f)]
    held, nexts = [], []
    for t, _f in valid_foreign:
        nxt = next((t2 for t2, _ in own if t2 >= t), None)
        held.append(None if nxt is None else (nxt - t) / 1e6)
        nexts.append(nxt)

    def leaders_at(t: int) -> dict[int, int] | None:
        cur = None
        for t2, f2 in own:
            if t2 > t:
                break
            cur = f2
        return None if cur is None else {i: r[0] for tm in cur.teams for i, r in tm["rows"].items()}

    # states that name a leader the supervisor's S in force does not (after the grace time)
    off = []
    own_times = [t for t, _ in own]
    truth = world_truth(path)
    # the same in world ticks: truth samples recorded from the foreign S to the override (the
    # ticks at which a robot that took it could have acted on it)
    truth_times = [lt for lt, _ in truth]
    held_ticks = [None if nxt is None else bisect.bisect_left(truth_times, nxt)
                  - bisect.bisect_left(truth_times, t)
                  for (t, _f), nxt in zip(valid_foreign, nexts, strict=True)]
    top_tick = truth[-1][1].tick if truth else 0
    for t, rid, st in states:
        if not 0 <= st.tick <= top_tick + AHEAD:
            continue  # junk on a state key
        if any(0 <= t - t2 < GRACE_S * 1e9 for t2 in own_times):
            continue
        want = leaders_at(t)
        if want is not None and rid in want and st.leader != want[rid]:
            off.append({"robot": rid, "leader": st.leader, "want": want[rid], "t": st.t})
    err = math.nan
    if truth and own:
        t_end = truth[-1][1].t
        es = []
        for lt, tr in truth:
            if tr.t < t_end - last_s:
                continue
            f = leaders_at(lt) and [x for x in own if x[0] <= lt][-1][1]
            for team in fm.check_msg(f):
                e = fm.formation_error(team, tr.robots)
                if not math.isnan(e):
                    es.append(e)
        err = sum(es) / len(es) if es else math.nan
    # among the S a process could take (an invalid one, such as junk at version 2^64-1, no
    # process holds, so it outranks nothing)
    takeable = [k for k in range(len(forms)) if k in mine or valid(forms[k][1])]
    top_k = max(takeable, key=lambda k: forms[k][1].version) if takeable else None
    stats = next((e.info for _, e in events if e.ends_run()), {})
    ff = [e for _, e in events if e.kind == "foreign_formation"]
    known = [h for h in held if h is not None]
    return {
        "supervisor_epochs": sorted(own_epochs),
        "own_s": len(own), "foreign_s": len(foreign), "foreign_valid": len(valid_foreign),
        "foreign_formation_events": len(ff),
        "override_ms": {"max": max(known) if known else None,
                        "median": sorted(known)[len(known) // 2] if known else None,
                        "not_overridden": sum(h is None for h in held)},
        "override_ticks_max": max((h for h in held_ticks if h is not None), default=None),
        "states_off_supervisor_s": len(off), "off_examples": off[:5],
        "highest_version": None if top_k is None else forms[top_k][1].version,
        "highest_is_supervisors": top_k in mine,
        "truth_ticks": len(truth),
        "error_last_s": err,
        "world_bad_samples": stats.get("bad_samples"),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.s_integrity", description=__doc__)
    ap.add_argument("file")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    r = analyse(a.file)
    if a.json:
        print(json.dumps(r, indent=2))
    else:
        for k, v in r.items():
            print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
