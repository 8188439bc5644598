"""The performance targets (of issues 7 and 16), checked against one `swarm bench` result:
what was measured for each and whether it is met. A summary for people, not a test: a target whose
section was not run reads "not measured"."""

from __future__ import annotations

# realtime: a run counts as held when under this share of its ticks is late ...
LATE_MAX = 0.01
# ... and the sensor -> command latency p99 is under this, ms
P99_MAX_MS = 10.0
# lockstep: "falls no faster than 1/N" allows this much below the smallest N's N x ticks/s
ONE_OVER_N_SLACK = 0.9


def dig(d, *path):
    """d[path[0]][path[1]]..., or None where a step is missing."""
    for k in path:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def fmt(x, form: str = "{:.1f}") -> str:
    """A figure for a table, "-" where it is missing."""
    return "-" if x is None else form.format(x)


def _rate(run: dict | None) -> float | None:
    if not isinstance(run, dict) or run.get("error"):
        return None
    return run.get("window_tick_rate") or dig(run, "world", "tick_rate")


def evaluate(res: dict) -> list[dict]:
    """[{target, measured, met}] with met True, False or None (not measured)."""
    out = []

    def add(target: str, measured: str | None, met: bool | None) -> None:
        out.append({"target": target, "measured": measured or "not measured",
                    "met": None if measured is None else met})

    lock = res.get("lockstep") or {}
    for n, goal in (("6", 600), ("24", 200)):
        r = _rate(lock.get(n))
        add(f"lockstep N = {n}: at least {goal} ticks/s",
            None if r is None else f"{r:.1f} ticks/s", r is not None and r >= goal)

    rates = sorted((int(n), _rate(r)) for n, r in lock.items() if _rate(r))
    if len(rates) >= 2:
        n0, r0 = rates[0]
        worst = min(n * r / (n0 * r0) for n, r in rates[1:])
        add("lockstep: throughput falls no faster than 1/N",
            f"N x ticks/s at least {worst:.2f} of N = {n0}'s", worst >= ONE_OVER_N_SLACK)
    else:
        add("lockstep: throughput falls no faster than 1/N", None, None)

    held = []
    for n, r in (res.get("realtime") or {}).items():
        w = r.get("world", {}) if isinstance(r, dict) else {}
        ticks, late, p99 = w.get("ticks"), w.get("late_ticks"), w.get("latency_p99_ms")
        if ticks and late is not None and p99 is not None and not r.get("error"):
            held.append((int(n), late / ticks < LATE_MAX and p99 < P99_MAX_MS))
    if held:
        ok = [n for n, h in sorted(held) if h]
        largest = max(ok) if ok else None
        add(f"realtime 50 Hz: under {LATE_MAX:.0%} late and p99 under {P99_MAX_MS:.0f} ms "
            "up to N = 100", f"largest N held: {largest if largest else 'none'} "
            f"(of {', '.join(str(n) for n, _ in sorted(held))})",
            largest is not None and largest >= 100)
    else:
        add("realtime 50 Hz: under 1 % late and p99 under 10 ms up to N = 100", None, None)

    rss = [(dig(r, "processes", "robot", "rss_mb_max"), dig(r, "processes", "robot", "pss_mb_max"))
           for section in ("lockstep", "realtime") for r in (res.get(section) or {}).values()]
    rss = [(a, b) for a, b in rss if a]
    if rss:
        top = max(a for a, _ in rss)
        pss = max((b for _, b in rss if b), default=None)
        add("memory: under 40 MB resident per robot process",
            f"RSS {top:.1f} MB" + (f" (PSS {pss:.1f} MB)" if pss else ""), top < 40)
    else:
        add("memory: under 40 MB resident per robot process", None, None)

    _hosts(res.get("hosts"), add)

    step = dig(res, "micro", "world_step_20_obstacles", "100", "step_us")
    add("world step, 100 robots and 20 obstacles: under 2 ms",
        None if step is None else f"{step / 1000:.2f} ms", step is not None and step < 2000)

    start = dig(lock, "6", "startup_s") or dig(res, "realtime", "6", "startup_s")
    add("start-up, N = 6, to the first tick: under 2 s",
        None if start is None else f"{start:.1f} s", start is not None and start < 2.0)

    eng = res.get("engine") or {}
    for suffix, n in (("", 6), ("_20", 20)):
        ratio, ratio_cpu = eng.get("ratio_wall" + suffix), eng.get("ratio_cpu" + suffix)
        add(f"inproc N = {n}: at least 3 x the peer's steps/s, whole commands",
            None if ratio is None else f"x{ratio} by wall time, x{ratio_cpu} by CPU time",
            ratio is not None and ratio >= 3.0)
    for key, goal, what in (("inproc_100_obstacles", 1500, "inproc, 100 robots and 20 obstacles"),
                            ("distributed_readme", 500, "the README's lockstep command, whole")):
        r = dig(eng, key, "ticks_per_s")
        add(f"{what}: at least {goal} ticks/s", None if r is None else f"{r:.1f} ticks/s",
            r is not None and r >= goal)
    r = dig(eng, "inproc_1000", "running_ticks_per_s")
    add("inproc, 1000 robots: at least 50 ticks/s while running (real time at 20 ms)",
        None if r is None else f"{r:.1f} ticks/s", r is not None and r >= 50)
    w48 = dig(res, "realtime", "48", "world") or {}
    ticks, late, p99 = w48.get("ticks"), w48.get("late_ticks"), w48.get("latency_p99_ms")
    add("realtime 50 Hz, 48 robots: under 1 % late and p99 under 20 ms",
        None if not ticks or late is None or p99 is None
        else f"{100 * late / ticks:.2f} % late, p99 {p99:.1f} ms",
        bool(ticks) and late is not None and p99 is not None and late / ticks < 0.01 and p99 < 20)
    return out


