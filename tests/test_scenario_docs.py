"""docs/scenarios.md is the whole scenario format: every field the loader knows appears in it
(in backticks), and every TOML example in it loads.

The sets of fields come from the code, so a field added to the loader without a line in the
doc fails here: the top-level keys (`scenario._TOP`), the keys of each start layout
(`scenario._LAYOUT_KEYS`), the obstacle kinds and their fields (`shapes.KINDS`,
`shapes.FIELDS`), the event actions (`scenario._ACTIONS`, plus `t` and `team`, which
`_event` reads beside them), the behaviour parameters (`dataclasses.fields(Params)`), and the
radio, vision and tracker keys and the arena's (the fields of `scenario.Radio`, `Vision` and
`Tracker`; the arena's are read from `_arena`'s `_Reader` by running it on an empty table,
whose error lists the known keys).
"""

from __future__ import annotations

import dataclasses
import re
import tomllib

import pytest

from swarm import formation as fm
from swarm import scenario as sc
from swarm import shapes
from swarm.params import Params
from tests.helpers import ROOT

DOC = ROOT / "docs" / "scenarios.md"
TEXT = DOC.read_text()

# what a fragment (a block after `<!-- fragment -->`) is combined with: six robots 1 m apart
# on a line across x = 0, driving east; the fragments keep clear of them
MINIMAL = """duration = 60.0

[[team]]
formation = "hexagon"
robots = [1, 2, 3, 4, 5, 6]
target = [30.0, 0.0]
start = { layout = "line", spacing = 1.0, order = "slots" }
"""

_BLOCK = re.compile(r"(?:<!-- (?P<mark>[a-z ]+) -->\n)?```toml\n(?P<body>.*?)```", re.S)


def blocks() -> list[tuple[str, str]]:
    """(mark, text) of each ```toml block, mark "" when unmarked."""
    return [(m["mark"] or "", m["body"]) for m in _BLOCK.finditer(TEXT)]


def arena_keys() -> set[str]:
    with pytest.raises(sc.ScenarioError) as e:
        sc._arena({"?": 0})
    known = re.search(r"\(known: (.*)\)", str(e.value))
    assert known, str(e.value)
    return set(known[1].split(", "))


def documented(name: str) -> bool:
    return f"`{name}`" in TEXT


def test_every_field_the_loader_knows_is_documented():
    want = {
        "top level": set(sc._TOP),
        "start layouts": set(sc._LAYOUT_KEYS) | {"layout"},
        "start keys": set().union(*sc._LAYOUT_KEYS.values()),
        "obstacle kinds": set(shapes.KINDS),
        "obstacle fields": {f for k in shapes.KINDS for f in shapes.FIELDS[k]},
        "event": {"t", "team", *sc._ACTIONS},
        "radio": {f.name for f in dataclasses.fields(sc.Radio)},
        "vision": {f.name for f in dataclasses.fields(sc.Vision)},
        "tracker": {f.name for f in dataclasses.fields(sc.Tracker)},
        "arena": arena_keys(),
        "params": {f.name for f in dataclasses.fields(Params)},
        "team": {"formation", "robots", "target", "start", "scale"},
        "presets": set(fm.PRESETS),
        "generators": {f"{g}-N" for g in fm.GENERATORS},
    }
    missing = {what: sorted(n for n in names if not documented(n))
               for what, names in want.items()}
    assert not any(missing.values()), f"not in docs/scenarios.md: {missing}"


def test_team_keys_are_the_loaders():
    """The team keys above are a hand list (`_team` builds its _Reader inline): a key the
    loader refuses is not one it knows, and each listed key is accepted."""
    with pytest.raises(sc.ScenarioError) as e:
        sc._team({"?": 0}, 1)
    known = set(re.search(r"\(known: (.*)\)", str(e.value))[1].split(", "))
    assert known == {"formation", "robots", "target", "start", "scale"}


def test_the_doc_has_examples():
    kinds = [m for m, _ in blocks()]
    assert kinds.count("") >= 5 and kinds.count("fragment") >= 4 and "formation file" in kinds


@pytest.mark.parametrize("k", range(len(blocks())))
def test_every_example_loads(k, tmp_path):
    mark, body = blocks()[k]
    if mark == "formation file":
        path = tmp_path / "f.toml"
        path.write_text(body)
        fm.load_file(path)
        return
    assert mark in ("", "fragment"), f"unknown mark {mark!r}"
    text = MINIMAL + "\n" + body if mark == "fragment" else body
    path = tmp_path / f"example{k + 1}.toml"
    path.write_text(text)
    sc.load(path)  # raises ScenarioError naming the field
    assert tomllib.loads(text)
