"""The compiled kernel (swarm/kernel.py, setup.py): the same truth as plain Python, byte for
byte, and a compiled module whose source has changed is never the one that runs."""

import json
import subprocess
import sys
import textwrap
import warnings

import pytest

from swarm import kernel

# runs that go through every part of the kernel: obstacles and contacts, a kill, a
# formation change, sensor noise. With the contact guards (params.guard_ahead, gap_width)
# these draws touch nothing, so two of them run without the guards, as they had contacts
DIGEST = textwrap.dedent("""
    import hashlib, json, sys
    from swarm import kernel
    from swarm import scenario as sc
    from swarm.engine.inproc import InProc
    from tools.gauntlet_draws import draw

    out = {}
    for family, seed, ticks, guards in (("posts", 1067, 1500, False), ("failure", 1098, 1500, True),
                                        ("switch", 1129, 1500, True), ("khepera", 1113, 600, False)):
        data = draw(family, seed)
        data["seed"] = seed
        if not guards:
            data.setdefault("params", {}).update(guard_ahead=0.0, gap_width=0.0)
        loop, h = InProc(sc.from_dict(data)), hashlib.sha256()
        for _ in range(ticks):
            h.update(loop.tick())
        out[f"{family}-{seed}"] = [h.hexdigest(), sum(e.kind == "collision" for e in loop.events)]
    print(json.dumps({"kernel": kernel.status(), "runs": out}))
""")


def digests(pure: bool) -> dict:
    env = {"SWARM_PURE_PYTHON": "1"} if pure else {"SWARM_PURE_PYTHON": ""}
    import os

    done = subprocess.run([sys.executable, "-c", DIGEST], capture_output=True, text=True,
                          timeout=600, env={**os.environ, **env})
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.splitlines()[-1])


def test_compiled_and_plain_python_give_the_same_truth():
    compiled, plain = digests(pure=False), digests(pure=True)
    assert set(plain["kernel"].values()) == {"source"}
    if "compiled" not in compiled["kernel"].values():
        pytest.skip("no compiled kernel in this install (no C compiler at install time)")
    # every module of the kernel compiled and current: a stale one would run as source
    assert set(compiled["kernel"].values()) == {"compiled"}, compiled["kernel"]
    assert compiled["runs"] == plain["runs"]
    assert any(collisions for _, collisions in plain["runs"].values())  # contacts were tested


@pytest.fixture
def fake_package(tmp_path, monkeypatch):
    """A kernel package of one module, `mod`, beside a file that poses as its compiled form."""
    import importlib.machinery

    pkg = tmp_path / "fakekernel"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from swarm.kernel import guard\n"
                                     "guard(__name__, __path__[0])\n")
    (pkg / "mod.py").write_text("WHERE = 'source'\n")
    # not a loadable module: importing it fails, which is how the test tells it was tried
    (pkg / ("mod" + importlib.machinery.EXTENSION_SUFFIXES[0])).write_bytes(b"not an ELF")
    monkeypatch.setitem(kernel.KERNEL, "fakekernel", ("mod",))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delenv(kernel.PURE_ENV, raising=False)
    meta = list(sys.meta_path)
    yield pkg
    sys.meta_path[:] = meta
    for name in ("fakekernel", "fakekernel.mod"):
        sys.modules.pop(name, None)


def manifest(pkg, sha):
    (pkg / kernel.MANIFEST).write_text(json.dumps({"mod": sha}))


def test_a_compiled_module_whose_source_changed_is_not_used(fake_package):
    manifest(fake_package, "0" * 64)  # built from another source
    with pytest.warns(RuntimeWarning, match=r"mod\.py changed since compiled"):
        import fakekernel.mod
    assert fakekernel.mod.WHERE == "source"
    assert kernel.status()["fakekernel.mod"] == "source (stale)"


def test_a_compiled_module_without_a_manifest_is_not_used(fake_package):
    with pytest.warns(RuntimeWarning):
        import fakekernel.mod
    assert fakekernel.mod.WHERE == "source"


def test_a_current_compiled_module_is_the_one_imported(fake_package):
    manifest(fake_package, kernel.source_sha(fake_package / "mod.py"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning: it is current
        with pytest.raises(ImportError):  # the stand-in, tried as the compiled module
            import fakekernel.mod  # noqa: F401
    assert kernel.status()["fakekernel.mod"] == "compiled"


def test_swarm_pure_python_runs_the_source(fake_package, monkeypatch):
    manifest(fake_package, kernel.source_sha(fake_package / "mod.py"))
    monkeypatch.setenv(kernel.PURE_ENV, "1")
    import fakekernel.mod

    assert fakekernel.mod.WHERE == "source" and kernel.status()["fakekernel.mod"] == "source"
