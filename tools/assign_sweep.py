"""Random starts over many seeds in one process (swarm/engine/inproc.py), with the
supervisor's slot assignment: at the start, and the stall check at the ticks the lockstep
world asks for it, on the truth the supervisor then holds (the tick before). What it
computes is what a lockstep swarm computes; it is only much faster.

    python -m tools.assign_sweep scenarios/hexagon-random-ids.toml --seeds 20 [--assign fixed]
        [--no-stall] [--duration 60]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math

import numpy as np

from swarm import assign
from swarm import formation as fm
from swarm import messages as m
from swarm import scenario as sc
from swarm.engine.inproc import InProc

HOLD = 1.0  # s, as tools/report.py


class AssignedLoop(InProc):
    """The one-process run (swarm/engine/inproc.py: the supervisor's own start assignment
    and stall checks), with what this sweep reads of it; `stall=False` asks no stall check."""

    def __init__(self, scenario: sc.Scenario, stall: bool = True):
        super().__init__(scenario)
        if not stall:
            self.every = 0

    @property
    def teams(self) -> list[fm.Formation]:
        return self.sup.authority.teams

    @property
    def last(self) -> m.Truth | None:
        return self.truth

    @property
    def swaps(self) -> list[tuple[float, int, str]]:
        return [(e.t, e.info["team"], e.info["mapping"]) for e in self.events
                if e.kind == "assignment" and e.info.get("why") == "stalled"]

    @property
    def contacts(self) -> dict[tuple, float]:
        """Robots in contact in one step (the world's collision events) -> first time."""
        by_t: dict[float, list[int]] = {}
        for e in self.events:
            if e.kind == "collision":
                by_t.setdefault(e.t, []).append(e.robot)
        out: dict[tuple, float] = {}
        for t, rids in by_t.items():
            out.setdefault(tuple(sorted(rids)), round(t, 2))
        return out


def run_one(scenario: sc.Scenario, stall: bool = True) -> dict:
    loop = AssignedLoop(scenario, stall)
    ticks = round((scenario.duration or 60.0) / scenario.dt)
    since, formed, worst_gap = None, None, math.inf
    d = loop.sim.body.diameter
    for _ in range(ticks):
        tr = m.Truth.from_wire(loop.tick())
        f = loop.teams[0]
        pts = np.array([p[:2] for p in tr.robots.values()])
        gaps = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(len(pts)) * 1e9 - d
        worst_gap = min(worst_gap, float(gaps.min()))
        if formed is None:
            if fm.team_good(f, tr.robots):
                since = tr.t if since is None else since
                if tr.t - since >= HOLD - 1e-9:
                    formed = since
            else:
                since = None
    tr = loop.last
    return {"seed": scenario.seed, "formed_at": formed, "swaps": loop.swaps,
            "contacts": [[list(k), t] for k, t in loop.contacts.items()],
            "final_error": fm.formation_error(loop.teams[0], tr.robots),
            "min_gap": worst_gap, "start": assign.mapping_text(
                (assign.start_formations(scenario)[0][1] or assign.Assignment(f, {}, 0, 0)).mapping)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first", type=int, default=1)
    ap.add_argument("--assign", choices=("auto", "fixed"))
    ap.add_argument("--no-stall", action="store_true")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    base = sc.load(a.scenario)
    base = dataclasses.replace(base, duration=a.duration, **({"assign": a.assign} if a.assign else {}))
    out = over_seeds(base, a.first, a.seeds, lambda s: run_one(s, not a.no_stall), a.json)
    t = sorted(r["formed_at"] for r in out if r["formed_at"] is not None)
    n40 = sum(1 for x in t if x <= 40.0)
    coll = sum(1 for r in out if r["contacts"])
    print(f"formed {len(t)}/{len(out)} (by 40 s: {n40}); p50 "
          f"{np.percentile(t, 50) if t else math.nan:.1f} s, p90 "
          f"{np.percentile(t, 90) if t else math.nan:.1f} s; runs with contact: {coll}")
    return 0


def over_seeds(base: sc.Scenario, first: int, count: int, run, json_path: str | None) -> list[dict]:
    """run(scenario) for seeds first..first+count-1, each result printed as a JSON line as it
    comes, and all of them written to json_path if given."""
    out = []
    for seed in range(first, first + count):
        r = run(dataclasses.replace(base, seed=seed))
        out.append(r)
        print(json.dumps(r), flush=True)
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(out, fh)
    return out


if __name__ == "__main__":
    raise SystemExit(main())
