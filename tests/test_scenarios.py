"""The shipped scenarios: every file loads, `swarm reproduce --quick` runs a short version
of each experiment end to end (real processes), plots it and reports it, and the full run of
one known experiment gets the verdicts it is known to get."""

from __future__ import annotations

import subprocess
import sys

import pytest

from swarm import scenario as sc
from tests.helpers import ROOT
from tools.reproduce import EXPERIMENTS

SCEN = ROOT / "scenarios"


@pytest.mark.parametrize("path", sorted(SCEN.glob("*.toml")), ids=lambda p: p.stem)
def test_scenario_loads_and_names_its_figure(path):
    """Each scenario says in its first line what it is: the paper's figure or section it
    reproduces, a radio case, or a benchmark."""
    s = sc.load(path)
    assert s.robots and s.duration
    first = path.read_text().splitlines()[0]
    assert first.startswith("#") and any(w in first for w in ("Fig", "Sect", "radio", "benchmark"))


def test_every_experiment_has_a_scenario():
    for e in EXPERIMENTS:
        assert (SCEN / f"{e.name}.toml").is_file(), e.name


@pytest.mark.e2e
@pytest.mark.timeout(900)
def test_reproduce_quick_runs_every_experiment(tmp_path):
    r = subprocess.run([sys.executable, "-m", "swarm.cli", "reproduce", "--quick", "--out",
                        str(tmp_path)], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    report = (tmp_path / "REPORT.md").read_text()
    for e in EXPERIMENTS:
        assert f"| {e.name} |" in report
        assert (tmp_path / f"{e.name}-seed{e.seeds[0]}.mcap").stat().st_size > 0
        assert list((tmp_path / "figures" / e.name).glob("*.png")), e.name


@pytest.mark.e2e
@pytest.mark.timeout(300)
def test_reproduce_gives_a_known_experiment_its_verdicts(tmp_path):
    """short-hop, seed 1 (S_hex1 from a line start, 60 s, in one process): the team forms
    (at 13.7 s, and stays formed to the end: "formed" means the same whether or not it must
    hold) and no robot touches another, so both its checks and its summary say match. A
    controller that does not hold the formation makes them differ."""
    r = subprocess.run([sys.executable, "-m", "swarm.cli", "reproduce", "--only", "short-hop",
                        "--seeds", "1", "--jobs", "1", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = [[c.strip() for c in line.strip("|").split("|")]
            for line in (tmp_path / "REPORT.md").read_text().splitlines()
            if line.startswith("| short-hop |")]
    # the summary: | experiment | claim | seeds | all checks pass | formed | p50 / p90 |
    # verdict |, then a row a check: | experiment | paper | claim | check | seed | measured |
    # verdict |
    summary, *rest = rows
    checks = {x[3]: x for x in rest}
    print(summary, checks, sep="\n")
    assert sorted(checks) == ["formed_end", "no_collision"], rows
    assert summary[2:] == ["1", "1 of 1", "1 of 1", "13.7 s / 13.7 s", "match"], summary
    assert checks["formed_end"][-1] == "match"
    assert checks["formed_end"][-2].startswith("over the last 10 s good "), checks
    assert checks["no_collision"][-1] == "match" and checks["no_collision"][-2].startswith(
        "0 collisions")
