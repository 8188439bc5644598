"""Recorder throughput (not a test): messages per second written, and none dropped.

- `in_process`: swarm.supervisor.recorder.Recorder alone, fed a lockstep tick's mix of samples
  (truth, then each robot's sensors, pose, state and cmd), the /viz channels derived.
- `over_zenoh`: a real `swarm supervisor --record` behind a router, and a blaster process
  publishing that mix as fast as BLOCK congestion control lets it; the file is then read
  back: every sample sent must be in it, and its log times give the rate written.
- `paced`: the same supervisor fed that mix at a steady tick rate, as a swarm would feed it:
  the supervisor's CPU per tick (from /proc), the only process of the measurement whose
  code is the swarm's (`python -m tools.bench_recorder --paced N RATE SECONDS`).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from swarm import messages as m


def tick_mix(n: int, tick: int) -> list[tuple[str, bytes]]:
    """One lockstep tick's samples for n robots, as the recorder sees them."""
    t = tick * 0.02
    robots = {i: (float(i), 0.1 * tick, 0.0, 0.3) for i in range(1, n + 1)}
    out = [("swarm/world/truth", m.Truth(tick, t, robots, ()).to_wire())]
    for i in range(1, n + 1):
        out += [
            (f"swarm/robot/{i}/sensors", m.Sensors(tick, t, 0.02, (0.6,) * 9, (0.006, 0.001),
                                                   None, 1, False).to_wire()),
            (f"swarm/robot/{i}/pose", m.Pose(tick, t, float(i), 0.1 * tick, 0.0, 0.3).to_wire()),
            (f"swarm/robot/{i}/state", m.State(tick, t, 0.0, 0.3, 0.01, "oblique", 1, False, 0.0,
                                               0.3, (0.1,), (2.0,), 0.2, 1.4).to_wire()),
            (f"swarm/robot/{i}/cmd", m.Cmd(tick, 0.3, 0.01).to_wire()),
        ]
    return out


def in_process(n: int = 6, ticks: int = 2000) -> dict:
    from swarm.supervisor.recorder import Recorder

    mixes = [tick_mix(n, k) for k in range(ticks)]
    with tempfile.TemporaryDirectory(prefix="swarm-bench-") as tmp:
        rec = Recorder(Path(tmp) / "r.mcap", {"bench": "recorder"})
        t0 = time.perf_counter()
        for mix in mixes:
            for key, payload in mix:
                rec.write(key, payload)
        rec.close()
        wall = time.perf_counter() - t0
        count = sum(len(x) for x in mixes)
    return {"n": n, "messages": count, "wall_s": round(wall, 3),
            "messages_per_s": round(count / wall), "us_per_message": round(1e6 * wall / count, 1)}


def blast(endpoint: str, n: int, ticks: int) -> int:
    """The publishing side of `over_zenoh`: print the seconds it took to send everything."""
    from swarm.bus import Bus

    mixes = [tick_mix(n, k) for k in range(ticks)]
    with Bus(endpoint) as bus:
        pubs = {key: bus.publisher(key, block=True) for key, _ in mixes[0]}
        # the supervisor declares its token once it records: wait for it (bounded)
        deadline = time.monotonic() + 60.0
        while not bus.alive_now("swarm/alive/supervisor/*", timeout=0.5):
            if time.monotonic() > deadline:
                print("nan", flush=True)
                return 1
            time.sleep(0.1)
        t0 = time.perf_counter()
        for mix in mixes:
            for key, payload in mix:
                pubs[key].put(payload)
        print(f"{time.perf_counter() - t0:.4f}", flush=True)
        sys.stdin.read()  # samples may still be queued: stay until the parent has them all
    return 0


