"""A run as a user spreads it over hosts, here as separate commands on one host: `swarm router`,
`swarm up --connect --no-robots`, two `swarm robots`. A lockstep run so split records the very
truth of one `swarm up`. The commands' own behaviour too: exit 2 naming a busy endpoint or a
bad id, the router reporting who joins and leaves. tests/test_hosts.py runs the same split on
network namespaces."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import pytest

from tests.helpers import ROOT, find_free_port
from tests.helpers.runs import RUN, SWARM, single_run, split_run

pytestmark = [pytest.mark.e2e]


def test_split_over_commands_records_the_truth_of_one_swarm_up(spawn, tmp_path):
    ep = f"tcp/127.0.0.1:{find_free_port()}"
    (n, digest), router, procs = split_run(spawn, tmp_path, ep, ep)
    assert n > 100
    assert (n, digest) == single_run(tmp_path)
    up_err = "\n".join(procs["up"].err)
    assert "waiting for robots" in up_err and "all 6 robots here" in up_err
    assert any("the run is over; robots 1-3 stopped" in line for line in procs["robots 1-3"].err)
    router.proc.terminate()
    assert router.wait(20) == 0
    joined = "\n".join(router.err)
    for who in ("world", "supervisor", *(f"robot {i}" for i in range(1, 7))):
        assert f"{who} joined" in joined and f"{who} left" in joined, joined


def test_split_on_a_secured_router_records_the_same_truth(spawn, tmp_path):
    ep = f"tcp/127.0.0.1:{find_free_port()}"
    creds = tmp_path / "creds"
    (n, digest), router, _ = split_run(spawn, tmp_path, ep, ep,
                                       secure=["--secure-dir", str(creds)])
    assert sorted(p.name for p in creds.iterdir()) == sorted(
        ["users.txt", "acl.json", "world.cred", "supervisor.cred", "monitor.cred",
         "control.cred", *(f"robot-{i}.cred" for i in range(1, 7))])
    assert (n, digest) == single_run(tmp_path)
    # no login, no run: a process without credentials is refused
    r = subprocess.run([*SWARM, "status", "--connect", ep], cwd=ROOT, capture_output=True,
                       text=True, timeout=30)
    assert r.returncode != 0


def test_router_refuses_a_busy_or_bad_endpoint_naming_it(router):
    for ep, why in ((router, "address in use"), ("tcp/127.0.0.1", "tcp/127.0.0.1"),
                    ("tcp/192.0.2.1:7447", "no such address")):
        r = subprocess.run([*SWARM, "router", "--listen", ep], cwd=ROOT, capture_output=True,
                           text=True, timeout=30)
        assert r.returncode == 2 and ep in r.stderr and why in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1


def test_robots_refuses_ids_it_cannot_run(router):
    for ids, named in (("1-3,9", "9"), ("2-x", "'2-x'"), ("0", "'0'"), ("4-2", "'4-2'")):
        r = subprocess.run([*SWARM, "robots", "--ids", ids, *RUN, "--connect", router],
                           cwd=ROOT, capture_output=True, text=True, timeout=30)
        assert r.returncode == 2 and "--ids" in r.stderr and named in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1


def test_robots_end_all_on_sigterm_and_name_the_dead(spawn, router):
    robots = spawn([*SWARM, "robots", "--ids", "1-2", *RUN, "--connect", router])
    # no world ever comes: the robots wait for it until stopped
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not any("2/2 running" in e for e in robots.err):
        time.sleep(0.2)
    pids = subprocess.run(["pgrep", "-P", str(robots.pid)], capture_output=True,
                          text=True).stdout.split()
    assert len(pids) == 2, robots.err[-5:]
    subprocess.run(["kill", "-9", pids[0]], check=True)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and not any("died (killed by SIGKILL)" in e
                                                   for e in robots.err):
        time.sleep(0.2)
    robots.proc.terminate()
    assert robots.wait(30) == 1  # a robot died during the run
    assert any("died (killed by SIGKILL)" in e for e in robots.err), robots.err[-5:]
    assert subprocess.run(["pgrep", "-P", str(robots.pid)], capture_output=True).stdout == b""
    for pid in pids:
        assert not Path(f"/proc/{pid}").exists() or "Z" in Path(f"/proc/{pid}/stat").read_text()


def test_no_robots_needs_connect():
    r = subprocess.run([*SWARM, "up", "--no-robots", *RUN], cwd=ROOT, capture_output=True,
                       text=True, timeout=30)
    assert r.returncode == 2 and "--no-robots" in r.stderr and "--connect" in r.stderr
