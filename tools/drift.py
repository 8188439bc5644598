"""What the radio mode promises Kheperas whose odometry drifts, measured.

    python -m tools.drift --seeds A-B [--jobs J] --out DIR

Each seed's `khepera` draw of the gauntlet (tools/gauntlet_draws.py: Kheperas at their scale,
15 cm rows) runs twice in one process, exact and with the gauntlet's drift (KHEPERA_DRIFT:
1 % odometry scale error, 0.02 rad of heading per metre). In radio mode a follower places its
leader by two dead reckonings, the leader's (broadcast) and its own, so a drift in either
moves the slot it steers to. For each run: the gauntlet's verdict (formed and held to the
end, no collision), and the follower's error in placing its leader (its estimate of the
leader's distance and bearing, from its state, against the truth of the same tick, in % of
its row's distance) by how far the lead robot has travelled. DIR/drift.json holds every run
and the summary; DIR/DRIFT.md the tables (`table`, which docs/reproduction.md quotes).
"""

from __future__ import annotations

import argparse
import cmath
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from swarm import scenario as sc
from tools import gauntlet, sweep
from tools.gauntlet_draws import KHEPERA_DRIFT, draw

BIN = 0.5  # m of the lead robot's travel per column of the error table
BINS = 5  # 0-0.5 m ... 2.0-2.5 m
CASES = {"exact": [0.0, 0.0], "drift": KHEPERA_DRIFT}


def lead_travel(run) -> dict[int, float]:
    """tick -> metres the lead robot of team 1 has travelled by then (its true path)."""
    lead = run.formations[0][1].teams[0]["lead"]
    out, acc, prev = {}, 0.0, None
    for tr in run.truth:
        p = tr.robots.get(lead)
        if p is not None and prev is not None:
            acc += math.hypot(p[0] - prev[0], p[1] - prev[1])
        prev = p if p is not None else prev
        out[tr.tick] = acc
    return out


def placing_errors(run) -> list[tuple[float, float]]:
    """(lead travel, |estimated - true| leader position / row distance) for every state of
    every follower: both in the follower's own frame (its heading as it believes it); the
    leader is the one the state names, the row distance that of the S in force."""
    truth = {tr.tick: (tr.t, tr.robots) for tr in run.truth}
    travel = lead_travel(run)
    out = []
    for i, states in run.states.items():
        for s in states:
            t, poses = truth.get(s.tick, (None, None))
            if poses is None or s.leader == 0 or s.l is None or s.psi is None:
                continue
            f = run.formation_at(t)
            row = f.teams[0]["rows"].get(i) if f is not None else None
            j = s.leader
            if row is None or row[0] != j or i not in poses or j not in poses:
                continue
            (xi, yi, phi, _), (xj, yj) = poses[i], poses[j][:2]
            true = complex(xj - xi, yj - yi) * cmath.exp(-1j * phi)
            est = s.l * cmath.exp(1j * (s.psi - s.phi))
            out.append((travel[s.tick], abs(est - true) / row[2]))
    return out


def by_travel(errors: list[tuple[float, float]]) -> list[float | None]:
    """The median placing error (fraction of the row) in each BIN of lead travel."""
    d = np.array([e[0] for e in errors])
    e = np.array([e[1] for e in errors])
    out = []
    for k in range(BINS):
        m = (d >= k * BIN) & (d < (k + 1) * BIN)
        out.append(float(np.median(e[m])) if m.any() else None)
    return out


def measured(job: sweep.Job, res: dict, rec: Path) -> dict:
    """In the worker: the gauntlet's verdict and the placing errors of one run."""
    from swarm import recording

    res = gauntlet.judged(job, res, rec, keep=True)
    run = recording.load(rec)
    res["drift"] = {"case": dict(job.values)["case"], "seed": job.seed,
                    "passed": res["gauntlet"]["passed"], "formed": res["gauntlet"]["formed"],
                    "collisions": res["gauntlet"]["collisions"],
                    "formation": res["gauntlet"]["formation"],
                    "time_to_formation": res["gauntlet"]["time_to_formation"],
                    "lead_travel": round(max(lead_travel(run).values(), default=0.0), 3),
                    "error_by_travel": by_travel(placing_errors(run))}
    rec.unlink(missing_ok=True)
    return res


