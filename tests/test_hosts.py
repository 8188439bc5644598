"""Several hosts: Linux network namespaces joined by veth links through a bridge.

(1) The world and supervisor in one namespace, each robot in its own, the router outside.
The swarm forms; a robot whose link is cut is declared lost and planned around; it is taken
back when the link returns. (2) The commands of docs/multi-host.md: router, world and
supervisor in one namespace (`swarm router`, `swarm up --connect --no-robots`), robots 1-3
and 4-6 in two others (`swarm robots`): a lockstep run records the truth of one `swarm up`,
and the bytes crossing each robot host's link are counted (the figures of the doc).
Skipped (with the reason) where network namespaces cannot be made."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from swarm import messages as m
from swarm.bus import Bus
from swarm.recording import load
from swarm.topics import Topics
from tests.helpers import wait_for
from tests.helpers.figures import keep
from tests.helpers.recordings import first_held, formed_by_hand
from tests.helpers.runs import RUN, single_run, split_run
from tools import bandwidth

pytestmark = [pytest.mark.e2e, pytest.mark.timing]


def sh(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, check=check, timeout=30)


@pytest.fixture
def hosts():
    """(bridge address, {host: namespace}, link(host, up), wire(host)) for 'ws', 'r1', 'r2',
    'r3' (host k at 10.S.0.1k); wire(host) is (bytes into, bytes out of) its link so far."""
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root")
    tag = uuid.uuid4().hex[:5]
    subnet = 200 + int(tag[:2], 16) % 50
    br, gw = f"swb{tag}", f"10.{subnet}.0.1"
    made_ns, made_links = [], []
    try:
        try:
            sh("ip", "link", "add", br, "type", "bridge")
        except subprocess.CalledProcessError as e:
            pytest.skip(f"cannot make a bridge here: {e.stderr.strip()}")
        made_links.append(br)
        sh("ip", "addr", "add", f"{gw}/24", "dev", br)
        sh("ip", "link", "set", br, "up")
        names = {}
        for k, host in enumerate(["ws", "r1", "r2", "r3"]):
            ns, outer, inner = f"sw{tag}{host}", f"swv{tag}{host}", f"swi{tag}{host}"
            sh("ip", "netns", "add", ns)
            made_ns.append(ns)
            sh("ip", "link", "add", outer, "type", "veth", "peer", "name", inner)
            made_links.append(outer)
            sh("ip", "link", "set", inner, "netns", ns)
            sh("ip", "link", "set", outer, "master", br)
            sh("ip", "link", "set", outer, "up")
            sh("ip", "netns", "exec", ns, "ip", "addr", "add", f"10.{subnet}.0.{10 + k}/24",
               "dev", inner)
            sh("ip", "netns", "exec", ns, "ip", "link", "set", inner, "up")
            sh("ip", "netns", "exec", ns, "ip", "link", "set", "lo", "up")
            names[host] = ns

        def link(host: str, up: bool) -> None:
            sh("ip", "link", "set", f"swv{tag}{host}", "up" if up else "down")

        def wire(host: str) -> tuple[int, int]:
            stats = Path(f"/sys/class/net/swv{tag}{host}/statistics")
            # the outer end's tx is what the host receives
            return int((stats / "tx_bytes").read_text()), int((stats / "rx_bytes").read_text())

        yield gw, names, link, wire
    finally:
        for ns in made_ns:
            sh("ip", "netns", "pids", ns, check=False)
            pids = sh("ip", "netns", "pids", ns, check=False).stdout.split()
            for p in pids:
                sh("kill", "-9", p, check=False)
            sh("ip", "netns", "del", ns, check=False)
        for link_name in made_links:
            sh("ip", "link", "del", link_name, check=False)


def test_swarm_over_namespaces_survives_a_cut_link(hosts, spawn, free_port):
    gw, ns, link, _ = hosts
    ep = f"tcp/{gw}:{free_port}"
    router = spawn([sys.executable, "-m", "swarm.bus", "--listen", ep])
    router.expect("router listening on", timeout=20)
    common = ["--connect", ep, "--n", "3", "--formation", "triangle", "--clock", "realtime",
              "--duration", "120"]

    def in_ns(host, *args):
        return spawn(["ip", "netns", "exec", ns[host], sys.executable, "-m", "swarm.cli", *args])

    procs = {"supervisor": in_ns("ws", "supervisor", *common), "world": in_ns("ws", "world", *common)}
    for i in (1, 2, 3):
        procs[f"robot {i}"] = in_ns(f"r{i}", "robot", "--id", str(i), *common)

    events: list[tuple[str, int | None, float]] = []
    versions: list[m.FormationMsg] = []

    def on_event(key, payload, att):
        e = m.Event.from_wire(payload)
        events.append((e.kind, e.robot, time.monotonic()))

    def on_formation(key, payload, att):
        versions.append(m.FormationMsg.from_wire(payload))

    def status():
        r = subprocess.run([sys.executable, "-m", "swarm.cli", "status", "--json", "--connect", ep],
                           capture_output=True, text=True, timeout=30)
        return json.loads(r.stdout) if r.returncode == 0 else None

    def wait(pred, timeout, what):
        def seen() -> str:  # read on a timeout only: what the run had come to
            logs = {name: p.err[-3:] for name, p in procs.items() if p.err}
            return f"{what}; events {events}; status {status()}; stderr {logs}"
        return wait_for(pred, timeout, seen, every=0.2)

    with Bus(ep) as bus:
        bus.subscribe(Topics().event, on_event)
        bus.subscribe(Topics().formation, on_formation)
        wait(lambda: (s := status()) and all(r["alive"] for r in s["robots"].values()), 60,
             "three robots alive")
        # the triangle forms within some 4 s of the start (lockstep: 0.08 m at 4 s, under
        # 0.02 m from 6 s on): from 8 s on an error under 0.2 m is the formed triangle's
        err = wait(lambda: (s := status()) and s["t"] > 8 and s["formation_error"][0] < 0.2
                   and s["formation_error"][0], 90, "the triangle to form")
        print(f"\nformed across namespaces: error {err:.3f} m")
        t_cut = time.monotonic()
        link("r3", False)
        wait(lambda: any(k == "robot_lost" and r == 3 and t >= t_cut for k, r, t in events), 10,
             "robot 3 declared lost")
        lost = next(t for k, r, t in events if k == "robot_lost" and r == 3 and t >= t_cut)
        print(f"link cut -> robot 3 lost after {(lost - t_cut) * 1e3:.0f} ms (lease 1000 ms)")
        assert lost - t_cut < 1.0 + 0.25 + 1.0  # lease, margin, and slack for a loaded machine
        wait(lambda: versions and 3 not in versions[-1].teams[0]["rows"], 5, "a re-plan without 3")
        t_up = time.monotonic()
        link("r3", True)
        wait(lambda: any(k == "robot_up" and r == 3 and t >= t_up for k, r, t in events), 30,
             "robot 3 back")
        back = next(t for k, r, t in events if k == "robot_up" and r == 3 and t >= t_up)
        print(f"link restored -> robot 3 back after {(back - t_up) * 1e3:.0f} ms")
        wait(lambda: 3 in versions[-1].teams[0]["rows"], 5, "robot 3 fitted back in")
        keep("cut-link", "tests/test_hosts.py -k cut_link", lease_ms=1000,
             lost_after_cut_ms=round((lost - t_cut) * 1e3), back_after_up_ms=round((back - t_up) * 1e3))


def world_stats(line: str) -> dict:
    """`swarm up`'s closing line as numbers: ticks/s, latency p50 and p99 (ms), late ticks."""
    got = re.search(r"([\d.]+) ticks/s; sensor->command latency p50 ([\d.]+) ms, p99 ([\d.]+) "
                    r"ms; late ticks (\d+)", line)
    assert got, line
    return {"ticks_per_s": float(got[1]), "latency_p50_ms": float(got[2]),
            "latency_p99_ms": float(got[3]), "late_ticks": int(got[4])}


