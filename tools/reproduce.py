"""`swarm reproduce`: run every experiment of the paper's Sect. 5 in lockstep and write
DIR/REPORT.md: for each one the figures (`swarm plot`) and the measured metrics
(`swarm report`) beside the paper's claim, with a verdict for each acceptance criterion;
DIR/checks.md, the per-seed detail alone; and DIR/reproduce.json, what both are rendered
from (docs/reproduction.md's summary table is checked against it)."""

from __future__ import annotations

import functools
import json
import math
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from swarm import scenario as sc
from swarm.errors import InputError

SCENARIOS = sc.SHIPPED
SWITCH_WINDOW = 20.0  # s after a change of S in which "the error stays low through the switch"
REFORM_AFTER_OBSTACLES = 15.0  # s: deep chains re-form this soon after the last obstacle


@dataclass(frozen=True)
class Experiment:
    name: str  # scenario file stem
    figures: str  # the paper's figures
    claim: str  # what the paper shows
    seeds: tuple[int, ...] = (1,)
    checks: tuple[str, ...] = field(default=())  # names of checks in CHECKS


EXPERIMENTS = [
    Experiment("hex1-line", "Figs. 27-28", "S_hex1 from a line start: \"about 15 s to 20 s to "
               "establish a good formation\"", (1, 2, 3), ("formed_by_20", "no_collision")),
    Experiment("hexagon-random", "Figs. 12-15", "S_hexagon from random starts: the formation "
               "error falls to a small value", (1, 2, 3), ("formed", "no_collision")),
    Experiment("hex1-random", "Figs. 16, 18, 20", "S_hex1 from random starts: converges faster "
               "than S_hex2", (1, 2, 3), ("formed", "no_collision")),
    Experiment("hex2-random", "Figs. 17, 19", "S_hex2 (all follow the lead robot): the same "
               "hexagon, slower for the far robots", (1, 2, 3), ("formed", "no_collision")),
    Experiment("two-teams", "Figs. 21-23", "two teams of three on a collision course avoid each "
               "other and re-form", (1,), ("formed_end", "no_collision")),
    Experiment("cluttered", "Figs. 24-25", "six robots through four barriers: error spikes at "
               "each barrier, then recovers", (1,),
               ("spikes_at_barriers", "formed_end", "no_collision")),
    Experiment("moving-obstacle", "Sects. 1, 5.1.1", "a moving obstacle crosses the team, which "
               "avoids it and re-forms", (1,), ("formed_end", "no_collision")),
    Experiment("leader-failure-hex3", "Figs. 26-28", "lead robot fails at 40 s (its body taken "
               "out), S_hex3 (same shape, new lead): the error stays low through the switch",
               (1,), ("under_through_switch", "formed_end", "no_collision")),
    Experiment("leader-failure-reassign", "Figs. 26-28 (automatic)", "as above, S re-planned "
               "by the supervisor", (1,), ("under_through_switch", "formed_end", "no_collision")),
    Experiment("leader-failure-hex3-body", "Figs. 26-28 (body left)", "as leader-failure-hex3, "
               "but the failed robot's body stays where it stopped, an obstacle", (1,),
               ("formed_end", "no_collision")),
    Experiment("leader-failure-penta", "Figs. 29-31", "lead robot stops at 40 s, S_penta (new "
               "shape): a higher error at the switch, then re-formed", (1,),
               ("reformed_20", "no_collision")),
    Experiment("leader-failure-reshape", "Figs. 29-31 (automatic)", "as above, a regular "
               "pentagon planned by the supervisor", (1,), ("reformed_20", "no_collision")),
    Experiment("khepera-column-triangle", "Figs. 33-35", "three Kheperas switch from column to "
               "triangle; in formation at t = 19 s", (1,), ("formed_by_19", "no_collision")),
    Experiment("khepera-line-obstacle", "Figs. 36-38", "three Kheperas in line; R3 goes around "
               "a box and rejoins", (1,), ("formed_end", "no_collision")),
    Experiment("vision-column", "Figs. 41-43", "vision only, column at 1 m behind a wandering "
               "lead robot; error of tens of cm, spikes at the walls", (1,),
               ("vision_only", "vision_band", "no_collision")),
    Experiment("vision-oblique", "Figs. 44-46", "vision only, oblique at 45 deg and 1 m; error "
               "of tens of cm", (1,), ("vision_only", "vision_band", "no_collision")),
    # beyond the paper: starts whose ids are not sorted to their slots, which the paper's
    # random starts (and ours above) avoid; the supervisor matches robots to slots
    Experiment("hexagon-random-ids", "(beyond Figs. 12-15)", "S_hexagon from random starts, "
               "ids not sorted to their slots: formed within 40 s", (1, 2, 3),
               ("formed_by_40", "no_collision")),
    Experiment("hex1-random-ids", "(beyond Figs. 16-20)", "S_hex1 from random starts, ids not "
               "sorted to their slots: formed within 40 s", (1, 2, 3),
               ("formed_by_40", "no_collision")),
    Experiment("hex2-random-ids", "(beyond Figs. 17, 19)", "S_hex2 from random starts, ids not "
               "sorted to their slots: formed within 40 s", (1, 2, 3),
               ("formed_by_40", "no_collision")),
    Experiment("failure-near-goal", "(beyond Figs. 26-28)", "a mid-chain robot fails 3 s "
               "before the lead robot reaches its target: the survivors re-form there", (1,),
               ("formed_end", "no_collision")),
    # beyond the paper: a lead robot that stands still before its team has formed, chains four
    # deep, and a re-plan just before the goal (docs/tuning.md, docs/failures.md)
    Experiment("short-hop", "(beyond Sect. 5.1)", "S_hex1 from a line, target 8 m ahead: the "
               "lead robot arrives before its team has formed, which then forms round it", (1,),
               ("formed_end", "no_collision")),
    Experiment("forest-wedge9", "(beyond Sect. 5.1.3)", "wedge-9, chains four deep, through a "
               "sparse forest of posts: re-formed within 15 s of the last post, and at the "
               "target", (1,), ("reformed_15_after_obstacles", "formed_end", "no_collision")),
    Experiment("forest-polygon12", "(beyond Sect. 5.1.3)", "polygon-12, chains six deep, "
               "through the same forest: re-formed within 15 s of the last post, and at the "
               "target", (1,), ("reformed_15_after_obstacles", "formed_end", "no_collision")),
    Experiment("forest-column12", "(beyond Sect. 5.1.3)", "column-12, 16.5 m long, through the "
               "same forest: re-formed within 15 s of the last post, and at the target", (1,),
               ("reformed_15_after_obstacles", "formed_end", "no_collision")),
    Experiment("late-failure", "(beyond Sect. 5.1.4)", "S_hex1, a mid-chain robot fails 6 s "
               "before the lead robot stops: the re-planned team re-forms round it", (1,),
               ("formed_end", "no_collision")),
]
# claims that compare two experiments: (experiment, the other, what the paper says)
FASTER = {"hex1-random": ("hex2-random", "S_hex1 forms faster than S_hex2")}
VISION_BAND = (0.10, 1.0)  # m: "tens of centimetres", the mean error over the run's second half


