"""Whole swarms under measurement (not a test): `swarm up` as a child, timed from outside.

One run: start `swarm up` on a free port with a long duration, wait for the first tick
(the world's first `world/info` sample, which it publishes just before tick 0), let it
run a warm-up and a measuring window while reading each process's CPU time and memory
from /proc, then SIGTERM the launcher, which stops every process; the world's closing
`world: ticks=...` line gives the tick rate, late ticks and latencies. Every wait is
bounded, and whatever is left of the run's processes afterwards is killed by pid.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

CLK_TCK = os.sysconf("SC_CLK_TCK")
PAGE = os.sysconf("SC_PAGE_SIZE")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --- /proc ---------------------------------------------------------------------------------

def _read(path: str) -> str | None:
    try:
        with open(path) as f:
            return f.read()
    except OSError:
        return None


def children(pid: int) -> list[int]:
    """Direct children of pid (the launcher spawns every process of a run itself)."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        stat = _read(f"/proc/{entry}/stat")
        if stat is None:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[1]) == pid:
            out.append(int(entry))
    return out


def cmdline(pid: int | str) -> list[str]:
    """pid's command line, word by word ([] if it is gone). A forked robot's is set as one
    string (swarm/cli/forking.py), a spawned one's is NUL-separated: both split alike."""
    return (_read(f"/proc/{pid}/cmdline") or "").replace("\0", " ").split()


def role(pid: int) -> str | None:
    cmd = cmdline(pid)
    if "swarm.bus" in cmd or "router" in cmd:
        return "router"
    for r in ("robot", "world", "supervisor"):
        if r in cmd:
            return r
    return None


def cpu_ticks(stat: str) -> int:
    """utime + stime, in clock ticks, of a /proc/.../stat line (a process's or a thread's)."""
    fields = stat.rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])


def cpu_seconds(pid: int) -> float | None:
    stat = _read(f"/proc/{pid}/stat")
    return None if stat is None else cpu_ticks(stat) / CLK_TCK


def memory_mb(pid: int) -> tuple[float | None, float | None]:
    """(resident, proportional) set size in MB; PSS shares pages among the processes that
    map them (the interpreter, numpy, zenoh), RSS counts them in full for each."""
    rss = pss = None
    status = _read(f"/proc/{pid}/status") or ""
    if m := re.search(r"VmRSS:\s+(\d+) kB", status):
        rss = int(m.group(1)) / 1024
    rollup = _read(f"/proc/{pid}/smaps_rollup") or ""
    if m := re.search(r"Pss:\s+(\d+) kB", rollup):
        pss = int(m.group(1)) / 1024
    return rss, pss


def snapshot(launcher: int) -> dict[int, tuple[str, float]]:
    out = {}
    c = cpu_seconds(launcher)
    if c is not None:
        out[launcher] = ("launcher", c)
    for pid in children(launcher):
        r, c = role(pid), cpu_seconds(pid)
        if r is not None and c is not None:
            out[pid] = (r, c)
    return out


def summarise(before: dict, after: dict, wall: float, mem: dict[int, tuple],
              ticks: int) -> dict:
    """Per role: CPU share of one core over the window (mean and max), CPU time per tick
    (per process of the role) and memory; the total of all processes too."""
    roles: dict[str, dict[str, list]] = {}
    for pid, (r, c1) in after.items():
        if pid not in before:
            continue
        d = roles.setdefault(r, {"cpu": [], "rss": [], "pss": []})
        d["cpu"].append(100.0 * (c1 - before[pid][1]) / wall)
        rss, pss = mem.get(pid, (None, None))
        if rss is not None:
            d["rss"].append(rss)
        if pss is not None:
            d["pss"].append(pss)
    out = {}
    for r, d in sorted(roles.items()):
        mean = sum(d["cpu"]) / len(d["cpu"])
        out[r] = {"count": len(d["cpu"]), "cpu_pct_mean": round(mean, 1),
                  "cpu_pct_max": round(max(d["cpu"]), 1),
                  "cpu_ms_per_tick": round(10 * mean * wall / ticks, 3) if ticks else None}
        for k in ("rss", "pss"):
            if d[k]:
                out[r][f"{k}_mb_mean"] = round(sum(d[k]) / len(d[k]), 1)
                out[r][f"{k}_mb_max"] = round(max(d[k]), 1)
    total = sum(v["cpu_pct_mean"] * v["count"] for v in out.values())
    out["total"] = {"cpu_pct": round(total, 1), "ticks": ticks,
                    "cpu_ms_per_tick": round(10 * total * wall / ticks, 3) if ticks else None}
    return out


# --- one run -------------------------------------------------------------------------------

_STATS = re.compile(r"world: (.*)$")


def parse_stats(lines: list[str]) -> dict | None:
    for line in reversed(lines):
        if m := _STATS.search(line):
            out = {}
            for kv in m.group(1).split():
                k, _, v = kv.partition("=")
                try:
                    out[k] = float(v) if "." in v or v in ("nan", "inf") else int(v)
                except ValueError:
                    out[k] = v
            return out
    return None


