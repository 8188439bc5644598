"""`swarm gauntlet`: many generated scenarios, one set of defaults, a verdict that holds.

    swarm gauntlet --seeds A-B [--families F ...] [--jobs J] [--keep-recordings] --out DIR

Draws one scenario per seed and family (tools/gauntlet_draws.py), writes it as a scenario
file (DIR/scenarios/FAMILY-SEED.toml, runnable as it is with `swarm up --scenario`), runs it
in one process (`--engine inproc`, byte for byte a lockstep swarm) through `swarm sweep`'s
machinery and judges it by `swarm report`'s rule (tools/report.py verdict): a run passes
when every team's last S is formed and holds to the end of the run, with no collision.

Writes DIR/runs.csv (a row per run as it ends), DIR/gauntlet.json (the rows and, per family
and overall, the pass rate with its 95 % Wilson interval, time to formation p50/p90 over all
runs, a run that never formed counting as never, and collisions) and DIR/REPORT.md (the
table and every failure with its command). Recordings of failed runs are kept in DIR/runs/;
those of passed runs only with --keep-recordings.
"""

from __future__ import annotations

import csv
import functools
import json
import math
import os
import time
from pathlib import Path

from swarm import scenario as sc
from swarm.errors import InputError
from tools import sweep
from tools.gauntlet_draws import FAMILIES, draw

COLUMNS = ("family", "seed", "passed", "formed", "collisions", "time_to_formation", "held_from",
           "robots", "formation", "closest_robot", "error_last_10s", "failures", "wall_s",
           "scenario", "recording")
Z95 = 1.959964


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float] | None:
    """The 95 % Wilson score interval of k successes in n (sound near 0 and 1, where the
    normal approximation is not)."""
    if n == 0:
        return None
    p = k / n
    d = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / d
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, mid - half), min(1.0, mid + half)


def plan(seeds: list[int], families: list[str], out: Path,
         sets: list[tuple[str, object]] = ()) -> list[sweep.Job]:
    """Every (family, seed) as a sweep job, its scenario file written; `sets`, fields put
    into every draw (trying other defaults: the report says so)."""
    (out / "scenarios").mkdir(parents=True, exist_ok=True)
    jobs = []
    for family in families:
        for seed in seeds:
            data = draw(family, seed)
            data["seed"] = seed
            for key, value in sets:
                data = sc.with_field(data, key, value)
            label = f"{family}-{seed}"
            sc.from_dict(data, name=data["name"])  # a bad draw or --set: before any run
            path = out / "scenarios" / f"{label}.toml"
            path.write_text(sc.to_toml(data))
            jobs.append(sweep.Job(len(jobs), seed, (("family", family),), data, data["name"],
                                  None, "inproc", str(out), label=label, path=str(path)))
    return jobs


def judged(job: sweep.Job, res: dict, rec: Path, keep: bool = False) -> dict:
    """The worker's post-run step: the gauntlet's row; a passed run's recording removed
    unless kept (a thousand recordings are gigabytes, and a pass reruns from its file)."""
    row, rep = res["row"], res["report"]
    family = dict(job.values)["family"]
    passed = bool(row["formed"]) and row["collisions"] == 0 and rep["complete"]
    if passed and not keep:
        rec.unlink(missing_ok=True)
    teams = job.data["team"]
    res["gauntlet"] = {
        "family": family, "seed": job.seed, "passed": passed, "formed": row["formed"],
        "collisions": row["collisions"], "time_to_formation": row["time_to_formation"],
        "held_from": row["held_from"], "robots": sum(len(t["robots"]) for t in teams),
        "formation": job.name.partition(": ")[2],
        "closest_robot": row["closest_robot"], "error_last_10s": row["error_last_10s"],
        "failures": row["failures"], "wall_s": row["wall_s"],
        "scenario": os.path.relpath(job.path, job.out),
        "recording": "" if passed and not keep else row["recording"]}
    return res


def summarise(rows: list[dict]) -> dict:
    """Pass rate (95 % interval), time to formation p50/p90 over all runs, collisions."""
    ttf = sweep.times_to_formation(rows)
    k = sum(r["passed"] for r in rows)
    ci = wilson(k, len(rows))
    return {"runs": len(rows), "passed": k, "pass_rate": k / len(rows) if rows else None,
            "pass_rate_95": list(ci) if ci else None,
            "formed": sum(r["formed"] for r in rows),
            "time_to_formation_p50": sweep._pct(ttf, 50),
            "time_to_formation_p90": sweep._pct(ttf, 90),
            "never_formed": sum(1 for t in ttf if not math.isfinite(t)),
            "collisions": sum(r["collisions"] for r in rows),
            "runs_with_collisions": sum(1 for r in rows if r["collisions"])}


def _pc(x) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def _s(x) -> str:
    return "never" if x is None else f"{x:.1f} s"


def table(result: dict) -> list[str]:
    """The summary table's lines (REPORT.md's, and the one docs/reproduction.md quotes)."""
    out = ["| family | runs | passed | 95 % interval | formed at the end | time to formation "
           "p50 / p90 | runs with a collision |", "|---|---|---|---|---|---|---|"]
    for name, g in [*result["families"].items(), ("all", result["overall"])]:
        ci = g["pass_rate_95"]
        out.append(f"| {name} | {g['runs']} | {g['passed']} ({_pc(g['pass_rate'])}) | "
                   f"{_pc(ci[0]) if ci else '-'} - {_pc(ci[1]) if ci else '-'} | {g['formed']} | "
                   f"{_s(g['time_to_formation_p50'])} / {_s(g['time_to_formation_p90'])} | "
                   f"{g['runs_with_collisions']} |")
    return out


