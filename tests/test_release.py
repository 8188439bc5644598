"""What a release promises a user who installs it: one version everywhere it is written, a
licence, and a wheel that holds the shipped scenarios (a wheel install has no checkout)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from importlib import metadata
from pathlib import Path

import swarm
from swarm import scenario as sc
from tests.helpers import ROOT


def test_one_version_everywhere():
    r = subprocess.run([sys.executable, "-m", "swarm.cli", "--version"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == f"swarm {swarm.__version__}"
    assert metadata.version("swarm") == swarm.__version__  # as installed from pyproject.toml
    cff = (ROOT / "CITATION.cff").read_text()
    assert re.search(r"^version: (\S+)$", cff, re.M)[1] == swarm.__version__
    assert "doi: \"10.1007/s10514-010-9198-7\"" in cff  # the paper it implements
    first = re.search(r"^## (\S+) \(", (ROOT / "CHANGELOG.md").read_text(), re.M)
    assert first[1] == swarm.__version__


def test_licence():
    assert (ROOT / "LICENSE").read_text().split()[:4] == ["Apache", "License", "Version", "2.0,"]
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == {"text": "Apache-2.0"}


def source_tree(to: Path) -> Path:
    """The project's files as a clone has them (and what is new, not ignored), without a
    build/ folder left by an earlier build: setuptools would take stale files from it."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT,
                           capture_output=True, check=True, timeout=60).stdout.split(b"\0")
    for name in filter(None, (f.decode() for f in files)):
        src, dst = ROOT / name, to / name
        if src.is_symlink() or src.is_file():
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst, follow_symlinks=False)
    return to


def test_wheel_holds_the_scenarios_and_the_typing_marker(tmp_path):
    src = source_tree(tmp_path / "src")
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                        str(tmp_path), str(src)], capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr
    (wheel,) = tmp_path.glob("swarm-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = {f"swarm/scenarios/{p.name}" for p in sc.SHIPPED.glob("*.toml")}
    assert len(shipped) >= 20 and shipped <= names
    assert "swarm/py.typed" in names
    assert any(n.endswith(".dist-info/METADATA") for n in names)
