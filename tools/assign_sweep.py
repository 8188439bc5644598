"""Random starts over many seeds in one process (tools.bench_floor.SingleProcess, radio mode,
no events), with the supervisor's slot assignment: at the start, and the stall check at the
ticks the lockstep world asks for it, on the truth the supervisor then holds (the tick before).
What it computes is what a lockstep swarm computes; it is only much faster.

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
from tools.bench_floor import SingleProcess

HOLD = 1.0  # s, as tools/report.py


class AssignedLoop(SingleProcess):
    def __init__(self, scenario: sc.Scenario, stall: bool = True):
        super().__init__(scenario)
        self.teams = [fm.Formation({i: fm.Row(*r) for i, r in t["rows"].items()}, t["name"])
                      for t in self.form.teams]
        self.targets = [t.target for t in scenario.teams]
        self.watch = assign.StallWatch() if stall and scenario.assign == "auto" else None
        self.every = max(1, round(assign.STALL_EVERY / scenario.dt))
        self.last: m.Truth | None = None
        self.swaps: list[tuple[float, int, str]] = []
        self.contacts: dict[tuple, float] = {}  # robots in contact -> first time (the
        # world's collision events)
        step = self.sim.step

        def counted(speed, omega):
            hit = step(speed, omega)
            if hit:
                self.contacts.setdefault(tuple(sorted(hit)), round(self.sim.t, 2))
            return hit

        self.sim.step = counted

    def tick(self) -> bytes:
        k = self.sim.tick
        if self.watch is not None and k and k % self.every == 0 and self.last is not None:
            done = self.watch.check(self.last.t, self.teams, self.last.robots, self.targets)
            for team, a in done:
                self.teams[team] = a.formation
                self.swaps.append((self.last.t, team + 1, assign.mapping_text(a.mapping)))
            if done:
                teams = tuple({"lead": f.lead, "target": self.targets[j],
                               "rows": f.to_wire_rows(), "name": f.name}
                              for j, f in enumerate(self.teams))
                self.form = m.FormationMsg.from_wire(
                    m.FormationMsg(self.form.version + 1, teams).to_wire())
        truth = super().tick()
        self.last = m.Truth.from_wire(truth)
        return truth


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
    out = []
    for seed in range(a.first, a.first + a.seeds):
        r = run_one(dataclasses.replace(base, seed=seed), not a.no_stall)
        out.append(r)
        print(json.dumps(r), flush=True)
    t = sorted(r["formed_at"] for r in out if r["formed_at"] is not None)
    n40 = sum(1 for x in t if x <= 40.0)
    coll = sum(1 for r in out if r["contacts"])
    print(f"formed {len(t)}/{len(out)} (by 40 s: {n40}); p50 "
          f"{np.percentile(t, 50) if t else math.nan:.1f} s, p90 "
          f"{np.percentile(t, 90) if t else math.nan:.1f} s; runs with contact: {coll}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
