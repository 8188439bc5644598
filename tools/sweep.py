"""`swarm sweep`: a grid of runs, seeds times values of scenario fields, on every core.

    swarm sweep (--scenario FILE | --n N --formation F) [--duration S] --seeds A-B
                [--set KEY=V1,V2 ...] [--engine inproc|distributed] [--jobs J] --out DIR
                [--cluster ADDRESS|local:N [--fetch-recordings]]   (tools/cluster.py)

Each run is recorded (DIR/runs/*.mcap) and analysed by `swarm report`'s own code
(tools/report.py), so a sweep's numbers are the report's. DIR/runs.csv gets a row as each
run ends (a Ctrl-C keeps what finished), DIR/summary.json the rows and, for each swept value,
the success rate and the time to formation; DIR/*.png plots both against each swept field.

A run is "formed" when every team's last S is formed and holds to the end of the run by the
report's rule (tools/report.py: every follower within 10 % of its own row's distance of its
slot and the shape's error under 10 % of the median distance); its time to
formation is the slowest team's first forming of its first S, and its `held_from` the time
from which the last S held. Percentiles of the time to formation are over all runs, a run
that never formed counting as never. The errors are the formation error (36) of each team's
last S, averaged over the teams: at the last tick, and over the last 10 s.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarm import scenario as sc
from swarm.errors import InputError

COLUMNS = ("run", "seed", "formed", "time_to_formation", "held_from", "final_error", "error_last_10s",
           "closest_robot", "closest_obstacle", "collisions", "failures", "ticks", "wall_s",
           "recording")


@dataclass(frozen=True)
class Job:
    """One run of the grid: its scenario data (the --set values put in), seed, duration."""
    index: int
    seed: int
    values: tuple[tuple[str, Any], ...]
    data: dict
    name: str
    duration: float | None
    engine: str
    out: str  # the sweep's folder
    port: int = 0  # distributed: where its router listens
    label: str = ""  # its file names instead of the number, seed and values
    folder: str = "runs"  # of its recording, in `out`
    path: str = ""  # distributed: the scenario file, when no --set value changed it

    @property
    def tag(self) -> str:
        if self.label:
            return self.label
        vals = "".join(f"-{k.rsplit('.', 1)[-1]}{_short(v)}" for k, v in self.values)
        return f"{self.index:04d}-seed{self.seed}{vals}"

    def scenario(self) -> sc.Scenario:
        s = sc.from_dict(self.data, name=self.name)
        changes = {"seed": self.seed}
        if self.duration is not None:
            changes["duration"] = self.duration
        return sc.override(s, **changes)


def _short(v: Any) -> str:
    return "".join(c if c.isalnum() or c in "._" else "_" for c in str(v))[:24]


# --- the grid ---------------------------------------------------------------------------------

def parse_seeds(text: str) -> list[int]:
    """'1-4' -> [1, 2, 3, 4]; '7' -> [7]; '1,3,9' -> [1, 3, 9]."""
    out: list[int] = []
    try:
        for part in text.split(","):
            a, sep, b = part.strip().partition("-")
            lo, hi = int(a), int(b) if sep else int(a)
            if lo < 0 or hi < lo:
                raise ValueError
            out += range(lo, hi + 1)
    except ValueError:
        raise InputError(f"--seeds: expected A-B (0 <= A <= B), K or a list A,B,C; got "
                         f"{text!r}") from None
    return out


def _split_values(text: str) -> list[str]:
    """'1.5,4.0' -> ['1.5', '4.0']; commas inside brackets belong to the value ([1, 2])."""
    out, depth, cur = [], 0, ""
    for c in text:
        if c == "," and depth == 0:
            out.append(cur)
            cur = ""
            continue
        depth += c in "[{"
        depth -= c in "]}"
        cur += c
    return [*out, cur]


def parse_value(text: str) -> Any:
    """A value as TOML reads it (1.5, 3, true, [1, 2], "name"); a bare word is a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_sets(items: list[str]) -> list[tuple[str, list[Any]]]:
    out: list[tuple[str, list[Any]]] = []
    for item in items or []:
        key, eq, vals = item.partition("=")
        key = key.strip()
        if not eq or not key or not vals.strip():
            raise InputError(f"--set: expected KEY=V1,V2,... (like params.t_delta=1.5,4.0), "
                             f"got {item!r}")
        if any(k == key for k, _ in out):
            raise InputError(f"--set {key}: given twice")
        out.append((key, [parse_value(v.strip()) for v in _split_values(vals)]))
    return out


