"""`swarm bench`: the benchmark suite of the swarm (docs/performance.md). Not a test.

Sections (all by default, or those named with --sections):
  floor     round trip of a tiny message between two processes over the swarm's Zenoh
            setup, and the same world and robot cycles stepped in one process with no
            transport (tools/bench_floor.py), for each lockstep N
  lockstep  `swarm up --clock lockstep` throughput: ticks/s and real-time factor at
            dt = 20 ms, as a ratio to both floors; CPU and memory per process; start-up
            time to the first tick; whether the recording holds every sample
  realtime  `swarm up --clock realtime` at 50 Hz: share of late ticks, sensor -> command
            latency p50 and p99, CPU and resident memory per robot process
  engine    whole commands, side by side: `swarm up --engine inproc` (N = 6 hexagon, 60 s;
            100 robots and 20 obstacles), the README's distributed lockstep command, and a
            peer: Robotarium's simulator stepping a six-robot formation (tools/bench_peer.py,
            installed on first use; else the one-process floor), as ratios, wall and CPU
  hosts     realtime at 50 Hz with robot hosts (`--robots-per-process K`, tools/bench_hosts.py)
            against one process per robot: late ticks, start-up, memory per robot
  micro     one controller step; one world step with N robots and 20 obstacles
  recorder  messages per second the recorder writes, alone and behind Zenoh, none dropped

Every swarm run is bounded (start-up timeout + warm-up + window + a stop grace) and every
process it started is stopped; the results go to a table on stdout and to --json.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

# only what argparse needs at the top: swarm/cli/__init__.py imports this module for every command
from tools import bench_targets  # pure Python, no imports of its own
from tools.bench_targets import dig as _g
from tools.bench_targets import fmt as _f

SECTIONS = ("floor", "engine", "lockstep", "realtime", "hosts", "micro", "recorder")
LOCKSTEP_N = [6, 12, 24, 48, 96]
REALTIME_N = [6, 12, 24, 48, 96, 128]
QUICK_LOCKSTEP_N = [6, 24]
QUICK_REALTIME_N = [6, 24]
DT = 0.02


def machine() -> dict:
    import platform
    import subprocess
    from importlib import metadata
    from pathlib import Path

    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {}
    for dist in ("eclipse-zenoh", "numpy", "msgpack", "mcap"):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist] = None
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, timeout=5, cwd=Path(__file__).parent).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        commit = ""
    import swarm.engine.inproc  # noqa: F401 - the kernel's modules, to say how they run
    from swarm import kernel

    return {"nproc": os.cpu_count(), "cpu": cpu, "python": platform.python_version(),
            "versions": versions, "kernel": platform.release(), "commit": commit,
            "swarm_kernel": kernel.summary(),
            "date": time.strftime("%Y-%m-%d %H:%M:%S"), "loadavg_start": os.getloadavg()[0]}


def _ints(text: str) -> list[int]:
    try:
        out = [int(x) for x in text.replace(",", " ").split()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected robot counts like 6,12,24, got {text!r}") from None
    if not out or min(out) < 1 or max(out) > 500:
        raise argparse.ArgumentTypeError("robot counts between 1 and 500")
    return out


def seconds_arg(positive: bool):
    """An argparse type: seconds, > 0 (`positive`) or >= 0, finite."""
    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
        if not (x > 0 if positive else x >= 0) or x != x or x == float("inf"):
            raise argparse.ArgumentTypeError(f"must be {'> 0' if positive else '>= 0'} s, got {text}")
        return x
    return parse


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of `swarm bench` (swarm/cli/__init__.py) and `python -m tools.bench`."""
    p.add_argument("--quick", action="store_true",
                   help=f"a quick subset: lockstep N {QUICK_LOCKSTEP_N}, realtime N "
                        f"{QUICK_REALTIME_N}, short windows")
    p.add_argument("--sections", type=lambda s: s.replace(",", " ").split(),
                   help=f"comma-separated subset of {','.join(SECTIONS)}")
    p.add_argument("--lockstep-n", type=_ints, metavar="N,N,...",
                   help=f"robot counts for lockstep runs (default {','.join(map(str, LOCKSTEP_N))})")
    p.add_argument("--realtime-n", type=_ints, metavar="N,N,...",
                   help=f"robot counts for realtime runs (default {','.join(map(str, REALTIME_N))})")
    p.add_argument("--hosts-n", type=_ints, metavar="N,N,...",
                   help="robot counts for the hosts section (default 24,48,100; quick 24)")
    p.add_argument("--per-process", type=_ints, metavar="K",
                   help="robots a host process runs in the hosts section (default 25)")
    p.add_argument("--window", type=seconds_arg(True),
                   help="seconds measured per swarm run (default 10, quick 4)")
    p.add_argument("--warmup", type=seconds_arg(False), default=1.0,
                   help="seconds after the first tick before measuring (default 1)")
    p.add_argument("--startup-timeout", type=seconds_arg(True), default=120.0,
                   help="longest wait for a run's first tick (default 120 s)")
    p.add_argument("--no-record", action="store_true", help="lockstep runs without --record")
    p.add_argument("--json", metavar="FILE", default="bench.json",
                   help="where to write the results (default bench.json)")
    return p