def over_zenoh(n: int = 6, ticks: int = 2000, timeout_s: float = 60.0) -> dict:
    from mcap.reader import make_reader

    from tools.bench_swarm import free_port, stop

    ep = f"tcp/127.0.0.1:{free_port()}"
    procs: list[subprocess.Popen] = []
    with tempfile.TemporaryDirectory(prefix="swarm-bench-") as tmp:
        path = Path(tmp) / "r.mcap"
        try:
            router = subprocess.Popen([sys.executable, "-m", "swarm.bus", "--listen", ep],
                                      stdout=subprocess.PIPE, text=True)
            procs.append(router)
            router.stdout.readline()
            sup = subprocess.Popen([sys.executable, "-m", "swarm.cli", "supervisor", "--n", str(n),
                                    "--formation", "wedge", "--connect", ep,
                                    "--record", str(path)], stdout=subprocess.DEVNULL)
            procs.append(sup)
            blaster = subprocess.Popen(
                [sys.executable, "-m", "tools.bench_recorder", "--blast", ep, str(n), str(ticks)],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
            procs.append(blaster)
            send_s = float(blaster.stdout.readline())
            # the recorder may lag behind: wait until the file (flushed every second) stops
            # growing for two seconds
            size, still, deadline = -1, time.monotonic(), time.monotonic() + timeout_s
            while time.monotonic() - still < 2.0 and time.monotonic() < deadline:
                time.sleep(0.25)
                if path.exists() and path.stat().st_size != size:
                    size, still = path.stat().st_size, time.monotonic()
        finally:
            for p in reversed(procs):
                if p.stdin:
                    p.stdin.close()
                    try:
                        p.wait(5)
                    except subprocess.TimeoutExpired:
                        pass
                stop(p, 10.0)
        counts, first, last = 0, None, None
        with open(path, "rb") as f:
            for _s, ch, msg in make_reader(f).iter_messages():
                if ch.topic.startswith("swarm/robot/") or ch.topic == "swarm/world/truth":
                    counts += 1
                    first = msg.log_time if first is None else min(first, msg.log_time)
                    last = msg.log_time if last is None else max(last, msg.log_time)
    sent = ticks * (4 * n + 1)
    span = (last - first) / 1e9 if counts > 1 else float("nan")
    return {"n": n, "sent": sent, "recorded": counts, "dropped": sent - counts,
            "send_s": round(send_s, 3), "messages_per_s": round(counts / span) if span else None}


def _count(path: Path) -> int:
    from mcap.reader import make_reader

    n = 0
    with open(path, "rb") as f:
        for _s, ch, _msg in make_reader(f).iter_messages(log_time_order=False):
            n += ch.topic.startswith("swarm/robot/") or ch.topic == "swarm/world/truth"
    return n


def paced(n: int = 24, rate: float = 100.0, seconds: float = 8.0) -> dict:
    """A recording supervisor fed `rate` ticks a second of the n-robot mix for `seconds`:
    its CPU time per tick over that window (and one second more, to drain), and whether
    every sample sent is in the file."""
    from swarm.bus import Bus
    from tools.bench_swarm import cpu_seconds, free_port, stop

    ep = f"tcp/127.0.0.1:{free_port()}"
    ticks = int(rate * seconds)
    mixes = [tick_mix(n, k) for k in range(ticks)]
    with tempfile.TemporaryDirectory(prefix="swarm-bench-") as tmp:
        path = Path(tmp) / "r.mcap"
        router = subprocess.Popen([sys.executable, "-m", "swarm.bus", "--listen", ep],
                                  stdout=subprocess.PIPE, text=True)
        sup = None
        try:
            router.stdout.readline()
            sup = subprocess.Popen([sys.executable, "-m", "swarm.cli", "supervisor", "--n", str(n),
                                    "--formation", "wedge", "--connect", ep, "--record", str(path)],
                                   stdout=subprocess.DEVNULL)
            with Bus(ep) as bus:
                pubs = {key: bus.publisher(key, block=True) for key, _ in mixes[0]}
                deadline = time.monotonic() + 60.0
                while not bus.alive_now("swarm/alive/supervisor/*", timeout=0.5):
                    if time.monotonic() > deadline or sup.poll() is not None:
                        raise RuntimeError("the supervisor never declared its token")
                    time.sleep(0.1)
                time.sleep(1.0)  # its start-up over
                c0, t0 = cpu_seconds(sup.pid), time.monotonic()
                for k, mix in enumerate(mixes):
                    for key, payload in mix:
                        pubs[key].put(payload)
                    pause = t0 + (k + 1) / rate - time.monotonic()
                    if pause > 0:
                        time.sleep(pause)
                late_s = max(0.0, time.monotonic() - t0 - seconds)
                time.sleep(1.0)
                c1 = cpu_seconds(sup.pid)
        finally:
            if sup is not None:
                stop(sup, 10.0)
            stop(router, 10.0)
        recorded = _count(path)
    sent = ticks * (4 * n + 1)
    return {"n": n, "rate": rate, "ticks": ticks, "sup_cpu_s": round(c1 - c0, 3),
            "sup_ms_per_tick": round(1000 * (c1 - c0) / ticks, 3), "behind_s": round(late_s, 2),
            "sent": sent, "recorded": recorded, "dropped": sent - recorded}


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(
        prog="python -m tools.bench_recorder",
        description="The recorder's cost: by default its writer in one process, then behind "
                    "Zenoh at full rate; --paced N RATE SECONDS: a recording supervisor fed "
                    "an N-robot tick mix at RATE ticks/s for SECONDS, its CPU a tick and "
                    "whether every sample was recorded.")
    ap.add_argument("--paced", nargs=3, metavar=("N", "RATE", "SECONDS"))
    ap.add_argument("--blast", nargs=3, metavar=("ENDPOINT", "N", "COUNT"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.blast:
        return blast(a.blast[0], int(a.blast[1]), int(a.blast[2]))
    if a.paced:
        print(paced(int(a.paced[0]), float(a.paced[1]), float(a.paced[2])))
        return 0
    print(in_process())
    print(over_zenoh())
    return 0


if __name__ == "__main__":
    sys.exit(main())