def base_data(args) -> tuple[dict, str]:
    """The scenario data the grid starts from, and its name."""
    if getattr(args, "scenario", None):
        if getattr(args, "n", None) or getattr(args, "formation", None):
            raise InputError("--scenario: give either a scenario file or --n/--formation")
        path = sc.locate(args.scenario)
        data = sc.load_data(path)
        sc.load(path)  # checked as it is, so an error names the file's own field
        return data, path.stem
    formation = args.formation or "hexagon"
    path = sc.formation_file(formation)
    n = 6 if args.n is None and path is None else args.n
    if n is not None and not 1 <= n <= 500:
        raise InputError(f"--n: between 1 and 500 robots, got {n}")
    data = sc.default_data(n, str(path.resolve()) if path else formation, args.duration)
    return data, f"{path.stem if path else formation}-{len(data['team'][0]['robots'])}"


def grid(args, out: Path) -> list[Job]:
    """Every run of the sweep, each checked as `swarm up` would check its scenario (a bad
    KEY or value: one line naming it, before any run starts)."""
    data, name = base_data(args)
    seeds = parse_seeds(args.seeds)
    sets = parse_sets(args.set)
    combos: list[tuple[tuple[str, Any], ...]] = [()]
    for key, values in sets:
        combos = [(*c, (key, v)) for c in combos for v in values]
    variants = []
    for combo in combos:
        d = data
        for key, v in combo:
            d = sc.with_field(d, key, v)
        label = " ".join(f"{k}={v}" for k, v in combo)
        try:
            s = sc.from_dict(d, name=name)
            if args.duration is not None:
                sc.override(s, duration=args.duration)
        except sc.ScenarioError as e:
            raise InputError(f"--set {label}: {e}" if combo else str(e)) from None
        if args.engine == "inproc":
            from swarm.engine.inproc import unsupported

            why = unsupported(s)
            if why:
                raise InputError(f"--set {label}: {why}" if combo else why)
        variants.append((combo, d))
    jobs, k = [], 0
    for combo, d in variants:
        for seed in seeds:
            try:
                Job(k, seed, combo, d, name, args.duration, args.engine, str(out)).scenario()
            except sc.ScenarioError as e:  # another seed draws another random start
                label = " ".join(f"{kk}={v}" for kk, v in combo)
                raise InputError(f"--seeds {seed}{' with ' + label if label else ''}: {e}") from None
            jobs.append(Job(k, seed, combo, d, name, args.duration, args.engine, str(out)))
            k += 1
    return jobs


# --- one run ------------------------------------------------------------------------------

def run_job(job: Job, post=None) -> dict:
    """Run one job, analyse its recording as `swarm report` does: its row (and report).
    `post(job, result, recording)`, in the worker, may add to the result."""
    out = Path(job.out)
    rec = out / job.folder / f"{job.tag}.mcap"
    t0 = time.monotonic()
    if job.engine == "inproc":
        record_inproc(job.scenario(), rec)
    else:
        path = Path(job.path) if job.path else out / "scenarios" / f"{job.tag}.toml"
        if not job.path:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(sc.to_toml({**job.data, "name": job.name}))
        run_distributed(path, job.seed, job.duration, rec, job.port)
    wall = time.monotonic() - t0
    from tools import report

    rep = report._clean(report.analyse(rec))
    res = {"job": job.index, "row": row_of(rep, job, wall, rec), "report": rep}
    return res if post is None else post(job, res, rec)


def record_inproc(s: sc.Scenario, rec: Path) -> dict:
    """`swarm up --engine inproc --record REC`, in this process."""
    from swarm.engine.inproc import InProc
    from swarm.supervisor.recorder import Recorder

    r = Recorder(rec, {"scenario": s.name, "seed": s.seed, "clock": s.clock,
                       "sensing": s.sensing, "robot": s.robot, "dt": s.dt, "engine": "inproc",
                       "pose_source": s.poses_from, "odometry_drift": list(s.drift)})
    try:
        return InProc(s, None, r).run()
    finally:
        r.close()