def build_parser() -> argparse.ArgumentParser:
    return add_arguments(argparse.ArgumentParser(prog="python -m tools.bench",
                                                 description=__doc__.splitlines()[0]))


# --- sections ------------------------------------------------------------------------------

def floor_section(ns: list[int], quick: bool) -> dict:
    import subprocess

    from tools.bench_floor import round_trip, single_process
    from tools.bench_swarm import free_port, stop

    ep = f"tcp/127.0.0.1:{free_port()}"
    router = subprocess.Popen([sys.executable, "-m", "swarm.bus", "--listen", ep],
                              stdout=subprocess.PIPE, text=True)
    try:
        router.stdout.readline()
        rtt = round_trip(ep, count=500 if quick else 3000)
    finally:
        stop(router, 10.0)
    single = {str(n): single_process(n, ticks=150 if quick else 500, budget_s=3 if quick else 10)
              for n in ns}
    return {"round_trip": rtt, "single_process": single}


def engine_section(quick: bool) -> dict:
    """Whole commands, start-up included, as a user runs them; each peer the same way."""
    import tempfile
    from pathlib import Path

    from swarm import scenario as sc
    from tools import bench_peer
    from tools.bench_floor import single_process

    dur = "10" if quick else "60"
    common = ["--clock", "lockstep", "--seed", "1", "--quiet"]
    hexagon = ["--n", "6", "--formation", "hexagon", "--duration", dur, *common]
    runs = {"inproc_hexagon": [*hexagon, "--engine", "inproc"],
            "inproc_wedge20": ["--n", "20", "--formation", "wedge", "--duration",
                               "4" if quick else "20", *common, "--engine", "inproc"],
            "inproc_100_obstacles": ["--scenario", str(sc.SHIPPED / "bench-100-obstacles.toml"),
                                     "--engine", "inproc", "--quiet"]
            + (["--duration", "2"] if quick else []),
            "inproc_1000": ["--n", "1000", "--formation", "wedge", "--duration",
                            "1" if quick else "4", *common, "--engine", "inproc"]}
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        runs["distributed_readme"] = [*hexagon, "--record", str(Path(tmp) / "run.mcap")]
        # the same 100 robots with the kernel as plain Python (what it gives where no C
        # compiler was at install; the kernel's two forms run the same numbers)
        runs["inproc_100_obstacles_plain"] = runs["inproc_100_obstacles"]
        for name, argv in runs.items():
            print(f"  engine {name} ...", file=sys.stderr, flush=True)
            env = {**os.environ, "SWARM_PURE_PYTHON": "1" if name.endswith("_plain") else ""}
            done, wall, cpu = bench_peer.timed([sys.executable, "-m", "swarm.cli", "up", *argv],
                                               env)
            ticks, running = _closing(done.stderr)
            out[name] = ({"error": (done.stderr.strip().splitlines() or ["failed"])[-1]}
                         if done.returncode != 0 or not ticks else
                         {"ticks": ticks, "wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
                          "ticks_per_s": round(ticks / wall, 1),
                          "ticks_per_cpu_s": round(ticks / cpu, 1),
                          "running_ticks_per_s": running})
    for key, n, steps in (("peer", 6, 600 if quick else 3000),
                          ("peer_20", 20, 200 if quick else 1000)):
        print(f"  engine {key} (Robotarium, N = {n}) ...", file=sys.stderr, flush=True)
        try:
            out[key] = {"name": f"Robotarium formation loop, N = {n}",
                        **bench_peer.run(steps, n)}
        except (RuntimeError, OSError) as e:
            out[key] = {"name": "one-process floor (Robotarium not available: " + str(e) + ")",
                        **single_process(n, ticks=150 if quick else 500,
                                         budget_s=3 if quick else 10)}
    for ours, peer, suffix in (("inproc_hexagon", "peer", ""), ("inproc_wedge20", "peer_20", "_20")):
        mine, theirs = out.get(ours, {}), out[peer]
        if "ticks_per_s" in mine and theirs.get("steps_per_s"):
            out["ratio_wall" + suffix] = round(mine["ticks_per_s"] / theirs["steps_per_s"], 2)
            out["ratio_cpu" + suffix] = round(mine["ticks_per_cpu_s"] / theirs["steps_per_cpu_s"], 2)
    return out


