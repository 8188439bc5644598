"""Child processes for tests/test_bus.py, and the round-trip benchmark; run from the root:

    python -m tests.helpers.bus_child token ENDPOINT KEY        hold a token until killed
    python -m tests.helpers.bus_child subscriber ENDPOINT KEY close|forget
    python -m tests.helpers.bus_child open ENDPOINT             try to open a client session
    python -m tests.helpers.bus_child echo ENDPOINT IN OUT      republish IN on OUT
    python -m tests.helpers.bus_child bench [N]                 round trip through a router
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import threading
import time

from swarm.bus import Bus, BusError, wait_for_router
from tests.helpers import find_free_port


def token(endpoint: str, key: str) -> int:
    with Bus(endpoint) as bus:
        bus.token(key)
        print("ready", flush=True)
        threading.Event().wait(120)  # the test kills us long before
    return 0


def subscriber(endpoint: str, key: str, how: str) -> int:
    """Receive one sample with a callback subscriber, then either close the bus or leave it
    open on purpose (the exit hook in swarm.bus must still let the process end)."""
    got = threading.Event()
    bus = Bus(endpoint)
    bus.subscribe(key, lambda k, p, a: got.set())
    print("ready", flush=True)
    if not got.wait(30):
        print("no sample", flush=True)
        return 1
    print("got", flush=True)
    if how == "close":
        bus.close()
    return 0


def try_open(endpoint: str) -> int:
    try:
        Bus(endpoint).close()
    except BusError as e:
        print(f"BusError: {e}", flush=True)
        return 3
    print("opened", flush=True)
    return 0


def echo(endpoint: str, key_in: str, key_out: str) -> int:
    with Bus(endpoint) as bus:
        pub = bus.publisher(key_out, block=True, express=True)
        bus.subscribe(key_in, lambda k, p, a: pub.put(p))
        print("ready", flush=True)
        threading.Event().wait(120)
    return 0


def _ping(bus: Bus, n: int, pull: bool) -> list[float]:
    pub = bus.publisher("bench/ping", block=True, express=True)
    if pull:
        rx = bus.subscribe_queue("bench/pong")
        wait = lambda: rx.recv(timeout=2.0) is not None  # noqa: E731
    else:
        ev = threading.Event()
        bus.subscribe("bench/pong", lambda k, p, a: ev.set())

        def wait() -> bool:
            ok = ev.wait(2.0)
            ev.clear()
            return ok
    for _ in range(200):  # until the echo's subscription has reached us, then warm up
        pub.put(b"w")
        if wait():
            break
    rtts = []
    for _ in range(n):
        t0 = time.perf_counter()
        pub.put(b"x")
        if not wait():
            raise SystemExit("a ping was lost")
        rtts.append(time.perf_counter() - t0)
    return rtts


def bench(n: int = 5000) -> int:
    """Round trip of a one-byte message: this process -> router -> echo process -> router ->
    this process; all three separate Python processes on loopback."""
    endpoint = f"tcp/127.0.0.1:{find_free_port()}"
    procs = [subprocess.Popen([sys.executable, "-m", "swarm.bus", "--listen", endpoint],
                              stdout=subprocess.DEVNULL)]
    try:
        wait_for_router(endpoint, 10)
        procs.append(subprocess.Popen(
            [sys.executable, "-m", __spec__.name, "echo", endpoint, "bench/ping", "bench/pong"],
            stdout=subprocess.PIPE, text=True))
        procs[-1].stdout.readline()
        for pull in (False, True):
            with Bus(endpoint) as bus:
                r = sorted(_ping(bus, n, pull))
            kind = "subscribe_queue + recv" if pull else "callback + Event"
            print(f"{kind:24s} n={n} p50 {r[n // 2] * 1e6:.0f} us  p90 "
                  f"{r[int(n * .9)] * 1e6:.0f} us  p99 {r[int(n * .99)] * 1e6:.0f} us  "
                  f"mean {statistics.fmean(r) * 1e6:.0f} us")
        with Bus(endpoint) as a, Bus(endpoint) as b:
            count, done, total = [0], threading.Event(), 100_000

            def on(k, p, at):
                count[0] += 1
                if count[0] == total:
                    done.set()
            a.subscribe("bench/flood", on)
            pub = b.publisher("bench/flood", block=True)
            time.sleep(0.3)
            t0 = time.perf_counter()
            for _ in range(total):
                pub.put(b"12345678")
            done.wait(30)
            dt = time.perf_counter() - t0
            print(f"BLOCK publisher -> callback subscriber: {count[0] / dt:,.0f} msg/s "
                  f"({count[0]} of {total} received)")
    finally:
        for p in procs:
            p.kill()
            p.wait()
    return 0


if __name__ == "__main__":
    role, *rest = sys.argv[1:]
    fn = {"token": token, "subscriber": subscriber, "open": try_open, "echo": echo,
          "bench": lambda *a: bench(*map(int, a))}[role]
    sys.exit(fn(*rest))
