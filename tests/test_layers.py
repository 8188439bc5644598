"""The layers of docs/architecture.md, checked by import-linter's contracts in pyproject.toml:
the command line on top, then the tools, the supervisor and the view, the two process kinds,
and what every process shares at the bottom; no import cycles inside a package. And the test
suite's own layout: its shared helpers in tests/helpers, test modules never importing each
other."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
import tomllib
from pathlib import Path

from tests.helpers import ROOT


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


# --- the test suite's own layout: one home for its helpers ----------------------------------

TESTS = ROOT / "tests"
POLL_NAMES = {"wait_for", "wait_until", "eventually", "find_free_port", "find_port"}


def _suite_modules() -> list[Path]:
    """Every Python file of the suite outside tests/helpers: the test modules and conftest."""
    return sorted(p for p in TESTS.glob("*.py") if p.name != "__init__.py")


def _imported(tree: ast.Module) -> set[str]:
    """The modules a file imports, `from tests import x` counted as tests.x."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = "." * node.level + (node.module or "")
            names.add(base)
            names |= {f"{base}.{a.name}" for a in node.names}
    return names


def _names_suite_module(name: str) -> bool:
    """Whether an imported name is a test module or conftest (tests.test_x, .conftest, ...)."""
    parts = name.lstrip(".").split(".")
    parts = parts[1:] if parts[0] == "tests" else parts
    return bool(parts) and re.fullmatch(r"test_\w+|conftest", parts[0]) is not None


def _is_poll_loop(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    """A `while` bounded by time.monotonic() that sleeps between tries: a poll helper."""
    for loop in (n for n in ast.walk(fn) if isinstance(n, ast.While)):
        sleeps = any(isinstance(c, ast.Call) and ast.unparse(c.func) == "time.sleep"
                     for c in ast.walk(loop))
        if sleeps and "monotonic" in ast.unparse(loop.test):
            return True
    return False


def test_test_modules_import_helpers_never_each_other():
    """What two test modules share lives in tests/helpers; a test module importing another
    runs (or hides) that module's tests and ties the two together."""
    bad = {}
    for path in [*_suite_modules(), *sorted((TESTS / "helpers").glob("*.py"))]:
        mods = _imported(ast.parse(path.read_text()))
        wrong = sorted(n for n in mods if _names_suite_module(n))
        if wrong:
            bad[path.name] = wrong
    assert not bad, bad


def test_poll_and_port_helpers_live_in_tests_helpers_only():
    """One poll helper (tests.helpers.wait_for) and one free-port helper: no test module or
    conftest defines its own, by name or as a function (or method) built on a deadline loop.
    Loops written inline in a test body are not helpers, and are left alone."""
    bad = []
    for path in _suite_modules():
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            if node.name in POLL_NAMES or node.name.startswith("poll"):
                bad.append(f"{path.name}:{node.lineno} {node.name} (by name)")
        outer = [n for n in tree.body if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)]
        for cls in (n for n in tree.body if isinstance(n, ast.ClassDef)):
            outer += [n for n in cls.body if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)]
        bad += [f"{path.name}:{fn.lineno} {fn.name} (a deadline loop)" for fn in outer
                if not fn.name.startswith("test_") and _is_poll_loop(fn)]
    assert not bad, bad


def test_the_layout_check_sees_what_it_forbids():
    """The two checks above, on made-up modules: they would fail."""
    mods = _imported(ast.parse("from tests.test_e2e import up\nfrom tests import test_x as r\n"
                               "from .conftest import ROOT\nimport tests.helpers\n"))
    assert {"tests.test_e2e", "tests.test_x", ".conftest", "tests.helpers"} <= mods
    assert [n for n in sorted(mods) if _names_suite_module(n)] == [
        ".conftest", ".conftest.ROOT", "tests.test_e2e", "tests.test_e2e.up", "tests.test_x"]
    fn = ast.parse("def wait(p):\n    deadline = time.monotonic() + 5\n"
                   "    while time.monotonic() < deadline:\n        time.sleep(0.1)\n").body[0]
    assert _is_poll_loop(fn)