def _closing(stderr: str) -> tuple[int | None, float | None]:
    """(ticks, ticks/s while running) of `swarm up`'s closing line ("swarm up: 3000 ticks,
    60.0 s simulated in 0.616 s: 4868.4 ticks/s (..."); None for what it does not say."""
    for line in stderr.splitlines():
        if line.startswith("swarm up: ") and " ticks, " in line:
            head, found, _ = line.partition(" ticks/s")
            try:
                ticks = int(line.split()[2])
            except ValueError:
                return None, None
            try:
                return ticks, float(head.rsplit(" ", 1)[1]) if found else None
            except ValueError:
                return ticks, None
    return None, None


def swarm_section(clock: str, ns: list[int], args) -> dict:
    from tools.bench_swarm import run

    out = {}
    for n in ns:
        print(f"  {clock} N={n} ...", file=sys.stderr, flush=True)
        out[str(n)] = run(n, clock, args.window, warmup=args.warmup,
                          startup_timeout=args.startup_timeout,
                          record=(clock == "lockstep" and not args.no_record))
    return out


def micro_section(quick: bool) -> dict:
    import numpy as np

    from swarm.bodies import body
    from tools import bench_controller, bench_world

    ctl = {}
    for name, inputs in bench_controller.CASES.items():
        ctl[name] = {"step_us": round(bench_controller.per_step_us(inputs, False,
                                                                   n=500 if quick else 3000), 1),
                     "fixed_points_us": round(bench_controller.per_step_us(
                         inputs, True, n=200 if quick else 1000), 1)}
    world = {}
    b, rng, noise = body("paper-sim"), np.random.default_rng(1), np.random.default_rng(2)
    for n in (6, 24, 100):
        ir, uni, con, tick, geo = bench_world.bench(n, b, 20, 50 if quick else 300, rng, noise)
        world[str(n)] = {"step_us": round(tick), "ir_us": round(ir), "unicycle_us": round(uni),
                         "contacts_us": round(con), "geometry_us": round(geo)}
    return {"controller": ctl, "world_step_20_obstacles": world}


def recorder_section(quick: bool) -> dict:
    from tools import bench_recorder

    ticks = 300 if quick else 2000
    return {"in_process": bench_recorder.in_process(6, ticks),
            "over_zenoh": bench_recorder.over_zenoh(6, ticks)}


# --- the README's figures -------------------------------------------------------------------