_children: set[subprocess.Popen] = set()  # distributed runs under way (stopped on Ctrl-C)


def run_distributed(path: Path, seed: int, duration: float | None, rec: Path, port: int,
                    extra: tuple[str, ...] = ()) -> None:
    """`swarm up` of a scenario file, recorded; RuntimeError naming it if it fails."""
    argv = [sys.executable, "-m", "swarm.cli", "up", "--scenario", str(path), "--seed",
            str(seed), "--record", str(rec), "--quiet", "--listen", f"tcp/127.0.0.1:{port}",
            *extra]
    if duration is not None:
        argv += ["--duration", str(duration)]
    p = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)  # stopped by us, not by the terminal's ^C
    _children.add(p)
    try:
        _, err = p.communicate(timeout=120 + 20 * (duration or 60.0))
    except subprocess.TimeoutExpired:
        p.kill()
        _, err = p.communicate()
    finally:
        _children.discard(p)
    if p.returncode != 0:
        raise RuntimeError(f"{path.stem} seed {seed}: swarm up exited {p.returncode}: "
                           f"{(err or '').strip()[-300:]}")


def row_of(rep: dict, job: Job, wall: float, rec: Path) -> dict:
    """A run's row from its report (tools/report.py: segments, clearance, collisions)."""
    from tools.report import first_and_last, verdict

    lasts = first_and_last(rep)[1]
    judged = verdict(rep)

    def mean(key):
        xs = [s.get(key) for s in lasts]
        return None if not xs or any(x is None for x in xs) else sum(xs) / len(xs)

    cl = rep["clearance"]
    row = {"run": job.index, "seed": job.seed, **{k: v for k, v in job.values},
           "formed": judged["formed"], "time_to_formation": judged["time_to_formation"],
           "held_from": judged["held_from"],
           "final_error": mean("final_error"), "error_last_10s": mean("mean_error_last_10s"),
           "closest_robot": (cl.get("robot_robot") or {}).get("min"),
           "closest_obstacle": (cl.get("robot_obstacle") or {}).get("min"),
           "collisions": len(rep["collisions"]["events"]) + len(rep["collisions"]["overlaps"]),
           "failures": len(rep["failures"]), "ticks": rep["ticks"], "wall_s": round(wall, 3),
           "recording": str(rec.relative_to(Path(job.out)))}
    return row


# --- the pool -------------------------------------------------------------------------------

