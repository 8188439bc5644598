"""The extension API (swarm/plugins.py, docs/extending.md): the registry on its own (plugin
modules and entry points made in a temporary folder), the scenario loader's checks of
`[[term]]`, the controller with a term, and end to end: the example package pip-installed
into a fresh virtual environment and used by a lockstep `swarm up` of real processes, and
`--plugin MODULE` reaching every process of a run.
"""

from __future__ import annotations

import itertools
import math
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from agents.controller import Controller, Inputs
from swarm import formation as fm
from swarm import plugins
from swarm import scenario as sc
from swarm.bodies import body
from swarm.params import for_platform, paper_sim
from swarm.recording import load, samples

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "swarm-plugin-example"
_names = itertools.count()


@pytest.fixture(autouse=True)
def clean_registry(monkeypatch):
    """No plugin of the environment leaks in, none of a test leaks out."""
    monkeypatch.setenv(plugins.ENV, "")  # recorded, so that the test's own value is undone
    monkeypatch.delenv(plugins.ENV)
    plugins.reset()
    yield
    plugins.reset()


def module(tmp_path: Path, text: str) -> str:
    """A plugin module in tmp_path (importable), by a fresh name."""
    name = f"swarm_test_plugin_{next(_names)}"
    (tmp_path / f"{name}.py").write_text(textwrap.dedent(text))
    if str(tmp_path) not in sys.path:
        sys.path.insert(0, str(tmp_path))
    return name