def readme_rows(res: dict) -> list[str]:
    """The rows of the README's table of figures that a bench run gives (tests/test_bench.py
    checks that the README quotes them as this renders them from its JSON)."""
    lock, real, hosts = res["lockstep"], res["realtime"], res["hosts"]
    rt = {n: r["world"] for n, r in real.items()}
    held = [n for n in sorted(rt, key=int) if rt[n]["late_ticks"] == 0]
    h100 = hosts["100"][str(max(int(k) for k in hosts["100"]))]
    ctl = res["micro"]["controller"].values()
    eng = res["engine"]
    rec = res["recorder"]["over_zenoh"]
    rate = f"{rec['messages_per_s']:,}".replace(",", " ")  # 88 285, as the docs write numbers
    return [
        f"| lockstep (this machine: {res['machine']['nproc']} cores; `swarm bench`, "
        f"docs/performance.md) | N = 6: {lock['6']['window_tick_rate']:.0f} ticks/s "
        f"(x{lock['6']['window_tick_rate'] * DT:.1f} real time); N = 24: "
        f"{lock['24']['window_tick_rate']:.0f}; N = 96: {lock['96']['window_tick_rate']:.0f} |",
        f"| realtime at dt = 20 ms | up to N = {held[-1]}, one process per robot: no late tick, "
        f"sensor → command p99 {rt['6']['latency_p99_ms']:.1f} ms (N = 6) to "
        f"{rt[held[-1]]['latency_p99_ms']:.1f} ms (N = {held[-1]}); 100 robots as "
        f"{100 // h100['per_process']} hosts of {h100['per_process']} (`--robots-per-process "
        f"{h100['per_process']}`): {100 * h100['world']['late_ticks'] / h100['world']['ticks']:.2f} "
        f"% late, p99 {h100['world']['latency_p99_ms']:.1f} ms |",
        f"| start-up to the first tick | N = 6: {lock['6']['startup_s']:.1f} s; N = 96: "
        f"{lock['96']['startup_s']:.1f} s; 100 robots in hosts of {h100['per_process']}: "
        f"{h100['startup_s']:.1f} s |",
        f"| one controller step | {min(c['step_us'] for c in ctl):.0f}-"
        f"{max(c['step_us'] for c in ctl):.0f} µs; {min(c['fixed_points_us'] for c in ctl):.0f}-"
        f"{max(c['fixed_points_us'] for c in ctl):.0f} µs with the fixed-point search (done "
        f"every 5th cycle) |",
        f"| world step, 100 robots, 20 obstacles | "
        f"{res['micro']['world_step_20_obstacles']['100']['step_us'] / 1000:.2f} ms |",
        f"| recorder | {rate} messages/s behind Zenoh, {rec['dropped']} dropped |",
        f"| the same run, `--engine inproc` | {eng['inproc_hexagon']['wall_s']:.1f} s whole "
        f"({eng['inproc_hexagon']['ticks_per_s']:.0f} ticks/s), {eng['ratio_wall']:.2f} times the "
        f"steps a second of Robotarium's simulator stepping its formation example (`swarm bench "
        f"--sections engine`) |",
    ]


# --- the table -----------------------------------------------------------------------------

