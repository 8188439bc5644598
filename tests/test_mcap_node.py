"""Our MCAP files read by an independent implementation: @mcap/core under node.

tests/node/check.mjs reads each file with the indexed reader and the streaming reader, chunk
CRCs checked, and validates the /viz/* JSON messages with ajv (the scene against the
foxglove.SceneUpdate schema of @foxglove/schemas). The npm packages are installed here on
first use from tests/node/package-lock.json; the tests skip, saying why, only without npm.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from swarm.recording import samples
from swarm.viz_schema import SCHEMAS
from tests.helpers.npm import NODE_DIR, node_check, node_unavailable
from tests.helpers.recordings import synthetic
from tools.recover import recover


def python_counts(path: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    for s in samples(path):
        counts[s.key] = counts.get(s.key, 0) + 1
    return counts


def assert_valid(verdict: dict, path: Path) -> None:
    assert verdict["ok"], verdict.get("error")
    assert verdict["stream"]["footer"] and verdict["stream"]["done"]
    assert verdict["messages"] == verdict["summary_messages"] == verdict["stream"]["messages"]
    assert verdict["topics"] == python_counts(path)
    assert verdict["chunks"] > 0
    assert verdict["viz"]["scene"] > 0 and verdict["viz"]["metrics"] > 0
    assert verdict["viz"]["invalid"] == 0, verdict["viz"]["first_error"]
    assert verdict["scene_schema_matches"] is True


def test_scene_schema_is_the_one_foxglove_ships():
    """swarm/viz_schema.py builds foxglove.SceneUpdate from parts: it must equal the package's."""
    if (why := node_unavailable()) is not None:
        pytest.skip(f"no @foxglove/schemas: {why}")
    r = subprocess.run(["node", "-e", "const s = require('@foxglove/schemas/jsonschema');"
                        "process.stdout.write(JSON.stringify(s.SceneUpdate))"],
                       cwd=NODE_DIR, capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    assert SCHEMAS["/viz/scene"] == ("foxglove.SceneUpdate", json.loads(r.stdout))


def test_synthetic_recording_is_valid_for_mcap_core(tmp_path):
    path = synthetic(tmp_path / "s.mcap")
    (verdict,) = node_check(path)
    assert_valid(verdict, path)
    assert verdict["log_time_ordered"]


def test_swarm_up_recording_is_valid_for_mcap_core(spawn, free_port, tmp_path):
    path = tmp_path / "up.mcap"
    child = spawn([sys.executable, "-m", "swarm.cli", "up", "--n", "3", "--formation", "triangle",
                   "--clock", "lockstep", "--duration", "3", "--seed", "2", "--quiet",
                   "--listen", f"tcp/127.0.0.1:{free_port}", "--record", str(path)])
    assert child.wait(timeout=90) == 0, child.err[-10:]
    (verdict,) = node_check(path)
    assert_valid(verdict, path)
    assert verdict["topics"]["swarm/world/truth"] >= 150
    # a scene at most every 0.1 s of sim time, metrics at every truth tick
    assert verdict["viz"]["metrics"] == verdict["topics"]["swarm/world/truth"]
    assert verdict["viz"]["scene"] <= verdict["viz"]["metrics"] // 5 + 1


def test_recovered_truncated_file_reads_whole(tmp_path):
    whole = synthetic(tmp_path / "whole.mcap", chunk_size=16 * 1024)
    data = whole.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])  # what a killed recorder leaves
    kept = sum(1 for _ in samples(cut))
    out = tmp_path / "recovered.mcap"
    assert recover(cut, out).messages == kept > 0
    (verdict,) = node_check(out)
    assert verdict["ok"], verdict.get("error")
    assert verdict["messages"] == verdict["summary_messages"] == kept
    assert verdict["viz"]["invalid"] == 0
