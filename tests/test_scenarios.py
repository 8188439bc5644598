"""The shipped scenarios: every file loads, and `swarm reproduce --quick` runs a short version
of each experiment end to end (real processes), plots it and reports it."""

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
