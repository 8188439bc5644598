"""The floors a distributed lockstep tick is measured against (not a test).

- `single_process(n)`: the same world, robot cycles and supervisor logic stepped in one
  process with no transport (swarm/engine/inproc.py, `swarm up --engine inproc`): what the
  swarm computes, minus the cost of distribution. `trajectory` returns its truth payloads,
  which equal a lockstep swarm's byte for byte.
- `round_trip(endpoint)`: a tiny message to another process and back, over the same Zenoh
  setup as world <-> robot in lockstep (`python -m tools.bench_floor --echo ENDPOINT` is
  the other end): a robot's session options, express BLOCK publishers, callbacks.

    python -m tools.bench_floor [--n 6 24] [--ticks 500]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import threading
import time

from swarm import scenario as sc
from swarm.engine.inproc import InProc

PING, PONG = "bench/floor/ping", "bench/floor/pong"


def scenario_for(n: int, formation: str | None = None, **changes) -> sc.Scenario:
    """What `swarm up --n N --formation F --clock lockstep --seed 1 --duration 3600` runs."""
    import dataclasses

    s = sc.default(n, formation or default_formation(n), changes.pop("duration", 3600.0))
    return dataclasses.replace(s, clock="lockstep", seed=changes.pop("seed", 1), **changes)


def default_formation(n: int) -> str:
    return "hexagon" if n == 6 else "wedge"


def single_process(n: int, ticks: int = 500, budget_s: float = 10.0) -> dict:
    """Ticks per second of the one-process loop with n robots (stops early at budget_s)."""
    loop = InProc(scenario_for(n))
    for _ in range(10):  # warm up
        loop.tick()
    t0 = time.perf_counter()
    done = 0
    while done < ticks and time.perf_counter() - t0 < budget_s:
        loop.tick()
        done += 1
    wall = time.perf_counter() - t0
    return {"n": n, "ticks": done, "wall_s": round(wall, 3), "ticks_per_s": round(done / wall, 1),
            "ms_per_tick": round(1e3 * wall / done, 3)}


def trajectory(scenario: sc.Scenario, ticks: int) -> list[bytes]:
    loop = InProc(scenario)
    return [loop.tick() for _ in range(ticks)]


# --- the transport floor ------------------------------------------------------------------

def echo(endpoint: str) -> int:
    """The other end of `round_trip`: send every ping straight back, until stdin closes."""
    from agents.robot import bus_options
    from swarm.bus import Bus

    with Bus(endpoint, **bus_options(scenario_for(2))) as bus:
        pub = bus.publisher(PONG, block=True, express=True)
        bus.subscribe(PING, lambda k, p, a: pub.put(p))
        print("ready", flush=True)
        sys.stdin.read()  # the parent closes it (or dies) to stop us
    return 0


def round_trip(endpoint: str, count: int = 2000, timeout_s: float = 20.0) -> dict:
    """Round-trip times of a 16-byte message to an echo process and back, in µs."""
    from agents.robot import bus_options
    from swarm.bus import Bus

    child = subprocess.Popen([sys.executable, "-m", "tools.bench_floor", "--echo", endpoint],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    rtts: list[float] = []
    try:
        ready = _readline(child, 15.0)
        if ready.strip() != "ready":
            raise RuntimeError(f"echo process did not start: {ready!r}")
        got = threading.Event()
        with Bus(endpoint, **bus_options(scenario_for(2))) as bus:
            bus.subscribe(PONG, lambda k, p, a: got.set())
            pub = bus.publisher(PING, block=True, express=True)
            # the subscription needs a moment to reach the echo side through the router
            deadline = time.monotonic() + 5.0
            while not got.is_set() and time.monotonic() < deadline:
                pub.put(b"warm-up")
                got.wait(0.05)
            end = time.monotonic() + timeout_s
            payload = b"0123456789abcdef"
            for i in range(count + 100):
                got.clear()
                t0 = time.perf_counter()
                pub.put(payload)
                if not got.wait(1.0):
                    continue
                if i >= 100:
                    rtts.append(time.perf_counter() - t0)
                if time.monotonic() > end:
                    break
    finally:
        child.stdin.close()
        try:
            child.wait(5)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait(5)
    if not rtts:
        raise RuntimeError("no round trip completed")
    us = sorted(1e6 * r for r in rtts)
    return {"count": len(us), "p50_us": round(statistics.median(us), 1),
            "mean_us": round(statistics.fmean(us), 1),
            "p99_us": round(us[min(len(us) - 1, int(0.99 * len(us)))], 1),
            "ticks_per_s_bound": round(1e6 / statistics.median(us), 1)}


def _readline(p: subprocess.Popen, timeout: float) -> str:
    out: list[str] = []
    t = threading.Thread(target=lambda: out.append(p.stdout.readline()), daemon=True)
    t.start()
    t.join(timeout)
    return out[0] if out else ""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--echo", metavar="ENDPOINT", help=argparse.SUPPRESS)
    ap.add_argument("--n", type=int, nargs="+", default=[6, 24])
    ap.add_argument("--ticks", type=int, default=500)
    args = ap.parse_args(argv)
    if args.echo:
        return echo(args.echo)
    for n in args.n:
        r = single_process(n, args.ticks)
        print(f"N={n:>4}: {r['ticks_per_s']:>8.1f} ticks/s ({r['ms_per_tick']} ms per tick)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