# issue 24: robot hosts (tools/bench_hosts.py)
HOSTS_STARTUP_MAX = 10.0  # s, 100 robots to the first tick
ROBOT_PSS_MAX = 24.0  # MB, a one-robot process: no larger than before hosts


def _hosts(hosts: dict | None, add) -> None:
    """Realtime 100 robots in hosts under 1 % late; 100 robots started within 10 s; a
    one-robot process's PSS no larger than before."""
    hosts = hosts or {}
    runs = [(int(n), int(k), r) for n, by_k in hosts.items() for k, r in by_k.items()
            if isinstance(r, dict) and not r.get("error")]
    hosted = [(n, r) for n, k, r in runs if k > 1 and n >= 100]
    w = hosted[0][1].get("world", {}) if hosted else {}
    ticks, late = w.get("ticks"), w.get("late_ticks")
    add(f"robot hosts, realtime 50 Hz, 100 robots: under {LATE_MAX:.0%} late",
        None if not ticks or late is None else f"{100 * late / ticks:.2f} % late "
        f"(K = {hosted[0][1].get('per_process')})", bool(ticks) and late / ticks < LATE_MAX)
    starts = sorted((r["startup_s"], k) for n, k, r in runs if n >= 100 and "startup_s" in r)
    add(f"robot hosts, start-up of 100 robots to the first tick: under {HOSTS_STARTUP_MAX:.0f} s",
        None if not starts else ", ".join(f"{s:.1f} s (K = {k})" for s, k in starts),
        bool(starts) and starts[0][0] < HOSTS_STARTUP_MAX)
    pss = [dig(r, "processes", "robot", "pss_mb_max") for n, k, r in runs if k == 1]
    pss = [p for p in pss if p]
    add(f"robot hosts, memory of a one-robot process: PSS at most {ROBOT_PSS_MAX:.0f} MB",
        None if not pss else f"PSS {max(pss):.1f} MB", bool(pss) and max(pss) <= ROBOT_PSS_MAX)


def lines(res: dict) -> list[str]:
    rows = evaluate(res)
    width = max(len(r["target"]) for r in rows)
    verdict = {True: "met", False: "MISSED", None: "-"}
    return ["targets:"] + [
        f"  {r['target']:<{width}}  {r['measured']:<46} {verdict[r['met']]}" for r in rows]
