"""CPU of every thread of running swarm processes over a window, from /proc (Linux).

    python -m tools.thread_cpu --window 5              # every swarm process on this host
    python -m tools.thread_cpu --window 5 --pid 1234   # some processes only

A sampling profiler (py-spy) counts a thread blocked in zenoh's native code as busy; this
counts what the kernel charged each thread, so it tells which threads burn the cores: the
main thread, the other Python threads ("python": the writer, and zenoh-python's callback
threads, one per callback subscriber, each sample handed to one), zenoh's own rx/tx
threads. It prints a line per process, busiest first.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from tools import bench_swarm
from tools.bench import seconds_arg


def threads(pid: int) -> dict[int, tuple[str, int]]:
    """{tid: (name, utime + stime in clock ticks)}; empty once the process is gone."""
    out = {}
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in tids:
        try:
            stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
        except OSError:
            continue
        name = stat[stat.index("(") + 1:stat.rindex(")")]
        if int(tid) == pid:
            name = "main"  # Python's threads all carry the process's name: tell this one
        out[int(tid)] = (name, bench_swarm.cpu_ticks(stat))
    return out


def role(pid: int) -> str | None:
    """What swarm process pid is ('robot 3', 'world', ...), or None for another one."""
    r = bench_swarm.role(pid)
    if r == "robot":
        args = bench_swarm.cmdline(pid)
        if "--id" in args[:-1]:
            return f"robot {args[args.index('--id') + 1]}"
    return r


def swarm_pids() -> list[int]:
    return [int(p) for p in os.listdir("/proc") if p.isdigit() and role(int(p)) is not None]


def measure(pids: list[int], window: float) -> list[tuple[int, str, float, list]]:
    """[(pid, role, % of a core, [(thread name, % of a core), ...])], busiest first."""
    hz = os.sysconf("SC_CLK_TCK")
    before = {p: threads(p) for p in pids}
    time.sleep(window)
    rows = []
    for p in pids:
        after = threads(p)
        per = sorted(((after[t][1] - before[p].get(t, (n, 0))[1]) * 100 / hz / window, n)
                     for t, (n, _) in after.items())[::-1]
        rows.append((p, role(p) or "?", sum(c for c, _ in per), [(n, c) for c, n in per if c]))
    return sorted(rows, key=lambda r: -r[2])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.thread_cpu", description=__doc__.split("\n\n")[0])
    ap.add_argument("--window", type=seconds_arg(True), default=5.0,
                    help="seconds measured (default 5)")
    ap.add_argument("--pid", type=int, action="append", help="a process to measure (repeatable; "
                    "default: every swarm process on this host)")
    args = ap.parse_args(argv)
    pids = args.pid or swarm_pids()
    if not pids:
        print("no swarm process is running (start one: swarm up ...)", file=sys.stderr)
        return 2
    for pid, name, total, per in measure(pids, args.window):
        detail = ", ".join(f"{n} {c:.1f}" for n, c in per[:8])
        print(f"{name:>12} (pid {pid}): {total:5.1f} % of a core  [{detail}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
