"""The benchmark suite runs in a tiny configuration and writes valid JSON (no timing
assertions), and its single-process floor computes what a lockstep swarm computes."""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys

import pytest

from swarm import scenario as sc
from swarm.recording import samples
from tests.helpers import ROOT
from tools import bench
from tools.bench_floor import trajectory

pytestmark = pytest.mark.e2e


def test_single_process_loop_equals_lockstep_swarm(spawn, free_port, tmp_path):
    rec = tmp_path / "r.mcap"
    child = spawn([sys.executable, "-m", "swarm.cli", "up", "--listen", f"tcp/127.0.0.1:{free_port}",
                   "--quiet", "--n", "3", "--formation", "triangle", "--clock", "lockstep",
                   "--duration", "2", "--seed", "5", "--record", str(rec)])
    assert child.wait(timeout=60) == 0, child.err[-10:]
    swarm_truth = [s.data for s in samples(rec, ["swarm/world/truth"])]
    assert len(swarm_truth) == 100
    scenario = dataclasses.replace(sc.default(3, "triangle", 2.0), clock="lockstep", seed=5)
    assert trajectory(scenario, len(swarm_truth)) == swarm_truth


def test_bench_tiny_run_writes_json(tmp_path):
    out = tmp_path / "bench.json"
    proc = subprocess.run(
        [sys.executable, "-m", "tools.bench", "--quick", "--lockstep-n", "2", "--realtime-n", "2",
         "--window", "1", "--warmup", "0.2", "--startup-timeout", "40", "--json", str(out),
         # all but the engines' whole commands (a minute, and a peer installed from PyPI)
         "--hosts-n", "2", "--per-process", "2",
         "--sections", "floor,lockstep,realtime,hosts,micro,recorder"],
        capture_output=True, text=True, timeout=150)
    assert proc.returncode == 0, proc.stderr[-2000:]
    res = json.loads(out.read_text())
    assert not res.get("errors"), res.get("errors")
    assert res["machine"]["nproc"] >= 1 and res["machine"]["versions"]["eclipse-zenoh"]
    assert res["floor"]["round_trip"]["p50_us"] > 0
    assert res["floor"]["single_process"]["2"]["ticks_per_s"] > 0
    for clock in ("lockstep", "realtime"):
        run = res[clock]["2"]
        assert "error" not in run, run
        assert run["world"]["ticks"] > 0 and run["startup_s"] > 0
        assert run["processes"]["robot"]["count"] == 2
        assert run["processes"]["robot"]["rss_mb_mean"] > 0
        assert "stray_processes_killed" not in run
    assert res["lockstep"]["2"]["recording"]["complete"]
    # the hosts section: one process a robot, then both robots in one host process
    hosts = res["hosts"]["2"]
    assert [hosts[k]["processes"]["robot"]["count"] for k in ("1", "2")] == [2, 1], hosts
    assert all(hosts[k]["world"]["ticks"] > 0 for k in ("1", "2"))
    assert res["micro"]["world_step_20_obstacles"]["100"]["step_us"] > 0
    assert res["recorder"]["over_zenoh"]["dropped"] == 0
    assert "lockstep" in proc.stdout and "realtime" in proc.stdout
    # the summary against the targets: those for N = 6 and 24 are not measured by a run of 2
    # robots, nor the engines' whole commands (section not run); the world step and the
    # memory are
    got = {t["target"].split(":")[0]: t["met"] for t in res["targets"]}
    assert len(got) == 16 and got["lockstep N = 6"] is None and got["lockstep N = 24"] is None
    assert got["inproc N = 6"] is None and got["inproc, 1000 robots"] is None
    assert got["the README's lockstep command, whole"] is None
    assert got["world step, 100 robots and 20 obstacles"] is not None
    assert got["memory"] is not None
    # 2 robots measure no hosted run of 100, but a one-robot process's memory
    assert got["robot hosts, realtime 50 Hz, 100 robots"] is None
    assert got["robot hosts, memory of a one-robot process"] is not None
    assert "targets:" in proc.stdout


@pytest.mark.parametrize("args, named", [(["--window", "-1"], "--window"),
                                         (["--warmup", "x"], "--warmup"),
                                         (["--sections", "floor,bogus"], "--sections")])
def test_bad_options_exit_2_naming_the_option(args, named, tmp_path):
    out = tmp_path / "b.json"
    proc = subprocess.run([sys.executable, "-m", "swarm.cli", "bench", *args, "--json", str(out)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert named in proc.stderr.strip().splitlines()[-1]
    assert not out.exists()


def test_the_performance_page_quotes_its_bench_json():
    """docs/performance.md's table is the one its bench JSON (docs/bench/) renders, so the
    page and its figures cannot drift apart."""
    page = (ROOT / "docs" / "performance.md").read_text()
    found = re.findall(r"<!-- bench: (\S+) -->\n```text\n(.*?)```\n<!-- /bench -->", page, re.S)
    assert found, "docs/performance.md quotes no bench table"
    for name, text in found:
        res = json.loads((ROOT / "docs" / "bench" / name).read_text())
        assert text.rstrip("\n") == bench.table(res), f"the table of {name} differs"
        assert f"swarm bench --json docs/bench/{name}" in page


def test_the_readme_quotes_the_figures_of_the_same_bench_json():
    """README's table of figures: every row a bench run gives is the one `readme_rows`
    renders from the JSON the README names."""
    readme = (ROOT / "README.md").read_text()
    (name,) = re.findall(r"\(docs/bench/(\S+\.json), as", readme)
    res = json.loads((ROOT / "docs" / "bench" / name).read_text())
    for row in bench.readme_rows(res):
        assert row in readme, f"README.md does not quote, as its JSON renders it: {row}"
