"""Whole runs to compare: one `swarm up`, or the same run split over a router, `swarm up
--no-robots` and two `swarm robots`; each gives its recording's truth (count, digest). And a
lockstep scenario whose leaders change, which must repeat exactly.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from tests.helpers import ROOT, find_free_port
from tools.truth_digest import digest

SCENARIO = str(ROOT / "scenarios" / "hexagon-random.toml")  # lockstep, seed 1, six robots
RUN = ["--scenario", SCENARIO, "--duration", "4"]
SWARM = [sys.executable, "-m", "swarm.cli"]


def truth_digest(path: Path) -> tuple[int, str]:
    d = digest(path)  # the digest docs/multi-host.md and docs/recordings.md quote
    return d["truth_samples"], d["sha256"]


def single_run(tmp_path: Path, run: list[str] = RUN) -> tuple[int, str]:
    rec = tmp_path / "single.mcap"
    r = subprocess.run([*SWARM, "up", "--listen", f"tcp/127.0.0.1:{find_free_port()}", *run,
                        "--record", str(rec), "--quiet"], cwd=ROOT, capture_output=True,
                       text=True, timeout=90)
    assert r.returncode == 0, r.stderr[-2000:]
    return truth_digest(rec)


def split_run(spawn, tmp_path: Path, listen: str, connect: str, ws=(), hosts=((), ()),
              run: list[str] = RUN, secure: list[str] = ()):
    """Router, then world and supervisor (`ws`: a command prefix, e.g. ip netns exec), then
    robots 1-3 and 4-6 (on `hosts`); the recording's (truth count, digest), the commands."""
    rec = tmp_path / "split.mcap"
    clock = ["--clock", run[run.index("--clock") + 1]] if "--clock" in run else []
    made = ["--ids", "1-6"] if secure else []  # the router makes the credentials
    router = spawn([*ws, *SWARM, "router", "--listen", listen, *clock, *secure, *made])
    router.expect("router listening on", timeout=20)
    up = spawn([*ws, *SWARM, "up", "--connect", connect, "--no-robots", *run, "--record",
                str(rec), *secure])
    groups = [spawn([*prefix, *SWARM, "robots", "--ids", ids, *run, "--connect", connect,
                     *secure])
              for ids, prefix in zip(("1-3", "4-6"), hosts, strict=True)]
    procs = {"up": up, "robots 1-3": groups[0], "robots 4-6": groups[1]}
    codes = {name: p.wait(90) for name, p in procs.items()}
    assert codes == {name: 0 for name in procs}, {n: p.err[-5:] for n, p in procs.items()}
    return truth_digest(rec), router, procs


# The leaders change twice (a new S, a kill); tests/test_lockstep_leaders.py and
# tests/test_secure.py run it twice and want the same truth.
LEADERS_SCENARIO = """
duration = 5.0
clock = "lockstep"
seed = 3
assign = "fixed"  # the rows as written: the leaders below are the ones this test names
[[team]]
formation = "wedge"
robots = [1, 2, 3, 4, 5]
target = [20.0, 0.0]
start = { layout = "line", at = [0.0, 0.0], heading = 0.0, spacing = 1.0 }
[[event]]
t = 1.5
formation = "column-5"
team = 1
[[event]]
t = 3.0
kill = 2
"""
