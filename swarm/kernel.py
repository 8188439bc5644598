"""The kernel: the modules every process steps each tick (the controller and its dynamics,
the robot's cycle, the world's sensors and contacts), compiled with Cython at install where
a C compiler and the Python headers are, and plain Python where they are not. Both run the
same source and give the same numbers, byte for byte (tests/test_kernel.py), so a compiled
world and a plain robot process on another machine still make one run.

A compiled module stands beside its source. The build records the SHA-256 of each source it
compiled (MANIFEST, beside the modules); a compiled module whose source has changed since
is not used, its source is (with one warning saying so): an edit to the controller always
takes effect, and `pip install -e .` compiles it again. SWARM_PURE_PYTHON=1 runs every
kernel module from its source.

setup.py reads KERNEL from this file (by path, before the package is installed), so the
list is written once.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import json
import os
import sys
import warnings
from pathlib import Path

# package -> its kernel modules, in the order they compile
KERNEL: dict[str, tuple[str, ...]] = {
    "agents": ("dynamics", "sighting", "controller", "cycle"),
    "world": ("neighbours", "obstacles", "kinematics", "sensors", "sim"),
    "swarm.engine": ("inproc",),  # the in-process engine's loop
}
MANIFEST = "_kernel.json"  # in each package's folder: {module: sha256 of the compiled source}
PURE_ENV = "SWARM_PURE_PYTHON"

_state: dict[str, str] = {}  # "agents.controller" -> "compiled" | "source" | "source (stale)"


def source_sha(path: str | os.PathLike) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _compiled_file(folder: Path, module: str) -> Path | None:
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        f = folder / (module + suffix)
        if f.exists():
            return f
    return None


class _FromSource:
    """A finder ahead of the others for the kernel modules that must run from source."""

    def __init__(self, files: dict[str, Path]):
        self.files = files

    def find_spec(self, name, path=None, target=None):
        f = self.files.get(name)
        return None if f is None else importlib.util.spec_from_file_location(name, f)


def guard(package: str, folder: str | os.PathLike) -> None:
    """Called by each kernel package's __init__ before its modules load: route every module
    whose compiled form is missing, stale or unwanted to its source."""
    folder = Path(folder)
    try:
        built = json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError):
        built = {}
    pure = os.environ.get(PURE_ENV, "") not in ("", "0")
    files, stale = {}, []
    for module in KERNEL[package]:
        name, src = f"{package}.{module}", folder / f"{module}.py"
        if _compiled_file(folder, module) is None or not src.exists():
            _state[name] = "source" if src.exists() else "compiled"
            continue
        if pure:
            files[name], _state[name] = src, "source"
        elif built.get(module) != source_sha(src):
            files[name], _state[name] = src, "source (stale)"
            stale.append(f"{module}.py")
        else:
            _state[name] = "compiled"
    if stale:
        warnings.warn(f"{package}: {', '.join(stale)} changed since compiled; running "
                      f"{'it' if len(stale) == 1 else 'them'} as plain Python (`pip install "
                      "-e .` compiles again)", RuntimeWarning, stacklevel=3)
    if files:
        sys.meta_path.insert(0, _FromSource(files))


def status() -> dict[str, str]:
    """How each kernel module runs in this process: compiled, source, or source (stale).
    Only the packages imported so far are listed."""
    return dict(_state)


def summary() -> str:
    """One word for the kernel of this process: compiled, source, or mixed."""
    kinds = {v.split()[0] for v in _state.values()}
    return kinds.pop() if len(kinds) == 1 else ("mixed" if kinds else "not loaded")
