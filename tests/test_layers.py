"""The layers of docs/architecture.md, checked by import-linter's contracts in pyproject.toml:
the command line on top, then the tools, the supervisor and the view, the two process kinds,
and what every process shares at the bottom; no import cycles inside a package."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def contracts() -> list[dict]:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]


def test_lint_imports_keeps_every_contract():
    out = subprocess.run([sys.executable, "-c",
                          "import sys; from importlinter.cli import lint_imports; "
                          "sys.exit(lint_imports(no_cache=True))"],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert "0 broken" in out.stdout and "3 kept" in out.stdout, out.stdout[-2000:]


def test_every_shared_module_is_under_the_shared_contract():
    """A module added to swarm/ is shared, and so may import nothing above it: the forbidden
    contract must list it, or it would escape every check."""
    shared = {f"swarm.{p.stem}" for p in (ROOT / "swarm").glob("*.py") if p.stem != "__init__"}
    listed = next(set(c["source_modules"]) for c in contracts() if c["type"] == "forbidden")
    assert shared == listed, (sorted(shared - listed), sorted(listed - shared))


def test_the_process_kinds_sit_below_the_supervisor_view_tools_and_command_line():
    layers = next(c["layers"] for c in contracts() if c["type"] == "layers")
    flat = [name.strip() for layer in layers for name in layer.split("|")]
    for top in ("swarm.cli", "tools", "swarm.supervisor", "swarm.view"):
        for low in ("agents", "world"):
            assert flat.index(top) < flat.index(low), (top, low)
