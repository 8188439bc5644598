"""The layout shipped for Foxglove's app names only what a recording carries: every plotted
path's topic is a channel of a real recording and its field is in that channel's schema, and
every panel of the mosaic has a config (the app drops a panel it has no config for)."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest
from mcap.reader import make_reader

from swarm.view import foxglove_layout
from tests.helpers import ROOT

pytestmark = pytest.mark.timeout(120)


def leaves(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    return leaves(node["first"]) + leaves(node["second"])


def paths(lay: dict) -> list[str]:
    out = []
    for cfg in lay["configById"].values():
        out += [p["value"] for p in cfg.get("paths", [])]
        if "xAxisPath" in cfg:
            out.append(cfg["xAxisPath"]["value"])
    return out


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    rec = tmp_path_factory.mktemp("fx") / "run.mcap"
    subprocess.run([sys.executable, "-m", "swarm.cli", "up", "--engine", "inproc", "--n", "3",
                    "--formation", "triangle", "--duration", "2", "--record", str(rec)],
                   check=True, capture_output=True, timeout=100)
    with rec.open("rb") as f:
        s = make_reader(f).get_summary()
    return {c.topic: json.loads(s.schemas[c.schema_id].data) for c in s.channels.values()}


def test_every_path_is_a_channel_field_of_a_recording(tmp_path, recording):
    out = tmp_path / "layout.json"
    done = subprocess.run([sys.executable, "-m", "swarm.cli", "foxglove", "--layout", str(out),
                           "--robots", "3"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    lay = json.loads(out.read_text())
    assert sorted(leaves(lay["layout"])) == sorted(lay["configById"])
    assert lay["configById"][foxglove_layout.ARENA]["topics"] == {"/viz/scene": {"visible": True}}
    seen = paths(lay)
    assert len(seen) == 2 + 1 + 3  # two errors, the time axis, three speeds
    for p in seen:
        topic, field = re.fullmatch(r"(.+?)\.(\w+)(?:\[\d+\])?", p).groups()
        assert topic in recording, f"{p}: no channel {topic} in a recording"
        assert field in recording[topic]["properties"], f"{p}: {field} not in its schema"
    events = lay["configById"][foxglove_layout.EVENTS]["topicPath"]
    assert events in recording


def test_the_shipped_copy_is_the_generated_one():
    shipped = ROOT / "docs" / "foxglove" / "swarm-layout.json"
    assert shipped.read_text() == foxglove_layout.dumps(), \
        "regenerate it: swarm foxglove --layout docs/foxglove/swarm-layout.json"


def test_a_bad_count_is_refused():
    done = subprocess.run([sys.executable, "-m", "swarm.cli", "foxglove", "--layout", "x.json",
                           "--teams", "0"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "--teams" in done.stderr
