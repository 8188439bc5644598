"""The tables a page quotes, rendered from the JSON that produced them.

A page marks each quoted table `<!-- KIND: FILE.json -->` ... `<!-- /KIND -->`; this module
renders every such block afresh from its JSON, so that `python -m tools.doc_blocks
docs/reproduction.md` brings a page up to date after a new run, and a test can say that a
page and its JSON agree (tests/test_doc_blocks.py).
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import Callable

from tools import drift, gauntlet, reproduce

DOCS = Path(__file__).resolve().parent.parent / "docs"


def _with_command(lines: Callable[[dict], list[str]]) -> Callable[[dict], list[str]]:
    return lambda doc: [f"`{doc['command']}`", "", *lines(doc)]


# kind -> (folder of its JSON files, renderer)
KINDS: dict[str, tuple[Path, Callable[[dict], list[str]]]] = {
    "reproduce": (DOCS / "reproduction", _with_command(reproduce.summary)),
    "gauntlet": (DOCS / "gauntlet", _with_command(gauntlet.table)),
    "gauntlet-sizes": (DOCS / "gauntlet", gauntlet.sizes_table),
    "drift": (DOCS / "gauntlet", _with_command(drift.table)),
}
BLOCK = re.compile(r"<!-- (?P<kind>[a-z-]+): (?P<file>\S+) -->\n(?P<body>.*?)<!-- /(?P=kind) -->",
                   re.S)


def blocks(text: str) -> list[tuple[str, str, str]]:
    """(kind, JSON file name, body) of every block a page's text quotes."""
    return [(m["kind"], m["file"], m["body"]) for m in BLOCK.finditer(text)
            if m["kind"] in KINDS]


def rendered(kind: str, name: str) -> str:
    folder, render = KINDS[kind]
    return "\n".join(render(json.loads((folder / name).read_text()))) + "\n"


def refresh(text: str) -> str:
    """The page's text with every block rendered afresh."""
    def one(m: re.Match) -> str:
        if m["kind"] not in KINDS:
            return m[0]
        return (f"<!-- {m['kind']}: {m['file']} -->\n{rendered(m['kind'], m['file'])}"
                f"<!-- /{m['kind']} -->")
    return BLOCK.sub(one, text)


def main() -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.doc_blocks", description=__doc__)
    ap.add_argument("pages", nargs="+", type=Path, help="Markdown pages to bring up to date")
    for page in ap.parse_args().pages:
        text = page.read_text()
        new = refresh(text)
        print(f"{page}: {'updated' if new != text else 'up to date'} "
              f"({len(blocks(text))} blocks)")
        page.write_text(new)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