def barrier_passes(rec: Path, threshold: float, behind: float = 4.5) -> dict:
    """The formation error as the team crosses each barrier (an x at which three or more
    obstacles stand): its worst in the 3 s before the lead robot comes within 1 m of it, its
    worst until the lead is `behind` m past it (the team is 3.6 m deep), and when, after the
    last barrier, it is back under `threshold` (10 % of the spacing) for good."""
    from collections import Counter

    import numpy as np

    from swarm.recording import error_series, load

    run = load(rec)
    t, err = map(np.array, error_series(run))
    xs = Counter(round(float(o["center"][0]), 3) for o in run.info.obstacles)
    lead = run.formations[0][1].teams[0]["lead"]
    tt = np.array([tr.t for tr in run.truth if lead in tr.robots])
    lx = np.array([tr.robots[lead][0] for tr in run.truth if lead in tr.robots])
    out, t_out = [], 0.0
    for xb in sorted(x for x, n in xs.items() if n >= 3):
        if not (lx >= xb - 1.0).any():
            break
        t_in = float(tt[np.argmax(lx >= xb - 1.0)])
        t_out = float(tt[np.argmax(lx >= xb + behind)]) if (lx >= xb + behind).any() else float(tt[-1])
        during, before = err[(t >= t_in) & (t <= t_out)], err[(t >= t_in - 3) & (t < t_in)]
        out.append({"x": xb, "t_in": t_in, "t_out": t_out,
                    "before": float(before.max()) if len(before) else None,
                    "peak": float(during.max()) if len(during) else None})
    above = np.flatnonzero((t > t_out) & (err >= threshold))
    back = float(t[above[-1] + 1]) if len(above) and above[-1] + 1 < len(t) else (
        None if len(above) else t_out)
    return {"passes": out, "threshold": threshold, "back_under_at": back}