def plan(seeds: list[int], out: Path) -> list[sweep.Job]:
    (out / "scenarios").mkdir(parents=True, exist_ok=True)
    jobs = []
    for seed in seeds:
        for case, drift in CASES.items():
            data = {**draw("khepera", seed), "seed": seed, "odometry_drift": list(drift)}
            label = f"khepera-{seed}-{case}"
            path = out / "scenarios" / f"{label}.toml"
            path.write_text(sc.to_toml(data))
            values = (("family", "khepera"), ("case", case))
            jobs.append(sweep.Job(len(jobs), seed, values, data, data["name"], None, "inproc",
                                  str(out), label=label, path=str(path)))
    return jobs


def summary(runs: list[dict]) -> dict:
    out = {}
    for case in CASES:
        rs = [r for r in runs if r["case"] == case]
        cols = []
        for k in range(BINS):
            vals = [r["error_by_travel"][k] for r in rs if r["error_by_travel"][k] is not None]
            cols.append(float(np.median(vals)) if vals else None)
        out[case] = {"runs": len(rs), "passed": sum(r["passed"] for r in rs),
                     "formed_once": sum(r["time_to_formation"] is not None for r in rs),
                     "runs_with_collisions": sum(1 for r in rs if r["collisions"]),
                     "error_by_travel": cols}
    return out


def table(result: dict) -> list[str]:
    """The table's lines (DRIFT.md's, and the one docs/reproduction.md quotes)."""
    heads = " | ".join(f"{k * BIN:.1f}-{(k + 1) * BIN:.1f} m" for k in range(BINS))
    out = [f"| odometry | runs | formed and held | formed at some time | runs with a collision "
           f"| placing error (% of the row), lead travelled {heads} |",
           "|---|---|---|---|---|" + "---|" * BINS]
    for case, g in result["summary"].items():
        errs = " | ".join("-" if e is None else f"{100 * e:.1f}" for e in g["error_by_travel"])
        drift = CASES[case]
        name = "exact" if not any(drift) else f"drift {drift[0]:g}, {drift[1]:g} rad/m"
        out.append(f"| {name} | {g['runs']} | {g['passed']} | {g['formed_once']} | "
                   f"{g['runs_with_collisions']} | {errs} |")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.drift", description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", required=True, help="khepera draws of the gauntlet: A-B or A,B,...")
    ap.add_argument("--jobs", type=int, help="runs at a time (default: the cores)")
    ap.add_argument("--out", required=True, metavar="DIR")
    args = ap.parse_args(argv)
    seeds = sweep.parse_seeds(args.seeds)
    out = Path(args.out)
    jobs = plan(seeds, out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    n_jobs = min(args.jobs or os.cpu_count() or 1, len(jobs))
    results, complete = sweep.run_all(jobs, n_jobs, post=measured)
    runs = sorted((r["drift"] for r in results), key=lambda r: (r["seed"], r["case"]))
    result = {"command": f"python -m tools.drift --seeds {args.seeds}", "complete": complete,
              "drift": KHEPERA_DRIFT, "bin_m": BIN, "summary": summary(runs), "runs": runs}
    (out / "drift.json").write_text(json.dumps(result, indent=1))
    text = [f"# Kheperas with odometry drift: seeds {args.seeds}", "", f"`{result['command']}`",
            "", *table(result), ""]
    (out / "DRIFT.md").write_text("\n".join(text))
    print("\n".join(table(result)))
    print(f"wrote {out / 'drift.json'}, {out / 'DRIFT.md'}", file=sys.stderr)
    return 0 if complete else 130


if __name__ == "__main__":
    sys.exit(main())
