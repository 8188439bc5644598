"""docs/reliability.md quotes the chaos soak: its figures and table must be the ones its JSON
(docs/chaos/soak.json, `python -m tools.chaos_report OUT docs/chaos/soak.json FIG` from a
`swarm chaos` run) renders, and the soak must meet what the page promises of it."""

from __future__ import annotations

import json
import re

from tests.helpers import ROOT
from tools import chaos_report

PAGE = ROOT / "docs" / "reliability.md"
BLOCK = re.compile(r"<!-- chaos: (\S+) -->\n(.*?)<!-- /chaos -->", re.S)


def test_the_quoted_soak_is_its_json():
    found = BLOCK.findall(PAGE.read_text())
    assert found, "docs/reliability.md quotes no chaos soak"
    for name, text in found:
        rep = json.loads((ROOT / "docs" / "chaos" / name).read_text())
        quoted = [ln for ln in text.strip().splitlines()]
        assert quoted == chaos_report.docs_block(rep), f"docs/reliability.md's soak {name} differs"


def test_the_soak_meets_its_acceptance():
    """Half an hour at one fault every 10 s, every kind at least 10 times: every fault
    detected and recovered from, recovery p99 under 10 s, the recording complete but for
    the stretches the report names and explains, no process left behind."""
    rep = json.loads((ROOT / "docs" / "chaos" / "soak.json").read_text())
    assert rep["duration_s"] >= 1800 and rep["faults_applied"] >= 170
    assert not rep["skipped_kinds"] and all(v["faults"] >= 10 for v in rep["kinds"].values())
    assert rep["detected"] == rep["recovered"] == rep["faults_applied"]
    assert rep["recovery_p99_s"] < 10.0
    assert rep["recording"]["unexplained"] == [] and rep["leftover_processes"] == []
    assert rep["ok"]
    assert (ROOT / "docs" / "figures" / "chaos-soak.png").exists()