class _Lines:
    def __init__(self, stream):
        self.lines: list[str] = []
        self._t = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._t.start()

    def _read(self, stream) -> None:
        for line in stream:
            self.lines.append(line.rstrip("\n"))

    def join(self, timeout: float) -> None:
        self._t.join(timeout)


def run(n: int, clock: str, window: float, *, warmup: float = 1.0, startup_timeout: float = 120.0,
        record: bool = True, formation: str | None = None, dt: float | None = None,
        seed: int = 1, per_process: int = 1) -> dict:
    """One measured `swarm up` (`per_process` robots in each robot process); a dict of
    figures (with "error" if it failed)."""
    from swarm.bus import Bus, BusError
    from tools.bench_floor import default_formation

    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    tmp = tempfile.mkdtemp(prefix="swarm-bench-")
    rec = Path(tmp) / "run.mcap"
    cmd = [sys.executable, "-m", "swarm.cli", "up", "--n", str(n),
           "--formation", formation or default_formation(n), "--clock", clock,
           "--duration", "3600", "--seed", str(seed), "--quiet", "--listen", ep]
    if dt is not None:
        cmd += ["--dt", str(dt)]
    if record:
        cmd += ["--record", str(rec)]
    if per_process > 1:
        cmd += ["--robots-per-process", str(per_process)]
    result: dict = {"n": n, "clock": clock, "window_s": window, "per_process": per_process}
    first = threading.Event()
    truths = [0]
    t_spawn = time.monotonic()
    p = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    out, err = _Lines(p.stdout), _Lines(p.stderr)
    t_first = None
    try:
        bus = None
        deadline = t_spawn + startup_timeout
        while bus is None and time.monotonic() < deadline and p.poll() is None:
            try:
                bus = Bus(ep, connect_timeout=1.0)
            except BusError:
                time.sleep(0.05)
        if bus is None:
            raise RuntimeError("the run's router never answered")
        with bus:
            bus.subscribe("swarm/world/info", lambda k, pl, a: first.set())
            bus.subscribe("swarm/world/truth", lambda k, pl, a: truths.__setitem__(0, truths[0] + 1))
            while not first.wait(0.1):
                if p.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("no first tick within "
                                       f"{startup_timeout:g} s (rc={p.poll()})")
            t_first = time.monotonic()
            result["startup_s"] = round(t_first - t_spawn, 3)
            time.sleep(warmup)
            before, t0, k0 = snapshot(p.pid), time.monotonic(), truths[0]
            time.sleep(window)
            after, t1, k1 = snapshot(p.pid), time.monotonic(), truths[0]
            mem = {pid: memory_mb(pid) for pid in after}
            result["window_tick_rate"] = round((k1 - k0) / (t1 - t0), 1)
            result["processes"] = summarise(before, after, t1 - t0, mem, k1 - k0)
    except RuntimeError as e:
        result["error"] = str(e)
    finally:
        stop(p)
        out.join(5)
        err.join(5)
    stats = parse_stats(out.lines)
    if stats:
        result["world"] = stats
    elif "error" not in result:
        result["error"] = "no world stats: " + " | ".join(err.lines[-3:])
    if record and rec.exists() and stats:
        result["recording"] = check_recording(rec, n)
    if err.lines:
        result["stderr_tail"] = err.lines[-5:]
    leftovers = stray(ep)
    if leftovers:
        result["stray_processes_killed"] = len(leftovers)
    for f in Path(tmp).glob("*"):
        f.unlink()
    os.rmdir(tmp)
    return result


def stop(p: subprocess.Popen, grace: float = 30.0) -> None:
    """SIGTERM the launcher (it stops its processes in order), SIGKILL its group if stuck."""
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(grace)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)


def stray(marker: str) -> list[int]:
    """Kill (by pid) any process of this run still alive: its command line names our port."""
    pids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit() and int(entry) != os.getpid():
            if marker in " ".join(cmdline(entry)):
                pids.append(int(entry))
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return pids


def check_recording(path: Path, n: int) -> dict:
    """Counts per key family in the recording, and whether every tick's samples are there:
    each robot's sensors, cmd and pose for every recorded truth tick (the last tick may be
    cut short by the stop), and a state for at least every STATE_EVERY-th."""
    from mcap.reader import make_reader

    from agents.cycle import STATE_EVERY

    counts: dict[str, int] = {}
    total = 0
    try:
        with open(path, "rb") as f:
            for _schema, channel, _msg in make_reader(f).iter_messages():
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                total += 1
    except Exception as e:  # noqa: BLE001 - a cut-off file: say so, count what is there
        from swarm.recording import load

        run = load(path, with_states=False)
        return {"indexed": False, "error": f"{type(e).__name__}: {e}"[:200],
                "truth": len(run.truth), "messages": sum(run.counts.values()),
                "complete": False}
    truth = counts.get("swarm/world/truth", 0)
    short = 0
    for rid in range(1, n + 1):
        for fam in ("sensors", "cmd", "pose"):
            c = counts.get(f"swarm/robot/{rid}/{fam}", 0)
            short = max(short, truth - 1 - c)
        short = max(short, (truth - 1) // STATE_EVERY - counts.get(f"swarm/robot/{rid}/state", 0))
    return {"messages": total, "truth": truth, "complete": short <= 0,
            "missing_per_channel_max": max(short, 0)}