SIZES = ((3, 5), (6, 8), (9, 12))  # team sizes: where a family's failures lie


def sizes_table(result: dict) -> list[str]:
    """Passed of run per family and size of the run (its robots, every team)."""
    head = " | ".join(f"{a}-{b} robots" for a, b in SIZES)
    out = [f"| family | {head} |", "|---|" + "---|" * len(SIZES)]
    fams = [*result["families"], "all"]
    for name in fams:
        rows = [r for r in result["runs"] if name == "all" or r["family"] == name]
        cells = []
        for a, b in SIZES:
            got = [r for r in rows if a <= r["robots"] <= b]
            cells.append(f"{sum(r['passed'] for r in got)} of {len(got)}" if got else "-")
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return out


def render(result: dict) -> str:
    out = [f"# Gauntlet: seeds {result['seeds']}", "",
           f"`{result['command']}`", ""]
    if result["set"]:
        out += ["Not the defaults: every draw with " + ", ".join(
            f"`{k} = {v}`" for k, v in result["set"].items()), ""]
    out += [
           "A run passes when every team's last S is formed and holds to the end of the run "
           "(every follower within 10 % of its row's distance of its slot, and the shape's "
           "error, its slots placed through the chain from the lead and turned to fit, under "
           "10 % of the median distance; a break is 1 s or more out of formation), with no "
           "collision. Time to formation: the first forming of the first S, over all runs (a "
           "run that never formed it counts as never; in `switch` and `failure` the first S "
           "often ends before it forms).", "",
           *table(result), "", "Passed by team size:", "", *sizes_table(result)]
    failed = [r for r in result["runs"] if not r["passed"]]
    out += ["", f"## Failed runs ({len(failed)})", ""]
    if failed:
        out += ["| run | robots | formation | why | rerun |", "|---|---|---|---|---|"]
    for r in failed:
        why = ("collision" if r["collisions"] else
               "formed, not held at the end" if r["time_to_formation"] is not None else
               "never formed")
        out.append(f"| {r['family']}-{r['seed']} | {r['robots']} | {r['formation']} | {why} | "
                   f"`swarm up --engine inproc --scenario {r['scenario']} --record "
                   f"{r['family']}-{r['seed']}.mcap` |")
    return "\n".join(out) + "\n"


def _weight(job: sweep.Job) -> float:
    """A run's share of the work, for the progress bar: robot-seconds."""
    return job.data.get("duration", 60.0) * sum(len(t["robots"]) for t in job.data["team"])


def gauntlet(args) -> int:
    seeds = sweep.parse_seeds(args.seeds)
    families = list(dict.fromkeys(args.families or FAMILIES))
    unknown = [f for f in families if f not in FAMILIES]
    if unknown:
        raise InputError(f"--families: unknown family {unknown[0]!r} (known: {', '.join(FAMILIES)})")
    if args.jobs is not None and args.jobs < 1:
        raise InputError(f"--jobs: expected at least 1, got {args.jobs}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {out} is not a folder")
    sets = []
    for key, values in sweep.parse_sets(args.set):
        if len(values) != 1:
            raise InputError(f"--set {key}: one value (the gauntlet is no grid; run it once "
                             f"per value), got {len(values)}")
        sets.append((key, values[0]))
    jobs = plan(seeds, families, out, sets)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    n_jobs = min(args.jobs or os.cpu_count() or 1, len(jobs))
    t0 = time.monotonic()
    with open(out / "runs.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, COLUMNS)
        w.writeheader()

        def on_done(res):
            w.writerow({k: sweep._csv_value(v) for k, v in res["gauntlet"].items()})
            fh.flush()

        post = functools.partial(judged, keep=args.keep_recordings)
        results, complete = sweep.run_all(jobs, n_jobs, on_done, post=post, weight=_weight,
                                          cluster=args.cluster, fetch=args.fetch_recordings)
    rows = sorted((r["gauntlet"] for r in results),
                  key=lambda r: (families.index(r["family"]), r["seed"]))
    result = {"command": "swarm gauntlet --seeds " + args.seeds
              + (f" --families {' '.join(families)}" if args.families else "")
              + "".join(f" --set {k}={v}" for k, v in sets),
              "set": dict(sets),
              "seeds": args.seeds, "families_run": families, "complete": complete,
              "runs_planned": len(jobs), "jobs": n_jobs, "wall_s": round(time.monotonic() - t0, 1),
              "overall": summarise(rows),
              "families": {f: summarise([r for r in rows if r["family"] == f]) for f in families},
              "runs": rows}
    (out / "gauntlet.json").write_text(json.dumps(result, indent=1))
    (out / "REPORT.md").write_text(render(result))
    for name, g in [*result["families"].items(), ("all", result["overall"])]:
        ci = g["pass_rate_95"]
        print(f"{name:<13} passed {g['passed']:>4}/{g['runs']:<4} {_pc(g['pass_rate']):>8} "
              f"(95 % {_pc(ci[0]) if ci else '-'}-{_pc(ci[1]) if ci else '-'}), time to formation "
              f"p50 {_s(g['time_to_formation_p50'])}, p90 {_s(g['time_to_formation_p90'])}, "
              f"runs with a collision {g['runs_with_collisions']}")
    print(f"wrote {out / 'REPORT.md'}, {out / 'gauntlet.json'}, {out / 'runs.csv'}")
    return 0 if complete else 130


def main(args) -> int:
    return gauntlet(args)