def table(res: dict) -> str:
    lines = []
    mc = res["machine"]
    lines.append(f"machine: {mc['nproc']} x {mc['cpu']}, Python {mc['python']}, zenoh "
                 f"{mc['versions'].get('eclipse-zenoh')}, load {mc['loadavg_start']:.1f} at start"
                 + (f", kernel {mc['swarm_kernel']}" if mc.get("swarm_kernel") else ""))
    fl = res.get("floor", {})
    rtt = fl.get("round_trip")
    if rtt:
        lines.append(f"floor: round trip p50 {rtt['p50_us']} us (p99 {rtt['p99_us']} us) -> at most "
                     f"{rtt['ticks_per_s_bound']:.0f} ticks/s")
    eng = res.get("engine")
    if eng:
        lines.append("")
        lines.append("engine (whole commands)        ticks   wall s   ticks/s   CPU s  ticks/CPU s")
        for name in ("inproc_hexagon", "inproc_wedge20", "inproc_100_obstacles",
                     "inproc_100_obstacles_plain", "inproc_1000", "distributed_readme"):
            if name not in eng:  # a JSON from before it was measured
                continue
            r = eng[name]
            lines.append(f"  {name:<27}" + (f" ERROR {r['error']}" if "error" in r else
                         f" {r.get('ticks', '-'):>6} {_f(r.get('wall_s')):>8} {_f(r.get('ticks_per_s')):>9} "
                         f"{_f(r.get('cpu_s')):>7} {_f(r.get('ticks_per_cpu_s')):>12}"))
        for key, suffix, n in (("peer", "", 6), ("peer_20", "_20", 20)):
            if key not in eng:
                continue
            peer = eng[key]
            rate = peer.get("steps_per_s") or peer.get("ticks_per_s")
            lines.append(f"  peer: {peer.get('name')}: {_f(rate)} steps/s"
                         + (f", {_f(peer['steps_per_cpu_s'])} per CPU s"
                            if peer.get("steps_per_cpu_s") else ""))
            if "ratio_wall" + suffix in eng:
                lines.append(f"  inproc N = {n} against the peer: x{eng['ratio_wall' + suffix]} by "
                             f"wall time, x{eng['ratio_cpu' + suffix]} by CPU time")
        big = eng.get("inproc_1000", {})
        if big.get("running_ticks_per_s"):
            lines.append(f"  inproc 1000 robots while running: {big['running_ticks_per_s']} ticks/s")
    if "lockstep" in res:
        lines.append("")
        lines.append("lockstep   N  ticks/s   RTF  1-proc ticks/s  ratio  vs RTT  start s  "
                     "CPU ms/tick: robot world sup router all  robot RSS MB  recorded")
        for n, r in res["lockstep"].items():
            rate = r.get("window_tick_rate") or _g(r, "world", "tick_rate")
            single = _g(fl, "single_process", n, "ticks_per_s")
            pr = r.get("processes", {})
            rec = r.get("recording", {})
            lines.append(
                f"        {n:>4} {_f(rate):>8} {_f(rate and rate * DT):>5} {_f(single):>15} "
                f"{_f(rate and single and rate / single, '{:.2f}'):>6} "
                f"{_f(rate and rtt and rate / rtt['ticks_per_s_bound'], '{:.2f}'):>7} "
                f"{_f(r.get('startup_s')):>8}             "
                + " ".join(_f(_g(pr, role, "cpu_ms_per_tick"), "{:.2f}").rjust(w)
                           for role, w in (("robot", 5), ("world", 5), ("supervisor", 4),
                                           ("router", 6), ("total", 5)))
                + f" {_f(_g(pr, 'robot', 'rss_mb_mean')):>13}  "
                f"{'-' if not rec else ('all' if rec['complete'] else 'MISSING')}"
                + (f"  ERROR {r['error']}" if r.get("error") else ""))
    if "realtime" in res:
        lines.append("")
        lines.append("realtime   N  ticks  late %  lat p50 ms  lat p99 ms  robot CPU%  robot RSS MB  "
                     "robot PSS MB  world CPU%  sup CPU%")
        for n, r in res["realtime"].items():
            w = r.get("world", {})
            pr = r.get("processes", {})
            ticks, late = w.get("ticks"), w.get("late_ticks")
            lines.append(
                f"        {n:>4} {_f(ticks, '{}'):>6} "
                f"{_f(ticks and late is not None and 100 * late / ticks, '{:.2f}'):>7} "
                f"{_f(w.get('latency_p50_ms'), '{:.2f}'):>11} {_f(w.get('latency_p99_ms'), '{:.2f}'):>11} "
                f"{_f(_g(pr, 'robot', 'cpu_pct_mean')):>11} {_f(_g(pr, 'robot', 'rss_mb_mean')):>13} "
                f"{_f(_g(pr, 'robot', 'pss_mb_mean')):>13} {_f(_g(pr, 'world', 'cpu_pct_mean')):>11} "
                f"{_f(_g(pr, 'supervisor', 'cpu_pct_mean')):>9}"
                + (f"  ERROR {r['error']}" if r.get("error") else ""))
    if "micro" in res:
        lines.append("")
        for name, c in res["micro"]["controller"].items():
            lines.append(f"controller step, {name}: {c['step_us']} us; with fixed points "
                         f"{c['fixed_points_us']} us")
        for n, w in res["micro"]["world_step_20_obstacles"].items():
            lines.append(f"world step, {n} robots, 20 obstacles: {w['step_us'] / 1000:.2f} ms "
                         f"(IR {w['ir_us']} us, contacts {w['contacts_us']} us)")
    if "recorder" in res:
        ip, oz = res["recorder"]["in_process"], res["recorder"]["over_zenoh"]
        lines.append("")
        lines.append(f"recorder alone: {ip['messages_per_s']} messages/s ({ip['us_per_message']} us "
                     f"each); behind Zenoh: {oz['messages_per_s']} messages/s, "
                     f"{oz['recorded']}/{oz['sent']} recorded ({oz['dropped']} dropped)")
    for section, why in res.get("errors", {}).items():
        lines.append(f"{section}: FAILED {why}")
    if "hosts" in res:
        from tools.bench_hosts import table_lines

        lines += table_lines(res["hosts"])
    lines += ["", *bench_targets.lines(res)]
    return "\n".join(lines)