def after_switch(rec: Path, seconds: float = SWITCH_WINDOW) -> dict:
    """The worst formation error in the `seconds` after the first change of S (the window
    in which the paper's Fig. 28 shows nothing of the switch), and over the rest of the run."""
    import numpy as np

    from swarm.recording import error_series, load

    run = load(rec)
    t, err = map(np.array, error_series(run))
    switch = next((ft for ft, f in run.formations if f.version > run.formations[0][1].version),
                  None)
    if switch is None:
        return {"t": None, "worst": None, "seconds": seconds}
    w = err[(t >= switch) & (t <= switch + seconds)]
    rest = np.flatnonzero(t >= switch)
    k = rest[np.argmax(err[rest])] if len(rest) else None
    return {"t": float(switch), "worst": float(w.max()) if len(w) else None, "seconds": seconds,
            "worst_after": None if k is None else float(err[k]),
            "worst_after_t": None if k is None else float(t[k])}


def _segments(rep: dict) -> list[dict]:
    return [s for t in rep["teams"] for s in t["segments"] if s.get("spacing")]


def _check(name: str, rep: dict) -> tuple[bool, str]:
    segs = _segments(rep)
    if name == "no_collision":
        c = rep["collisions"]
        n = len(c["events"]) + len(c["overlaps"])
        rr = (rep["clearance"].get("robot_robot") or {}).get("min")
        ro = (rep["clearance"].get("robot_obstacle") or {}).get("min")
        txt = f"{n} collisions; min clearance robot-robot {_m(rr)}, robot-obstacle {_m(ro)}"
        return n == 0, txt
    if name in ("formed_by_20", "formed_by_19", "formed_by_40", "formed"):
        limit = {"formed_by_20": 20.0, "formed_by_19": 19.0, "formed_by_40": 40.0,
                 "formed": None}[name]
        first = [s for s in segs if s["version"] == min(x["version"] for x in segs)] if segs else []
        if name == "formed_by_19":  # the Kheperas: the S switched to at the start
            first = [s for s in segs if s.get("time_to_formation") is not None]
        ok = bool(first) and all(s.get("time_to_formation") is not None and
                                 (limit is None or s["time_to_formation"] <= limit) for s in first)
        times = ", ".join(_s(s.get("time_to_formation")) for s in first)
        mean = ", ".join(_s(s.get("time_to_formation_mean_rule")) for s in first)
        return ok, (f"good formation after {times}" + (f" (paper: <= {limit:.0f} s)" if limit else "")
                    + f"; by the mean error (36) under 10 % of the median distance: {mean}")
    if name == "formed_end":  # every follower in place throughout the last 10 s (team_good)
        last = [s for s in segs if s["t_end"] >= rep["sim_s"] - 0.5]
        ok = bool(last) and all(s.get("good_last_10s") for s in last)
        return ok, "over the last 10 s " + ", ".join(
            f"{'good' if s.get('good_last_10s') else 'not good'} (error at the end "
            f"{_m(s.get('final_error'))})" for s in last)
    if name == "under_through_switch":  # never above 10 % in the window after the switch
        sw, lim = rep.get("switch") or {}, segs[0]["threshold"] if segs else math.nan
        ok = sw.get("worst") is not None and sw["worst"] < lim
        return ok, (f"worst error in the {sw.get('seconds', SWITCH_WINDOW):g} s after the switch "
                    f"{_m(sw.get('worst'))} (10 %: {_m(lim)}); to the end of the run "
                    f"{_m(sw.get('worst_after'))} at worst, at t = {_s(sw.get('worst_after_t'))}")
    if name == "spikes_at_barriers":  # up at each barrier, under 10 % for good after the last
        b = rep.get("barriers") or {}
        passes = b.get("passes", [])
        ok = bool(passes) and b.get("back_under_at") is not None and all(
            p["peak"] is not None and p["before"] is not None and p["peak"] > 2 * p["before"]
            and p["peak"] > b["threshold"] for p in passes)
        txt = "; ".join(f"x = {p['x']:g} m: {_m(p['before'])} before, peak {_m(p['peak'])}"
                        for p in passes)
        return ok, f"{txt}; under 10 % for good from {_s(b.get('back_under_at'))}"
    if name == "reformed_15_after_obstacles":  # tools/report.py, "re-formed after the obstacles"
        seg = next((s for s in segs if s.get("past_obstacles_at") is not None), None)
        tt = None if seg is None else seg.get("reformed_after_obstacles")
        if seg is None:
            return False, "the team was never past the last obstacle (or none lay ahead)"
        return tt is not None and tt <= REFORM_AFTER_OBSTACLES, (
            f"whole team past the last obstacle at {_s(seg['past_obstacles_at'])}; "
            f"re-formed {_s(tt)} after it (aim: {REFORM_AFTER_OBSTACLES:g} s)")
    if name == "reformed_20":
        last = max(segs, key=lambda s: s["version"])
        tt = last.get("time_to_formation")
        return tt is not None and tt <= 20.0, f"re-formed {_s(tt)} after the switch (paper: 20 s)"
    if name == "vision_only":  # how the run was made, not what it measured
        poses = sum(n for k, n in _counts(rep).items() if k.endswith("/pose"))
        return poses == 0, f"{poses} pose broadcasts (no radio)"
    if name == "vision_band":  # the error stays in tens of centimetres
        s = segs[-1] if segs else {}
        lo, hi = VISION_BAND
        mean = s.get("mean_error_late")
        ok = mean is not None and lo <= mean < hi
        return ok, (f"error over the second half: mean {_m(mean)}, max "
                    f"{_m(s.get('max_error_late'))} (tens of cm: a mean in {lo:g}-{hi:g} m)")
    raise KeyError(name)


