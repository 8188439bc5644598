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
    rep = json.loads((ROOT / "docs" / "chaos" / "soak.json").read_text())
    assert rep["faults_applied"] >= 170 and all(v["faults"] >= 10 for v in rep["kinds"].values())
    assert rep["detected"] == rep["faults_applied"]
    assert (ROOT / "docs" / "figures" / "chaos-soak.png").exists()
