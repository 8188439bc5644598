"""Every table a page quotes from a JSON (`<!-- KIND: FILE.json -->` blocks: the reproduction
summary, the gauntlet's tables, the drift table) is the one that JSON renders, and the
reproduction page's per-seed detail and its prose figures are the JSON's too, so that a page
and its figures cannot drift apart. `python -m tools.doc_blocks PAGE` brings a page up to
date after a new run."""

from __future__ import annotations

import json
import re

import pytest

from tests.helpers import ROOT
from tools import doc_blocks, reproduce

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
QUOTED = [(p, *b) for p in PAGES for b in doc_blocks.blocks(p.read_text())]
REPRO = ROOT / "docs" / "reproduction.md"
DOC = json.loads((ROOT / "docs" / "reproduction" / "reproduce.json").read_text())


def test_the_reproduction_page_quotes_its_tables():
    kinds = {k for p, k, _, _ in QUOTED if p == REPRO}
    assert kinds == {"reproduce", "gauntlet", "gauntlet-sizes", "drift"}, kinds


@pytest.mark.parametrize("page,kind,name,body", QUOTED,
                         ids=[f"{p.name}:{k}:{n}" for p, k, n, _ in QUOTED])
def test_each_quoted_table_is_its_json(page, kind, name, body):
    assert body == doc_blocks.rendered(kind, name), (
        f"{page.name}: the {kind} table of {name} differs from its JSON; "
        f"python -m tools.doc_blocks {page.relative_to(ROOT)}")


def test_the_per_seed_page_is_the_json():
    page = (ROOT / "docs" / "reproduction" / "checks.md").read_text()
    assert page == reproduce.checks_page(DOC)


def test_every_figure_the_prose_quotes_is_measured():
    """A time, length or share quoted in "What differs, and why" is in the JSON's summary or
    its checks: a prose figure left from an older run fails here."""
    text = REPRO.read_text()
    prose = text[text.index("### What differs, and why"):text.index("## The gauntlet")]
    measured = "\n".join(reproduce.summary(DOC)) + reproduce.checks_page(DOC)
    figures = re.findall(r"(?<![\d.])-?\d+\.\d+ (?:m|s)\b", prose)
    assert len(figures) > 10, figures
    for a, b, unit in re.findall(r"(\d+\.\d+)-(\d+\.\d+) (m|s)\b", prose):  # ranges: both ends
        figures += [f"{a} {unit}", f"{b} {unit}"]
    missing = [f for f in figures if f not in measured]
    assert not missing, f"docs/reproduction.md quotes figures no run measured: {missing}"