def _counts(rep: dict) -> dict[str, int]:
    m = rep.get("messages", {})
    keys = m.get("keys", m) if isinstance(m, dict) else {}
    out = {}
    for k, v in keys.items():
        out[k] = v["count"] if isinstance(v, dict) else v
    return out


def _m(x) -> str:
    return "-" if x is None else f"{x:.3f} m"


def _s(x) -> str:
    return "never" if x is None else f"{x:.1f} s"


def _swarm(*args: str, timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "swarm.cli", *args], capture_output=True,
                          text=True, timeout=timeout)


def _finish(job, res: dict, rec: Path, firsts: frozenset = frozenset()) -> dict:
    """After one experiment's run (in the sweep's worker): the checks' own measures, its
    report as DIR/NAME-seedK.json and, for its first seed, its figures (`swarm plot`)."""
    e = next(x for x in EXPERIMENTS if x.name == job.name)
    out, rep = Path(job.out), res["report"]
    if "spikes_at_barriers" in e.checks:
        rep["barriers"] = barrier_passes(rec, _segments(rep)[0]["threshold"])
    if "under_through_switch" in e.checks:
        rep["switch"] = after_switch(rec)
    (out / f"{job.tag}.json").write_text(json.dumps(rep, indent=1))
    res["outputs"] = [f"{job.tag}.json"]  # what REPORT.md needs here, when run on a cluster
    if job.index in firsts:
        _swarm("plot", str(rec), "--out", str(out / "figures" / e.name), timeout=300)
        res["outputs"] += [str(p.relative_to(out)) for p in (out / "figures" / e.name).glob("*.png")]
    return res


def seeds_of(e: Experiment, s: sc.Scenario, k: int | None, quick: bool) -> tuple[int, ...]:
    """The seeds an experiment runs: with `--seeds K`, the scenario's seed and the K - 1 after
    it (the files say seed 1: seeds 1..K); else the experiment's own list."""
    if k is not None:
        return tuple(s.seed + i for i in range(k))[:1 if quick else k]
    return e.seeds[:1] if quick else e.seeds