def distribution(tmp_path: Path, name: str, entry_points: str) -> None:
    """An installed distribution as importlib.metadata finds one on sys.path: a .dist-info
    folder with its entry points."""
    d = tmp_path / f"{name.replace('-', '_')}-1.0.dist-info"
    d.mkdir()
    (d / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n")
    (d / "entry_points.txt").write_text(textwrap.dedent(entry_points))
    if str(tmp_path) not in sys.path:
        sys.path.insert(0, str(tmp_path))


@pytest.fixture
def syspath(monkeypatch):
    """sys.path as it was, after the test."""
    monkeypatch.setattr(sys, "path", list(sys.path))


ZIG = """
    import math
    from swarm.params import paper_sim
    from swarm.bodies import Body
    from swarm.plugins import Platform, Term

    def zig(n):
        '''Zigzag column.'''
        return [[0, 0.0, 0.2]] + [[i - 1, (-1) ** i * 0.5, 1.0] for i in range(2, n + 1)]

    class Push(Term):
        def __init__(self, v=0.1):
            if v < 0:
                raise ValueError(f"v: must be >= 0, got {v}")
            self.v = v
        def speed(self, ctx):
            return self.v

    TINY = Platform(Body("tiny", 0.1, 0.08, (0.0,), 0.5, 0.0, 0.2, 0.2, 0.0),
                    lambda dt: paper_sim(dt), about="a tiny body")
    SWARM_EXTENSIONS = {"formations": {"zig": zig}, "terms": {"push": Push},
                        "platforms": {"tiny": TINY}}
"""


# --- the registry ----------------------------------------------------------------------------


def test_a_plugin_module_adds_each_kind(tmp_path, syspath):
    plugins.use([module(tmp_path, ZIG)])
    f = fm.resolve("zig", [3, 4, 5, 6])
    assert f.name == "zig-4" and list(f.rows) == [3, 4, 5, 6]
    assert fm.load_spec("zig-3").rows[3] == fm.Row(2, -0.5, 1.0)
    assert "zig" in fm.plugin_generators() and fm.is_generator("zig")
    assert body("tiny").diameter == 0.1
    assert for_platform("tiny", 0.02) == paper_sim(0.02)
    assert plugins.make_term("push", {"v": 0.3}).speed(None) == 0.3
    assert os.environ[plugins.ENV].split(",")[-1].startswith("swarm_test_plugin_")


def test_builtins_never_load_a_plugin(tmp_path, syspath):
    """A broken plugin does not matter to a run of builtins: nothing is imported for them."""
    broken = module(tmp_path, "raise RuntimeError('boom')\n")
    plugins.use([broken])
    assert fm.resolve("hexagon").name == "hexagon"
    assert fm.resolve("wedge-4").name == "wedge-4"
    assert body("khepera").name == "khepera" and for_platform("gusmao", 0.05).v_cruise == 0.15
    sc.default(6, "hexagon", 5.0)
    assert broken not in sys.modules
    with pytest.raises(fm.FormationError, match=f"plugin '{broken}'.*RuntimeError: boom"):
        fm.resolve("zig-3")


def test_two_plugins_with_one_name(tmp_path, syspath):
    a, b = module(tmp_path, ZIG), module(tmp_path, ZIG)
    plugins.use([a, b])
    with pytest.raises(fm.FormationError, match=rf"two plugins give the formation 'zig': '{a}'.* and '{b}'"):
        fm.resolve("zig-3")
    with pytest.raises(plugins.PluginError, match="two plugins give the platform 'tiny'"):
        body("tiny")


def test_entry_points_and_duplicates_between_distributions(tmp_path, syspath):
    mod = module(tmp_path, ZIG)
    distribution(tmp_path, "dist-a", f"""
        [swarm.formations]
        zig = {mod}:zig
        [swarm.platforms]
        tiny = {mod}:TINY
    """)
    assert fm.resolve("zig-3").name == "zig-3"
    assert body("tiny").name == "tiny"
    # the same object by an entry point and by --plugin is one plugin, not two
    plugins.use([mod])
    assert fm.resolve("zig-2").rows[2].leader == 1
    other = module(tmp_path, ZIG)
    distribution(tmp_path, "dist-b", f"[swarm.formations]\nzig = {other}:zig\n")
    os.environ[plugins.ENV] = ""
    plugins.reset()
    with pytest.raises(fm.FormationError, match=r"two plugins give the formation 'zig': dist-a 1.0 "
                                                r".*and dist-b 1.0"):
        fm.resolve("zig-3")


def test_a_builtin_name_is_not_taken(tmp_path, syspath):
    mod = module(tmp_path, "def hexagon(n):\n    return [[0, 0.0, 0.2]] * n\n")
    distribution(tmp_path, "dist-c", f"[swarm.formations]\nhexagon = {mod}:hexagon\n")
    assert fm.resolve("hexagon").name == "hexagon"  # the builtin, always
    with pytest.raises(fm.FormationError, match="formation 'hexagon' is a builtin's name"):
        fm.plugin_generators()


@pytest.mark.parametrize("text, needle", [
    ("SWARM_EXTENSIONS = {'formations': {'a-b': lambda n: []}}", "formation name 'a-b'"),
    ("SWARM_EXTENSIONS = {'formations': {'ok': 3}}", "formation 'ok' is not callable"),
    ("SWARM_EXTENSIONS = {'platforms': {'p': object()}}", "platform 'p' is not a swarm.plugins.Platform"),
    ("SWARM_EXTENSIONS = {'shapes': {}}", "SWARM_EXTENSIONS['shapes']: unknown kind"),
    ("X = 1", "has no SWARM_EXTENSIONS table"),
    ("import nosuchmodule_xyz", "cannot import (ModuleNotFoundError: No module named 'nosuchmodule_xyz')"),
])
def test_a_bad_plugin_module_is_one_line_naming_it(tmp_path, syspath, text, needle):
    mod = module(tmp_path, text + "\n")
    plugins.use([mod])
    with pytest.raises(plugins.PluginError) as e:
        plugins.check_modules()
    assert needle in str(e.value) and f"'{mod}'" in str(e.value) and "\n" not in str(e.value)


def test_a_generator_that_fails_or_gives_bad_rows(tmp_path, syspath):
    plugins.use([module(tmp_path, """
        def bad(n):
            return [[0, 0.0, 0.2]] + [[9, 0.0, 1.0]] * (n - 1)
        def short(n):
            return [[0, 0.0, 0.2]]
        def boom(n):
            raise ZeroDivisionError('n / 0')
        SWARM_EXTENSIONS = {"formations": {"bad": bad, "short": short, "boom": boom}}
    """)])
    with pytest.raises(fm.FormationError, match=r"bad-3 \(plugin .*\): row 2: leader 9 is not in the team"):
        fm.resolve("bad-3")
    with pytest.raises(fm.FormationError, match=r"short-3 .*gave 1 robots, not 3"):
        fm.resolve("short-3")
    with pytest.raises(fm.FormationError, match=r"the generator failed \(ZeroDivisionError: n / 0\)"):
        fm.resolve("boom", [1, 2])


def test_unknown_names_list_the_plugins_too(tmp_path, syspath):
    plugins.use([module(tmp_path, ZIG)])
    with pytest.raises(fm.FormationError, match=r"unknown name 'zag-3' \(known: hexagon.*polygon-N, zig-N\)"):
        fm.resolve("zag-3")
    base = {"team": [{"formation": "zig", "robots": [1, 2, 3], "target": [9.0, 0.0]}]}
    with pytest.raises(sc.ScenarioError, match=r"^robot: expected one of paper-sim, khepera, gusmao, "
                                               r"tiny, got 'tinny'$"):
        sc.from_dict({**base, "robot": "tinny"})
    with pytest.raises(sc.ScenarioError, match=r"^term\[1\].name: unknown term 'pushh' \(known: push\)$"):
        sc.from_dict({**base, "term": [{"name": "pushh"}]})
    assert sc.from_dict({**base, "robot": "tiny"}).robot == "tiny"


def test_without_plugins_the_errors_say_so():
    base = {"team": [{"formation": "wedge", "robots": [1, 2, 3], "target": [9.0, 0.0]}]}
    with pytest.raises(sc.ScenarioError, match=r"term\[1\].name: unknown term 'x' \(no plugin registers any"):
        sc.from_dict({**base, "term": [{"name": "x"}]})
    with pytest.raises(sc.ScenarioError,
                       match="^robot: expected one of paper-sim, khepera, gusmao, got 'x'$"):
        sc.from_dict({**base, "robot": "x"})


@pytest.mark.parametrize("term, needle", [
    ({"name": "push", "params": {"vv": 1.0}},
     r"^term\[1\].params.vv: not a parameter of term 'push' \(it takes: v\)$"),
    ({"name": "push", "params": {"v": -1.0}}, r"^term\[1\].params.v: must be >= 0, got -1.0$"),
    ({"name": "push", "params": 3}, r"^term\[1\].params: expected a table, got 3$"),
    ({"name": "push", "robots": [1, 7]}, r"^term\[1\].robots: robot 7 is not in any team$"),
    ({"params": {}}, r"^term\[1\].name: missing"),
    ({"name": "push", "gain": 1}, r"^term\[1\].gain: unknown key \(known: name, params, robots\)$"),
])
def test_the_loader_checks_each_term(tmp_path, syspath, term, needle):
    plugins.use([module(tmp_path, ZIG)])
    data = {"team": [{"formation": "wedge", "robots": [1, 2, 3], "target": [9.0, 0.0]}],
            "term": [term]}
    with pytest.raises(sc.ScenarioError, match=needle):
        sc.from_dict(data)


def test_a_term_table_is_kept_for_the_robots(tmp_path, syspath):
    plugins.use([module(tmp_path, ZIG)])
    s = sc.from_dict({"team": [{"formation": "wedge", "robots": [1, 2, 3], "target": [9.0, 0.0]}],
                      "term": [{"name": "push", "params": {"v": 0.2}, "robots": [2]}]})
    (t,) = s.terms
    assert (t.name, t.params, t.robots, t.number) == ("push", {"v": 0.2}, (2,), 1)
    assert t.applies_to(2) and not t.applies_to(1)


# --- the controller with a term ---------------------------------------------------------------


@pytest.fixture
def example(syspath):
    sys.path.insert(0, str(EXAMPLE))
    import swarm_plugin_example

    return swarm_plugin_example


def _step(terms, row=(1, 0.0, 1.5), phi=0.3, **kw):
    c = Controller(for_platform("paper-sim", 0.02), body("paper-sim"), np.random.default_rng(5),
                   terms=terms, robot=2)
    u = Inputs(phi, (0.6,) * 9, 0.02, row, (1.5, 0.0), 0.4, None, None, 1.0)
    return c.step(u, fixed_points=True)


def test_a_heading_term_moves_the_rate_and_the_attractor(example):
    plain = _step(())
    k = example.Compass(direction=math.pi / 2, strength=0.8)
    with_term = _step((k,))
    # the compass adds -0.8 sin(0.3 - pi/2) rad/s (the noise draw is the same: same seed)
    assert with_term.omega - plain.omega == pytest.approx(-0.8 * math.sin(0.3 - math.pi / 2))
    assert with_term.omega == _step((example.Compass(direction=math.pi / 2, strength=0.8),)).omega
    # the column attractor at psi = 0 moves towards pi/2
    assert min(plain.attractors, key=abs) == pytest.approx(0.0, abs=0.02)
    assert 0.2 < min(with_term.attractors, key=abs) < math.pi / 2


def test_a_speed_term_and_the_modes_it_leaves_alone(tmp_path, syspath):
    plugins.use([module(tmp_path, ZIG)])
    push = plugins.make_term("push", {"v": 0.3})
    assert _step((push,)).v_des == pytest.approx(_step(()).v_des + 0.3)
    stopped = _step((push,), row=None)
    assert (stopped.mode, stopped.speed, stopped.omega) == ("stopped", 0.0, 0.0)


def test_a_term_that_fails_is_one_line_naming_it():
    class Bad(plugins.Term):
        def heading(self, phi, ctx):
            return phi / 0.0 if isinstance(phi, float) else phi

    with pytest.raises(plugins.PluginError, match=r"^term Bad of robot 2: heading\(\) failed at t = "
                                                  r"1.0 s \(ZeroDivisionError: float division by zero"):
        _step((Bad(),))


def test_a_term_sees_what_the_controller_knows(syspath):
    seen = []

    class Spy(plugins.Term):
        def speed(self, ctx):
            seen.append(ctx)
            return 0.0

    _step((Spy(),))
    (ctx,) = seen
    assert (ctx.robot, ctx.t, ctx.dt, ctx.phi, ctx.mode, ctx.row, ctx.leader) == (
        2, 1.0, 0.02, 0.3, "column", (1, 0.0, 1.5), (1.5, 0.0))
    assert ctx.ir == (0.6,) * 9 and ctx.body.name == "paper-sim" and ctx.params.lambda_col == 1.5


# --- the command line -------------------------------------------------------------------------


def _cli(*args, env=None, timeout=60):
    return subprocess.run([sys.executable, "-m", "swarm.cli", *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=timeout,
                          env={**os.environ, **(env or {})})


def test_formation_list_and_show_see_an_installed_plugin(tmp_path, syspath):
    (tmp_path / "swarm_test_ep.py").write_text(textwrap.dedent(ZIG))
    distribution(tmp_path, "dist-z", "[swarm.formations]\nzig = swarm_test_ep:zig\n")
    env = {"PYTHONPATH": str(tmp_path)}
    out = _cli("formation", "list", env=env)
    assert out.returncode == 0, out.stderr
    assert "generators of plugins" in out.stdout and "zig       Zigzag column." in out.stdout
    assert "dist-z 1.0 (entry point swarm.formations:zig = swarm_test_ep:zig)" in out.stdout
    show = _cli("formation", "show", "zig-3", "--json", env=env)
    assert show.returncode == 0 and '"name": "zig-3"' in show.stdout


def test_a_broken_plugin_is_one_line_and_exit_2(tmp_path, syspath):
    (tmp_path / "swarm_test_broken.py").write_text("import math\nmath.nothing\n")
    distribution(tmp_path, "dist-broken", "[swarm.formations]\nbent = swarm_test_broken:bent\n")
    env = {"PYTHONPATH": str(tmp_path)}
    for args in (["formation", "list"], ["formation", "show", "bent-3"],
                 ["up", "--formation", "bent-3", "--duration", "1"],
                 ["formation", "show", "hexagon", "--plugin", "swarm_test_broken"]):
        out = _cli(*args, env=env)
        assert out.returncode == 2, (args, out.stderr)
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
        assert "swarm_test_broken" in lines[0] and "AttributeError" in lines[0], lines[0]
    assert _cli("formation", "show", "hexagon", env=env).returncode == 0  # never loaded


# --- end to end -------------------------------------------------------------------------------


def _scenario(path: Path, term: bool) -> Path:
    text = """\
        duration = 12.0
        seed = 4
        robot = "minibot"
        assign = "fixed"

        [[team]]
        formation = "arrow"
        robots = [1, 2, 3, 4, 5]
        target = [20.0, 0.0]
        start = { layout = "line", spacing = 0.8, order = "slots" }
    """
    if term:
        text += """
        [[term]]
        name = "compass"
        params = { direction = 1.2, strength = 0.6 }
        """
    path.write_text(textwrap.dedent(text))
    return path


def _up(python: str, port: int, rec: Path, *args: str, env=None) -> None:
    out = subprocess.run([python, "-m", "swarm.cli", "up", "--listen", f"tcp/127.0.0.1:{port}",
                          "--quiet", "--clock", "lockstep", "--record", str(rec), *args],
                         capture_output=True, text=True, timeout=240, cwd=rec.parent,
                         env={**os.environ, **(env or {})}, stdin=subprocess.DEVNULL)
    assert out.returncode == 0, out.stderr[-2000:]


def _truth(rec: Path) -> list[bytes]:
    return [s.data for s in samples(rec, ["swarm/world/truth"])]


def _fresh_venv(d: Path) -> str:
    """A new virtual environment with the project's dependencies reachable from this one
    (a .pth adding this interpreter's site folders and the checkout: the analogue of
    --system-site-packages for a venv made from a venv) and nothing of the example."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(d)], check=True, timeout=120)
    py = str(d / "bin" / "python")
    site_dir = subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                              capture_output=True, text=True, check=True).stdout.strip()
    import site

    ours = [p for p in site.getsitepackages() + [site.getusersitepackages()] if Path(p).is_dir()]
    lines = [f"import site; site.addsitedir({p!r})" for p in ours] + [str(ROOT)]
    Path(site_dir, "swarm-test-env.pth").write_text("\n".join(lines) + "\n")
    return py


@pytest.mark.e2e
@pytest.mark.timeout(600)
def test_the_example_installs_with_pip_and_a_lockstep_run_uses_it(tmp_path, free_port):
    py = _fresh_venv(tmp_path / "venv")
    probe = [py, "-c", "import importlib.util as u; print(u.find_spec('swarm_plugin_example'))"]
    assert subprocess.run(probe, capture_output=True, text=True).stdout.strip() == "None"
    # a copy: pip builds in the source folder (build/, egg-info), which is not the test's;
    # built in isolation as any package (setuptools from the machine's configured index);
    # --no-deps: swarm itself is reachable already
    src = shutil.copytree(EXAMPLE, tmp_path / "example",
                          ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    pip = subprocess.run([py, "-m", "pip", "install", "-q", "--no-deps", str(src)],
                         capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert pip.returncode == 0, pip.stderr[-2000:]
    listed = subprocess.run([py, "-m", "swarm.cli", "formation", "list"], capture_output=True,
                            text=True, timeout=60)
    assert "swarm-plugin-example 0.1.0 (entry point swarm.formations:arrow" in listed.stdout

    with_term, again, without = (tmp_path / n for n in ("term.mcap", "again.mcap", "none.mcap"))
    _up(py, free_port, with_term, "--scenario", str(_scenario(tmp_path / "t.toml", True)))
    _up(py, free_port, again, "--scenario", str(tmp_path / "t.toml"))
    _up(py, free_port, without, "--scenario", str(_scenario(tmp_path / "n.toml", False)))

    run = load(with_term)
    # the platform: the world simulated the plugin's body
    assert (run.info.robot, run.info.diameter) == ("minibot", 0.12)
    # the formation: the supervisor's S is the plugin's arrow
    team = run.formations[0][1].teams[0]
    assert team["name"] == "arrow-5"
    a = math.pi / 6
    assert team["rows"] == {1: (0, 0.0, 0.2), 2: (1, a, 1.2), 3: (1, -a, 1.2), 4: (2, a, 1.2),
                            5: (3, -a, 1.2)}
    assert len(run.truth) == 600 and {ev.kind for ev in run.events} >= {"formation", "world_stats"}
    # the term: the same run without it goes elsewhere; with it, it repeats exactly
    assert _truth(with_term) == _truth(again)
    plain = load(without)
    end, end0 = run.truth[-1].robots, plain.truth[-1].robots
    assert max(math.hypot(end[i][0] - end0[i][0], end[i][1] - end0[i][1]) for i in end) > 0.1
    # drawn towards 1.2 rad (north-east), the lead robot ends north of the plain run's
    assert end[1][1] > end0[1][1] + 0.1
    # the platform's params: the lead robot cruises at the minibot's 0.15 m/s (paper-sim: 0.4)
    lead = [s.speed for s in run.states[1] if s.mode == "lead"]
    assert 0.1 < max(lead) <= 0.15 + 1e-9


@pytest.mark.e2e
@pytest.mark.timeout(300)
def test_the_plugin_option_reaches_every_process(tmp_path, free_port):
    """`--plugin MODULE` on the launcher only: the supervisor (its S), the world (its body)
    and every robot (they answer each tick) load the same module."""
    rec = tmp_path / "run.mcap"
    env = {"PYTHONPATH": os.pathsep.join(p for p in [str(EXAMPLE), os.environ.get("PYTHONPATH")] if p)}
    _up(sys.executable, free_port, rec, "--plugin", "swarm_plugin_example", "--n", "4", "--formation",
        "arrow-4", "--robot", "minibot", "--duration", "4", "--seed", "2", env=env)
    run = load(rec)
    assert run.formations[0][1].teams[0]["name"] == "arrow-4"
    assert (run.info.robot, run.info.diameter) == ("minibot", 0.12)
    for rid in range(1, 5):
        assert run.counts[f"swarm/robot/{rid}/cmd"] == 200
