"""The node packages some tests drive (tests/node: @mcap/core; tests/browser: playwright-core),
installed on first use with `npm ci` from the folder's lock file; and @mcap/core's verdict on
our MCAP files (tests/test_mcap_node.py, tests/test_tools.py)."""

from __future__ import annotations

import fcntl
import functools
import json
import shutil
import subprocess
from pathlib import Path

import pytest

from tests.helpers import ROOT

NODE_DIR = ROOT / "tests" / "node"  # @mcap/core and ajv


def npm_ready(folder: Path, package: str) -> str | None:
    """None once `folder/node_modules/package` is there, else why it cannot be. A file lock
    makes the pytest workers take turns: two `npm ci` in one folder would wreck each other."""
    if not shutil.which("node") or not shutil.which("npm"):
        return "node or npm is not installed"
    with open(folder / "node_modules.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if (folder / "node_modules" / package).is_dir():
            return None
        try:
            r = subprocess.run(["npm", "ci", "--no-audit", "--no-fund", "--loglevel=error"],
                               cwd=folder, capture_output=True, text=True, timeout=100)
        except subprocess.TimeoutExpired:
            return f"npm ci of {package} did not finish within 100 s (no registry?)"
        if r.returncode != 0:
            return f"npm ci of {package} failed: {(r.stderr or r.stdout).strip()[-200:]}"
    return None


@functools.cache
def node_unavailable() -> str | None:
    """None when node and the npm packages are ready, else the reason they are not."""
    return npm_ready(NODE_DIR, "@mcap/core")


def node_check(*paths: Path) -> list[dict]:
    """check.mjs's verdict on each file (skips the test if node cannot be had)."""
    if (why := node_unavailable()) is not None:
        pytest.skip(f"no independent MCAP reader: {why}")
    r = subprocess.run(["node", "check.mjs", *map(str, paths)], cwd=NODE_DIR, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return [json.loads(line) for line in r.stdout.splitlines()]
