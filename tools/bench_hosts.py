"""`swarm bench --sections hosts`: robot hosts (`swarm up --robots-per-process K`) against one
process per robot, in realtime at 50 Hz: late ticks, latency, start-up to the first tick,
and the memory of a robot (PSS of a process, and per robot)."""

from __future__ import annotations

import sys

from tools.bench_targets import dig as _g
from tools.bench_targets import fmt as _f

HOSTS_N = [24, 48, 100]
QUICK_HOSTS_N = [24]
PER_PROCESS = 25  # robots a host: four hosts for 100 robots, two per core


def section(ns: list[int], k: int, args) -> dict:
    from tools.bench_swarm import run

    out: dict = {}
    for n in ns:
        for per in sorted({1, min(k, n)}):  # K = 1 (or N = 1) once, not twice
            print(f"  hosts N={n} K={per} ...", file=sys.stderr, flush=True)
            out.setdefault(str(n), {})[str(per)] = run(
                n, "realtime", args.window, warmup=args.warmup,
                startup_timeout=args.startup_timeout, record=False, per_process=per)
    return out


def per_robot_pss(r: dict) -> float | None:
    pss = _g(r, "processes", "robot", "pss_mb_mean")
    return None if pss is None else pss / max(1, r.get("per_process", 1))


def late_pct(r: dict) -> float | None:
    ticks, late = _g(r, "world", "ticks"), _g(r, "world", "late_ticks")
    return 100 * late / ticks if ticks and late is not None and not r.get("error") else None


def table_lines(res: dict) -> list[str]:
    out = ["", "hosts      N    K  start s  late %  lat p50 ms  lat p99 ms  processes  "
               "PSS MB a process  a robot  CPU ms/tick all"]
    for n, by_k in res.items():
        for k, r in by_k.items():
            w = r.get("world", {})
            out.append(
                f"        {n:>4} {k:>4} {_f(r.get('startup_s')):>8} {_f(late_pct(r), '{:.2f}'):>7} "
                f"{_f(w.get('latency_p50_ms'), '{:.2f}'):>11} "
                f"{_f(w.get('latency_p99_ms'), '{:.2f}'):>11} "
                f"{_f(_g(r, 'processes', 'robot', 'count'), '{}'):>10} "
                f"{_f(_g(r, 'processes', 'robot', 'pss_mb_mean')):>17} "
                f"{_f(per_robot_pss(r)):>8} "
                f"{_f(_g(r, 'processes', 'total', 'cpu_ms_per_tick'), '{:.2f}'):>16}"
                + (f"  ERROR {r['error']}" if r.get("error") else ""))
    return out