def run(out: Path, only: list[str] | None = None, quick: bool = False, jobs: int = 2,
        seeds: int | None = None, cluster: str | None = None, fetch: bool = False) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    exps = [e for e in EXPERIMENTS if not only or e.name in only]
    if only and len(exps) != len(only):
        known = ", ".join(e.name for e in EXPERIMENTS)
        raise InputError(f"--only: unknown experiment (known: {known})")
    if jobs < 1:
        raise InputError(f"--jobs: expected at least 1, got {jobs}")
    if seeds is not None and seeds < 1:
        raise InputError(f"--seeds: expected at least 1, got {seeds}")
    todo = []
    for e in exps:
        s = sc.load(SCENARIOS / f"{e.name}.toml")
        dur = min(s.duration or 60.0, 3.0) if quick else (s.duration or 60.0)
        e_seeds = seeds_of(e, s, seeds, quick)
        for seed in e_seeds:
            todo.append((e, seed, dur, e_seeds[0]))
    # the sweep's machinery (tools/sweep.py): each run in one process (--engine inproc,
    # byte for byte a lockstep swarm's) where the experiment allows it, else a `swarm up`;
    # longest first, so that the last to finish is a short one
    from swarm.engine.inproc import unsupported
    from tools import sweep

    runs, firsts = [], set()
    for k, (e, seed, dur, first) in enumerate(todo):
        path = SCENARIOS / f"{e.name}.toml"
        engine = "inproc" if unsupported(sc.load(path)) is None else "distributed"
        runs.append(sweep.Job(k, seed, (), sc.load_data(path), e.name, dur, engine, str(out),
                              label=f"{e.name}-seed{seed}", folder=".", path=str(path)))
        if seed == first:
            firsts.add(k)
    t0 = time.monotonic()
    got, _ = sweep.run_all(runs, min(jobs, len(runs)), weight=lambda j: j.duration,
                           post=functools.partial(_finish, firsts=frozenset(firsts)),
                           interrupt=False, cluster=cluster, fetch=fetch)
    reports = {(todo[r["job"]][0].name, todo[r["job"]][1]): r["report"] for r in got}
    results = {e.name: [(seed, reports[(e.name, seed)]) for ee, seed, _, _ in todo if ee is e]
               for e in exps}
    doc = document(exps, results, time.monotonic() - t0, quick, seeds, out)
    (out / "reproduce.json").write_text(json.dumps(doc, indent=1) + "\n")
    path = out / "REPORT.md"
    path.write_text(render(doc))
    (out / "checks.md").write_text(checks_page(doc))
    return path


def document(exps, results, wall: float, quick: bool, seeds: int | None,
             out: Path) -> dict:
    """What REPORT.md, checks.md and the docs' summary table are rendered from, kept as
    reproduce.json so that a page quoting a figure can be checked against it."""
    command = "swarm reproduce" + ("" if seeds is None else f" --seeds {seeds}") + (
        " --quick" if quick else "")
    exp_docs = []
    for e in exps:
        runs = []
        for seed, rep in results.get(e.name, []):
            runs.append({
                "seed": seed,
                "checks": [[c, *_check(c, rep)] for c in e.checks],
                "formed": formed_times([(seed, rep)])[0],
                "segments": [{k: s.get(k) for k in ("version", "formation", "lead",
                                                     "time_to_formation", "mean_error",
                                                     "max_error", "final_error")}
                             for s in _segments(rep)]})
        pngs = sorted(p.stem for p in (out / "figures" / e.name).glob("*.png"))
        exp_docs.append({"name": e.name, "figures": e.figures, "claim": e.claim, "runs": runs,
                         "plots": pngs})
    return {"command": command, "quick": quick, "wall_s": round(wall, 1),
            "experiments": exp_docs}


def render(doc: dict) -> str:
    """REPORT.md: the summary, then every check of every seed (checks_page)."""
    lines = ["# Reproducing Monteiro & Bicho (2010), Sect. 5", "",
             f"`{doc['command']}`: every experiment in lockstep "
             f"({'quick: 3 s each' if doc['quick'] else 'full length'}), all in "
             f"{doc['wall_s']:.0f} s of wall time. " + RULE, "", *summary(doc), ""]
    return "\n".join(lines) + "\n" + checks_page(doc, heading=False)


RULE = ("Formed: every follower within 10 % of its own row's distance of its slot, placed by "
        "its leader's true pose, and the shape whole, for 1 s; time to formation p50 / p90 "
        "over all seeds, a seed that never formed counting as never.")


