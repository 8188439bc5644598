"""docs/reproduction.md quotes the gauntlet's summary tables: each must be the one its JSON
(docs/gauntlet/*.json, written by `swarm gauntlet`) renders, so a page and its figures cannot
drift apart."""

from __future__ import annotations

import json
import re

import pytest

from tests.helpers import ROOT
from tools import drift, gauntlet

PAGE = ROOT / "docs" / "reproduction.md"
BLOCK = re.compile(r"<!-- gauntlet: (\S+) -->\n(.*?)<!-- /gauntlet -->", re.S)


def blocks() -> list[tuple[str, str]]:
    return BLOCK.findall(PAGE.read_text())


def test_the_page_quotes_a_gauntlet():
    assert blocks(), "docs/reproduction.md quotes no gauntlet table"


@pytest.mark.parametrize("name,text", blocks(), ids=[b[0] for b in blocks()])
def test_each_quoted_table_is_its_json(name, text):
    result = json.loads((ROOT / "docs" / "gauntlet" / name).read_text())
    quoted = [ln for ln in text.strip().splitlines() if ln.startswith("|")]
    assert quoted == gauntlet.table(result), f"docs/reproduction.md's table of {name} differs"
    assert f"`{result['command']}`" in text


DRIFT = re.compile(r"<!-- drift: (\S+) -->\n(.*?)<!-- /drift -->", re.S)


def test_the_drift_table_is_its_json():
    """The Khepera drift table (tools/drift.py) is the one its JSON renders."""
    found = DRIFT.findall(PAGE.read_text())
    assert found, "docs/reproduction.md quotes no drift table"
    for name, text in found:
        result = json.loads((ROOT / "docs" / "gauntlet" / name).read_text())
        quoted = [ln for ln in text.strip().splitlines() if ln.startswith("|")]
        assert quoted == drift.table(result), f"docs/reproduction.md's table of {name} differs"
        assert f"`{result['command']}`" in text
