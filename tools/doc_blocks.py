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


def _seeds(seeds: list[int]) -> str:
    return (f"{seeds[0]}-{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1))
            else ",".join(map(str, seeds)))


def sweep_rows(doc: dict) -> list[str]:
    """A `swarm sweep` summary.json: its command, then a row per value swept (runs formed and
    held to the end, time to formation p50 / p90 over all runs, collisions)."""
    from tools.sweep import _pct, times_to_formation

    sets = " ".join(f"--set {k}={','.join(_toml(v) for v in vs)}" for k, vs in doc["set"].items())
    out = [f"`swarm sweep --scenario {doc['scenario']} --seeds {_seeds(doc['seeds'])} {sets}`", "",
           "| value | runs | formed and held | time to formation p50 / p90 | runs with a collision |",
           "|---|---|---|---|---|"]
    (key, values), = doc["set"].items()
    for v in values:
        rows = [r for r in doc["runs"] if r[key] == v]
        ttf = times_to_formation(rows)
        p50, p90 = (_pct(ttf, q) for q in (50, 90))
        out.append(f"| {key} = {_toml(v)} | {len(rows)} | {sum(r['formed'] for r in rows)} | "
                   f"{'never' if p50 is None else f'{p50:.1f} s'} / "
                   f"{'never' if p90 is None else f'{p90:.1f} s'} | "
                   f"{sum(1 for r in rows if r['collisions'])} |")
    return out


def _toml(v) -> str:
    return str(v).lower() if isinstance(v, bool) else str(v)


# kind -> (folder of its JSON files, renderer)
KINDS: dict[str, tuple[Path, Callable[[dict], list[str]]]] = {
    "reproduce": (DOCS / "reproduction", _with_command(reproduce.summary)),
    "gauntlet": (DOCS / "gauntlet", _with_command(gauntlet.table)),
    "gauntlet-sizes": (DOCS / "gauntlet", gauntlet.sizes_table),
    "drift": (DOCS / "gauntlet", _with_command(drift.table)),
    "sweep": (DOCS / "vision", sweep_rows),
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