def checks_page(doc: dict, heading: bool = True) -> str:
    """Every check of every seed with what was measured, each experiment's S segments, and
    the figures of its first seed (figures/NAME/*.png beside the page)."""
    lines = ([f"# Every check of every seed (`{doc['command']}`)", "",
              "The per-seed detail behind the summary table of the reproduction page: each "
              "experiment's criteria with what was measured and the verdict, then each "
              "seed's formation segments and the first seed's figures. " + RULE, ""]
             if heading else [])
    lines += ["| experiment | paper | claim | criterion | seed | measured | verdict |",
              "|---|---|---|---|---|---|---|"]
    for e in doc["experiments"]:
        for run in e["runs"]:
            for c, ok, txt in run["checks"]:
                lines.append(f"| {e['name']} | {e['figures']} | {e['claim']} | {c} | "
                             f"{run['seed']} | {txt} | {'match' if ok else '**differs**'} |")
    for e in doc["experiments"]:
        lines += ["", f"## {e['name']} ({e['figures']})", "", e["claim"], ""]
        for run in e["runs"]:
            for s in run["segments"]:
                lines.append(f"- seed {run['seed']}, S v{s['version']} ({s['formation']}, lead "
                             f"{s['lead']}): formed after {_s(s['time_to_formation'])}, mean "
                             f"{_m(s['mean_error'])}, max {_m(s['max_error'])} once formed, "
                             f"final {_m(s['final_error'])}")
        lines += ["", *(f"![{k}](figures/{e['name']}/{k}.png)" for k in e["plots"])]
    return "\n".join(lines) + "\n"


def formed_times(runs: list[tuple[int, dict]]) -> list[float | None]:
    """Each seed's time to formation under its first S (None: never formed)."""
    out = []
    for _, rep in runs:
        segs = _segments(rep)
        first = [x for x in segs if x["version"] == min(y["version"] for y in segs)] if segs else []
        tt = [x.get("time_to_formation") for x in first]
        out.append(None if not tt or any(x is None for x in tt) else max(tt))
    return out


def summary(doc: dict) -> list[str]:
    """Per experiment over its seeds: runs passing every check, time to formation (p50, p90
    over all its runs, a run that never formed counting as never) and a verdict against the
    paper's claim, which also holds the claims that compare two experiments (FASTER)."""
    from tools import sweep

    lines = ["| experiment | claim | seeds | all checks pass | formed | time to formation "
             "p50 / p90 | verdict |", "|---|---|---|---|---|---|---|"]
    p50: dict[str, float | None] = {}
    rows = []
    for e in doc["experiments"]:
        runs = e["runs"]
        passed = sum(all(ok for _, ok, _ in r["checks"]) for r in runs)
        times = [r["formed"] for r in runs]
        all_t = sweep.times_to_formation([{"time_to_formation": t} for t in times])
        p50[e["name"]] = sweep._pct(all_t, 50)
        rows.append((e, runs, passed, times, all_t))
    for e, runs, passed, times, all_t in rows:
        verdict = ("match" if runs and passed == len(runs) else
                   f"**differs** ({len(runs) - passed} of {len(runs)} fail a check)")
        if e["name"] in FASTER and FASTER[e["name"]][0] in p50:
            other, what = FASTER[e["name"]]
            a, b = p50[e["name"]], p50[other]  # None: never
            if a is None or not a < (math.inf if b is None else b):
                verdict = (f"**differs**: {what} in the paper; here p50 {_s(a)} against "
                           f"{_s(b)} ({other})" + ("" if verdict == "match" else f"; {verdict}"))
        formed = sum(t is not None for t in times)
        lines.append(f"| {e['name']} | {e['claim']} | {len(runs)} | {passed} of {len(runs)} | "
                     f"{formed} of {len(times)} | {_s(sweep._pct(all_t, 50))} / "
                     f"{_s(sweep._pct(all_t, 90))} | {verdict} |")
    return lines


def main(args) -> int:
    path = run(Path(args.out), args.only, args.quick, args.jobs, getattr(args, "seeds", None),
               getattr(args, "cluster", None), getattr(args, "fetch_recordings", False))
    print(f"wrote {path}")
    return 0