def _in(ns: str) -> list[str]:
    return ["ip", "netns", "exec", ns]


@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_split_commands_over_namespaces(hosts, spawn, free_port, tmp_path, clock):
    gw, ns, _, wire = hosts
    # router, world and supervisor on host 'ws' (10.S.0.10), robots on 'r1' and 'r2'
    ws_addr = gw.rsplit(".", 1)[0] + ".10"
    ep = f"tcp/{ws_addr}:{free_port}"
    # SWARM_HOSTS_DURATION=30: longer runs for the figures of docs/multi-host.md
    duration = os.environ.get("SWARM_HOSTS_DURATION", "4" if clock == "lockstep" else "14")
    # realtime: a six-robot wedge from a line start, which forms in about 7.6 s of sim time
    # (lockstep, seeds 1-3: 7.50-7.64 s), so that 14 s can show it formed over the hosts
    shape = [*RUN[:2]] if clock == "lockstep" else ["--n", "6", "--formation", "wedge"]
    run = [*shape, "--clock", clock, "--duration", duration]
    before = {h: wire(h) for h in ("r1", "r2")}
    t0 = time.monotonic()
    (n, digest), _, procs = split_run(spawn, tmp_path, ep, ep, ws=_in(ns["ws"]),
                                      hosts=(_in(ns["r1"]), _in(ns["r2"])), run=run)
    wall = time.monotonic() - t0
    got = {h: [a - b for a, b in zip(wire(h), before[h], strict=True)] for h in before}
    per_robot = [sum(v[0] for v in got.values()) / 6, sum(v[1] for v in got.values()) / 6]
    print(f"\n{clock}: {n} ticks in {wall:.1f} s (the whole run, start-up included); per "
          f"robot on the wire: in {per_robot[0] / n:.0f} B/tick, out {per_robot[1] / n:.0f} "
          f"B/tick (hosts r1, r2: {got})")
    stats = next((e for e in procs["up"].err if "ticks/s;" in e), "no world stats")
    print(stats)
    counted = bandwidth.count(tmp_path / "split.mcap")
    pay = counted["mean_robot"]
    keep(f"split-{clock}", f"tests/test_hosts.py -k 'split and {clock}'", clock=clock,
         duration_s=float(duration), ticks=n, wall_s=round(wall, 1), world=world_stats(stats),
         wire_per_robot_per_tick={"in": round(per_robot[0] / n), "out": round(per_robot[1] / n)},
         bandwidth={k: v for k, v in counted.items() if k != "file"})
    print(f"{clock}: per robot, payloads only: in {pay['in_per_tick']:.0f} B/tick, out "
          f"{pay['out_per_tick']:.0f} B/tick (python -m tools.bandwidth)")
    assert n > 100
    if clock == "lockstep":
        assert (n, digest) == single_run(tmp_path, run)
        return
    # what the split run promises (docs/multi-host.md): every robot of the other hosts joined
    # and was driven by the world, the formation formed, and the run ended as `swarm up`'s
    # does (every process exit 0, checked by split_run; the world's closing report)
    rec = load(tmp_path / "split.mcap")
    up_ids = {e.robot for e in rec.events if e.kind == "robot_up"}
    assert up_ids == set(range(1, 7)), up_ids
    assert set(rec.truth[0].robots) == set(range(1, 7)), rec.truth[0].robots
    assert all(rec.counts.get(f"swarm/robot/{i}/cmd", 0) > 100 for i in range(1, 7)), rec.counts
    formed = first_held(formed_by_hand(rec))
    print(f"realtime over the hosts: formed at {formed} s of {rec.truth[-1].t:.1f} s")
    assert formed is not None, "the wedge did not form over the hosts"
    assert any(e.ends_run() for e in rec.events), "no closing world_stats"
    assert not any(e.kind == "robot_lost" for e, _ in rec.live_events()), "a robot was lost"