def _quiet_worker() -> None:
    """A pool process: Ctrl-C is the parent's to handle; its SIGTERM (pool.terminate) also
    stops a `swarm up` this worker is running."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def stop(*_):
        for p in list(_children):
            p.send_signal(signal.SIGTERM)
        os._exit(1)

    signal.signal(signal.SIGTERM, stop)


def free_ports(n: int) -> list[int]:
    """n distinct free ports, all held open until chosen, so that no two runs share one."""
    socks = [socket.socket() for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def bar(done: float, total: float, label: str, t0: float) -> None:
    """A progress bar on stderr: redrawn on a terminal, a line per call in a log."""
    frac = min(1.0, done / total) if total else 1.0
    n = int(frac * 30)
    el = time.monotonic() - t0
    left = f"~{el / frac - el:4.0f} s left" if frac > 0 else "time left unknown"
    tty = sys.stderr.isatty()
    line = f"[{'#' * n}{'.' * (30 - n)}] {frac * 100:5.1f}%  {label:<34} {el:5.0f} s elapsed, "
    print(("\r" if tty else "") + line + f"{left:<17}", end="" if tty else "\n",
          file=sys.stderr, flush=True)


def run_all(jobs: list[Job], n_jobs: int, on_done=None, weight=None, post=None,
            interrupt: bool = True, cluster: str | None = None,
            fetch: bool = False) -> tuple[list[dict], bool]:
    """Every job on `n_jobs` workers (processes for inproc, threads around `swarm up` for
    distributed), or as tasks on the Dask `cluster` (tools/cluster.py; `fetch`: their
    recordings sent back), a progress bar on stderr; `on_done(result)` as each ends, `post`
    as in `run_job`. Ctrl-C stops the workers and the runs under way: (the results so far,
    False); with `interrupt=False` it is raised again once they are stopped."""
    import functools
    import multiprocessing as mp
    from multiprocessing.pool import ThreadPool

    weight = weight or (lambda j: j.duration or 60.0)
    if any(j.engine == "distributed" for j in jobs):
        ports = free_ports(len(jobs))
        jobs = [j if j.engine != "distributed" else _with_port(j, p)
                for j, p in zip(jobs, ports, strict=True)]
    total = sum(weight(j) for j in jobs)
    by_index = {j.index: j for j in jobs}
    threads = all(j.engine == "distributed" for j in jobs)
    if cluster:
        from tools.cluster import Pool

        pool = Pool(cluster, fetch)
    else:
        pool = (ThreadPool(n_jobs) if threads else
                mp.get_context("fork").Pool(n_jobs, initializer=_quiet_worker))
    results: list[dict] = []
    done, t0 = 0.0, time.monotonic()
    label = f"{len(jobs)} runs, " + (pool.where if cluster else f"{n_jobs} at a time")
    complete = False
    try:
        bar(0, total, label, t0)
        # longest first, so that the last to finish is a short one
        order = sorted(jobs, key=lambda j: -weight(j))
        for res in pool.imap_unordered(functools.partial(run_job, post=post), order):
            results.append(res)
            done += weight(by_index[res["job"]])
            if on_done is not None:
                on_done(res)
            bar(done, total, f"{by_index[res['job']].tag} done", t0)
        complete = True
    except KeyboardInterrupt:
        print(file=sys.stderr)
        print(f"stopped: {len(results)} of {len(jobs)} runs finished", file=sys.stderr)
        if not interrupt:
            raise
    finally:
        for p in list(_children):  # distributed runs under way: their launchers stop all
            p.send_signal(signal.SIGTERM)
        pool.terminate()
        pool.join()
    if complete:
        print(file=sys.stderr)
    return results, complete


def _with_port(j: Job, port: int) -> Job:
    import dataclasses

    return dataclasses.replace(j, port=port)


# --- the outputs ----------------------------------------------------------------------------

def _pct(xs: list[float], q: float) -> float | None:
    """The q-th percentile as one of the values (inverted CDF); None for none, or where it
    falls on a run that never formed (inf)."""
    import numpy as np

    if not xs:
        return None
    v = float(np.percentile(np.asarray(xs, float), q, method="inverted_cdf"))
    return v if math.isfinite(v) else None


def times_to_formation(rows: list[dict]) -> list[float]:
    """Every run's time to formation, a run that never formed its first S as never (inf):
    a percentile over these is one over all runs, not over the lucky ones."""
    return sorted(math.inf if r["time_to_formation"] is None else r["time_to_formation"]
                  for r in rows)


def aggregate(rows: list[dict], sets: list[tuple[str, list[Any]]]) -> dict:
    """For each swept field and value (or all runs, with none swept): runs, formed (formed
    and held to the end), success rate, time to formation p50 / p90 over all runs (None where
    it falls on a run that never formed), mean error over the last 10 s."""
    groups = {k: [(v, [r for r in rows if r.get(k) == v]) for v in vals] for k, vals in sets}
    if not sets:
        groups = {"all": [("all", rows)]}
    out = {}
    for key, items in groups.items():
        out[key] = []
        for v, rs in items:
            ttf = times_to_formation(rs)
            formed = sum(1 for r in rs if r["formed"])
            errs = [r["error_last_10s"] for r in rs if r["error_last_10s"] is not None]
            out[key].append({"value": v, "runs": len(rs), "formed": formed,
                             "success_rate": formed / len(rs) if rs else None,
                             "time_to_formation_p50": _pct(ttf, 50),
                             "time_to_formation_p90": _pct(ttf, 90),
                             "error_last_10s_mean": sum(errs) / len(errs) if errs else None,
                             "collisions": sum(r["collisions"] for r in rs)})
    return out


def figures(rows: list[dict], sets: list[tuple[str, list[Any]]], out: Path) -> list[Path]:
    """Per swept field: the success rate, and the time to formation of each run that formed
    (a dot per run, the median a bar), against its values."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for key, values in (sets or [("all", ["all"])]):
        labels = [str(v) for v in values]
        pick = (lambda v, r, key=key: r.get(key) == v) if sets else (lambda v, r: True)
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
        formed = [sum(r["formed"] for r in rows if pick(v, r)) for v in values]
        runs = [sum(1 for r in rows if pick(v, r)) for v in values]
        rate = [f / max(1, n) for f, n in zip(formed, runs, strict=True)]
        a1.bar(labels, rate, color="tab:blue")
        for x, (f, n) in enumerate(zip(formed, runs, strict=True)):
            a1.text(x, min(rate[x], 0.93) + 0.02, f"{f}/{n}", ha="center")
        a1.set_ylim(0, 1.05)
        a1.set_ylabel("formed (share of runs)")
        a1.set_xlabel(key)
        a1.set_title("success rate")
        for x, v in enumerate(values):
            ttf = [r["time_to_formation"] for r in rows
                   if pick(v, r) and r["time_to_formation"] is not None]
            a2.scatter([x] * len(ttf), ttf, color="tab:orange", alpha=0.7, zorder=2)
            if ttf:
                med = _pct(ttf, 50)
                a2.plot([x - 0.3, x + 0.3], [med, med], color="black", zorder=3)
        if not any(formed):
            a2.text(0.5, 0.5, "no run formed", ha="center", transform=a2.transAxes)
        a2.set_xticks(range(len(values)), labels)
        a2.set_xlim(-0.6, len(values) - 0.4)
        a2.set_xlabel(key)
        a2.set_ylabel("time to formation (s)")
        a2.set_title("time to formation (runs that formed; bar: median)")
        fig.suptitle(f"{len(rows)} runs")
        fig.tight_layout()
        path = out / f"{_short(key)}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths


def _csv_value(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)  # every digit: a row's errors compare exactly with another run's
    return v


def sweep(args) -> int:
    if args.jobs is not None and args.jobs < 1:
        raise InputError(f"--jobs: expected at least 1, got {args.jobs}")
    if args.duration is not None and not args.duration > 0:
        raise InputError(f"--duration: must be > 0, got {args.duration:g}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {out} is not a folder")
    jobs = grid(args, out)
    sets = parse_sets(args.set)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    n_jobs = min(args.jobs or os.cpu_count() or 1, len(jobs))
    cols = ["run", "seed", *(k for k, _ in sets), *COLUMNS[2:]]
    t0 = time.monotonic()
    with open(out / "runs.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, cols)
        w.writeheader()

        def on_done(res):
            w.writerow({k: _csv_value(v) for k, v in res["row"].items()})
            fh.flush()

        results, complete = run_all(jobs, n_jobs, on_done, cluster=args.cluster,
                                    fetch=args.fetch_recordings)
    rows = sorted((r["row"] for r in results), key=lambda r: r["run"])
    summary = {"engine": args.engine, "jobs": n_jobs, "scenario": jobs[0].name if jobs else None,
               "duration": args.duration, "seeds": parse_seeds(args.seeds),
               "set": {k: v for k, v in sets}, "complete": complete, "runs_planned": len(jobs),
               "wall_s": round(time.monotonic() - t0, 3), "by_value": aggregate(rows, sets),
               "runs": rows}
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    paths = figures(rows, sets, out) if rows else []
    for key, items in summary["by_value"].items():
        for g in items:
            p50 = g["time_to_formation_p50"]
            print(f"{key} = {g['value']}: formed {g['formed']}/{g['runs']}, time to formation "
                  f"p50 {'-' if p50 is None else f'{p50:.1f} s'}, collisions {g['collisions']}")
    print(f"wrote {out / 'runs.csv'}, {out / 'summary.json'}"
          + "".join(f", {p}" for p in paths))
    return 0 if complete else 130


def main(args) -> int:
    return sweep(args)
