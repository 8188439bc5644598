"""Deep chains through obstacles over many seeds, in one process.

The loop is tools.assign_sweep's, whose truth equals a lockstep swarm's. For each seed: when
the whole team is past the last obstacle and how long after that it is formed again
(tools/report.py, "Re-formed after the obstacles"), whether it ends formed (every follower
good over the last 10 s), the closest robot-robot and robot-obstacle surfaces, and the
world's contacts.

    python -m tools.chains_sweep scenarios/forest-wedge9.toml --seeds 10
        [--formation wedge-r2-9] [--param NAME=VALUE ...] [--stop-after S] [--json FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

from swarm import formation as fm
from swarm import messages as m
from swarm import scenario as sc
from tools import report
from tools.assign_sweep import AssignedLoop, over_seeds
from world import obstacles as obs

WITHIN = 15.0  # s: the aim, re-formed this soon after the last obstacle


def run_one(scenario: sc.Scenario, stop_after: float | None = None) -> dict:
    """One seed; with `stop_after`, the run ends that long after the team is past the last
    obstacle (and "ends formed" is not measured: None)."""
    loop = AssignedLoop(scenario)
    ticks = round(scenario.duration / scenario.dt)
    team = scenario.teams[0]
    ids = list(team.robots)
    radius = loop.sim.body.diameter / 2
    ts, good, pts = [], [], []
    rr, ro = math.inf, math.inf
    arrived, early = None, None
    start = loop.sim.truth_robots()[loop.teams[0].lead][:2]
    reach = report.obstacle_reach(loop.sim.obstacles, start, team.target)
    for _ in range(ticks):
        if early is not None and ts[-1] >= early + stop_after - 1e-9:
            break
        tr = m.Truth.from_wire(loop.tick())
        f = loop.teams[0]
        p = np.array([tr.robots[i][:2] for i in ids])
        ts.append(tr.t)
        good.append(fm.team_good(f, tr.robots))
        pts.append(p)
        rr = min(rr, float(obs.pairwise_clearance(p, radius).min()))
        segs, circs = obs.geometry(loop.sim.obstacles, tr.t)
        ro = min(ro, float(obs.disc_clearance(p, radius, segs, circs).min()))
        lead = tr.robots[f.lead]
        if arrived is None and math.hypot(lead[0] - team.target[0], lead[1] - team.target[1]) < 0.1:
            arrived = tr.t
        if stop_after is not None and early is None and reach is not None:
            early = report.passed_at(np.array(ts[-1:]), p[None], start, team.target, reach,
                                     radius)
    t, ok, pts = np.array(ts), np.array(good), np.array(pts)
    past = None if reach is None else report.passed_at(t, pts, start, team.target, reach, radius)
    t0 = None if past is None else report.formed_at(t, ok, past, math.inf)
    tail = t >= t[-1] - report.END_WINDOW - 1e-9
    return {"seed": scenario.seed, "formation": loop.teams[0].name, "past_at": past,
            "reformed_after": None if t0 is None else t0 - past,
            "formed_at": report.formed_at(t, ok, 0.0, math.inf), "lead_arrived_at": arrived,
            "ends_formed": None if early is not None else bool(ok[tail].all()), "min_robot_robot": rr,
            "min_robot_obstacle": ro, "swaps": len(loop.swaps),
            "contacts": [[list(k), v] for k, v in loop.contacts.items()]}


def summary(out: list[dict], stop_after: float | None = None) -> str:
    """One line: re-formed within WITHIN s, p50 and p90 of the time to re-form (a run that
    never re-forms counts as the longest; cut short by `stop_after`, as "> stop_after - 1 s",
    the last time a formation held 1 s could start), ends formed, closest surfaces,
    contacts."""
    n = len(out)
    times = [math.inf if r["reformed_after"] is None else r["reformed_after"] for r in out]
    p50, p90 = (np.percentile(times, q, method="higher") for q in (50, 90))
    ok = sum(1 for x in times if x <= WITHIN)
    ends = (None if any(r["ends_formed"] is None for r in out)
            else sum(r["ends_formed"] for r in out))
    never = "never" if stop_after is None else f"> {stop_after - report.HOLD:g} s"
    fmt = lambda x: never if not math.isfinite(x) else f"{x:.1f} s"  # noqa: E731
    return (f"re-formed within {WITHIN:g} s of the last obstacle {ok}/{n}; p50 {fmt(p50)}, "
            f"p90 {fmt(p90)}; ends formed "
            f"{'-' if ends is None else f'{ends}/{n}'}; "
            f"min robot-robot {min(r['min_robot_robot'] for r in out):.3f} m, robot-obstacle "
            f"{min(r['min_robot_obstacle'] for r in out):.3f} m; runs with contact "
            f"{sum(1 for r in out if r['contacts'])}")


def _param(text: str) -> tuple[str, float | str]:
    name, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"--param: expected NAME=VALUE, got {text!r}")
    try:
        return name, float(value)
    except ValueError:
        return name, value


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario")
    ap.add_argument("--seeds", type=int, default=10, help="how many seeds (default 10)")
    ap.add_argument("--first", type=int, default=1, help="the first seed (default 1)")
    ap.add_argument("--formation", help="another formation for team 1 (a name, e.g. wedge-r2-9)")
    ap.add_argument("--param", type=_param, action="append", default=[],
                    help="a behaviour parameter over the scenario's, NAME=VALUE")
    ap.add_argument("--stop-after", type=float, metavar="S",
                    help="end each run S s after the team is past the last obstacle")
    ap.add_argument("--json", help="write every run's figures to this file")
    a = ap.parse_args(argv)
    base = sc.load(a.scenario)
    if base.teams[0].target is None:
        ap.error(f"{a.scenario}: team 1 has no target, so no obstacle to be past")
    if a.formation:
        t = base.teams[0]
        t = dataclasses.replace(t, formation=fm.resolve(a.formation, list(t.robots)))
        base = dataclasses.replace(base, teams=(t, *base.teams[1:]))
    if a.param:
        base = dataclasses.replace(base, params={**base.params, **dict(a.param)})
    out = over_seeds(base, a.first, a.seeds, lambda s: run_one(s, a.stop_after), a.json)
    print(summary(out, a.stop_after))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