# what the bench's processes import, compiled once before anything is timed
WARM_IMPORTS = ("numpy, zenoh, msgspec, msgpack, mcap.reader, swarm.cli.__main__, agents.robot, "
                "agents.host, world.world, swarm.supervisor.supervisor, swarm.engine.inproc, "
                "swarm.recording, swarm.cli.router")


class CachedBytecode:
    """While the bench runs, every process it starts reads compiled modules, as a user's
    Python does (it writes them beside the sources, and pip compiles an installed package's
    at install): an environment with PYTHONDONTWRITEBYTECODE set had each `swarm` process
    compile the swarm's sources anew at every start, while the peer's, installed by pip,
    came compiled. Modules compile into a folder of the bench's own (PYTHONPYCACHEPREFIX,
    unless one is set), warmed up once before anything is timed; the environment is put
    back after."""

    def __enter__(self):
        import subprocess
        import tempfile

        self.saved = {k: os.environ.get(k) for k in ("PYTHONDONTWRITEBYTECODE",
                                                      "PYTHONPYCACHEPREFIX")}
        self.folder = None
        os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
        if not os.environ.get("PYTHONPYCACHEPREFIX"):
            self.folder = tempfile.mkdtemp(prefix="swarm-bench-pyc-")
            os.environ["PYTHONPYCACHEPREFIX"] = self.folder
        subprocess.run([sys.executable, "-c", f"import {WARM_IMPORTS}"], capture_output=True,
                       timeout=300)
        return os.environ["PYTHONPYCACHEPREFIX"]

    def __exit__(self, *exc):
        import shutil

        for k, v in self.saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        if self.folder:
            shutil.rmtree(self.folder, ignore_errors=True)
        return False


def main(args: argparse.Namespace) -> int:
    with CachedBytecode():
        return _main(args)


def _main(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    quick = args.quick
    sections = args.sections or list(SECTIONS)
    unknown = set(sections) - set(SECTIONS)
    if unknown:
        from swarm.errors import InputError

        raise InputError(f"--sections: unknown section {sorted(unknown)[0]!r} "
                         f"(choose from {', '.join(SECTIONS)})")
    args.window = args.window or (4.0 if quick else 10.0)
    lock_n = args.lockstep_n or (QUICK_LOCKSTEP_N if quick else LOCKSTEP_N)
    real_n = args.realtime_n or (QUICK_REALTIME_N if quick else REALTIME_N)
    res: dict = {"machine": {**machine(), "bytecode": "compiled once, then cached"}, "options": {
        "quick": quick, "window_s": args.window, "warmup_s": args.warmup, "dt": DT,
        "lockstep_n": lock_n, "realtime_n": real_n, "record": not args.no_record}}
    t0 = time.monotonic()
    for section in SECTIONS:
        if section not in sections:
            continue
        print(f"bench: {section} ...", file=sys.stderr, flush=True)
        try:
            if section == "floor":
                res["floor"] = floor_section(lock_n, quick)
            elif section == "engine":
                res["engine"] = engine_section(quick)
            elif section == "lockstep":
                res["lockstep"] = swarm_section("lockstep", lock_n, args)
            elif section == "realtime":
                res["realtime"] = swarm_section("realtime", real_n, args)
            elif section == "hosts":
                from tools import bench_hosts

                hosts_n = args.hosts_n or (bench_hosts.QUICK_HOSTS_N if quick else
                                           bench_hosts.HOSTS_N)
                k = args.per_process[0] if args.per_process else bench_hosts.PER_PROCESS
                res["hosts"] = bench_hosts.section(hosts_n, k, args)
            elif section == "micro":
                res["micro"] = micro_section(quick)
            elif section == "recorder":
                res["recorder"] = recorder_section(quick)
        except Exception as e:  # noqa: BLE001 - one failed section must not lose the others
            res.setdefault("errors", {})[section] = f"{type(e).__name__}: {e}"
            print(f"bench: {section} failed: {type(e).__name__}: {e}", file=sys.stderr)
    res["machine"]["loadavg_end"] = os.getloadavg()[0]
    res["wall_s"] = round(time.monotonic() - t0, 1)
    res["targets"] = bench_targets.evaluate(res)
    Path(args.json).write_text(json.dumps(res, indent=2) + "\n")
    print(table(res))
    print(f"bench: {res['wall_s']} s; results in {args.json}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(build_parser().parse_args()))
