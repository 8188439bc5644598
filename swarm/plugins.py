"""Extensions by name, without forking: formation generators, heading and speed terms, robot
platforms (docs/extending.md).

Two ways in, for all three kinds:
- entry points of an installed distribution, in the groups `swarm.formations`, `swarm.terms`
  and `swarm.platforms`: the entry point's name is the name users write, its object the
  extension;
- modules named in the environment variable SWARM_PLUGINS (comma-separated; `--plugin
  MODULE` adds to it, so every process `swarm up` starts inherits it): each module's
  `SWARM_EXTENSIONS = {"formations": {name: obj}, "terms": {...}, "platforms": {...}}`.

Lazy: nothing is imported until a name that is not built in is asked for, or a whole list
is, so a run of builtins never touches a plugin. A plugin that cannot be imported, or gives
an object of the wrong kind, raises PluginError: one line naming the plugin (exit 2 on the
command line). Builtins keep their names: a plugin cannot replace one.

Shared by every process, and imported by swarm.formation, swarm.bodies and swarm.params:
so it imports nothing of the project but swarm.errors.
"""

from __future__ import annotations

import importlib
import inspect
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from swarm.errors import InputError

ENV = "SWARM_PLUGINS"
KINDS = ("formations", "terms", "platforms")
GROUP = {k: f"swarm.{k}" for k in KINDS}
_SINGULAR = {"formations": "formation", "terms": "term", "platforms": "platform"}
# a formation name is written NAME-N (a size), so it has no dash of its own
_NAME = {"formations": re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z"),
         "terms": re.compile(r"[A-Za-z_][A-Za-z0-9_.-]*\Z"),
         "platforms": re.compile(r"[A-Za-z_][A-Za-z0-9_.-]*\Z")}


# what the world and the controller read of a body (swarm.bodies.Body)
_BODY = ("name", "diameter", "wheel_base", "sensor_angles", "sensor_width", "range_min",
         "range_max", "max_speed", "noise")


class PluginError(InputError):
    """A plugin that cannot be used; the message names it."""


class TermParamError(InputError):
    """A term given a parameter it does not take; the message starts with that parameter."""


# --- what a plugin provides ------------------------------------------------------------------


@dataclass(frozen=True)
class Platform:
    """A robot platform: the body the world simulates and the robot senses with, and the
    behaviour parameters at a cycle time dt (a function dt -> swarm.params.Params)."""

    body: Any  # a swarm.bodies.Body
    params: Callable[[float], Any]
    about: str = ""


@dataclass(frozen=True)
class TermContext:
    """What a term sees in one cycle: what the robot's controller knows then (agents/
    controller.py). Angles in the robot's frame (the one `phi` is in), SI units."""

    robot: int  # the robot's id
    t: float | None  # s, simulated time of the cycle (None when the caller gives none)
    dt: float  # s, this cycle
    phi: float  # own heading, rad
    v: float  # current path velocity, m/s
    mode: str  # lead, column, line, oblique, wander or lost (never called stopped or arrived)
    row: tuple[int, float, float] | None  # (leader, dpsi, l_d) of S, None: no row
    leader: tuple[float, float] | None  # (distance, direction) of its leader, if known
    target: tuple[float, float] | None  # lead robot: (distance, direction) of its target
    ir: tuple[float, ...]  # distance-sensor readings, m (body.range_max: nothing seen)
    v_des: float  # desired speed of the built-in dynamics this cycle, m/s
    params: Any  # swarm.params.Params in force
    body: Any  # swarm.bodies.Body of the platform


class Term:
    """Base of a heading or speed term (subclassing it is optional: any class or function
    that takes the term's parameters as keywords and returns an object with these two
    methods will do). Its keyword arguments are the `params` of its `[[term]]` table.

    A term must be deterministic: a pure function of what it is given (and of its own state,
    changed only in `speed`, which is called once a cycle), so that lockstep runs repeat."""

    def heading(self, phi, ctx: TermContext):
        """A force-let added to the heading rate dphi/dt, rad/s, at heading(s) `phi`: a float,
        or a numpy array of headings when the attractors are searched (use numpy maths)."""
        return 0.0 * phi

    def speed(self, ctx: TermContext) -> float:
        """Added to the desired path velocity, m/s (then relaxed and limited as usual)."""
        return 0.0


# --- the registry ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Found:
    name: str
    obj: Any
    source: str  # how messages name the plugin

    @property
    def about(self) -> str:
        text = getattr(self.obj, "about", "") or inspect.getdoc(self.obj) or ""
        return text.strip().splitlines()[0] if text.strip() else ""


@dataclass
class _State:
    modules: dict[str, dict[str, dict[str, Found]]] = field(default_factory=dict)
    by_name: dict[tuple[str, str], Found | None] = field(default_factory=dict)
    every: dict[str, dict[str, Found]] = field(default_factory=dict)


_state = _State()


def use(modules: list[str] | tuple[str, ...]) -> None:
    """Add `--plugin` modules: to this process and, through the environment, to the
    processes it starts."""
    have = plugin_modules()
    for mod in modules:
        mod = mod.strip()
        if not mod or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*", mod):
            raise PluginError(f"--plugin: {mod!r} is not a module path (like mypkg.plugin)")
        if mod not in have:
            have.append(mod)
    os.environ[ENV] = ",".join(have)
    reset()


def check_modules() -> None:
    """Import the `--plugin` modules now: a module named on the command line that cannot be
    used is an error at once, even if the run names none of its extensions."""
    _module_tables()


def plugin_modules() -> list[str]:
    return [m.strip() for m in os.environ.get(ENV, "").split(",") if m.strip()]


def reset() -> None:
    """Forget what was loaded (the next lookup loads again): for tests and `use`."""
    global _state
    _state = _State()


def get(kind: str, name: str) -> Found | None:
    """The plugin extension of that kind and name, None if no plugin has it. Call it only for
    names that are not built in."""
    key = (kind, name)
    if key not in _state.by_name:
        found = [f for mod in _module_tables() if (f := mod.get(kind, {}).get(name))]
        found += [_entry(kind, ep) for ep in _entry_points(kind) if ep.name == name]
        _state.by_name[key] = _one(kind, name, found)
    return _state.by_name[key]


def available(kind: str, builtin=()) -> dict[str, Found]:
    """Every plugin extension of that kind, loaded, by name (sorted); PluginError if two
    plugins give one name, or a plugin takes a builtin's name."""
    if kind not in _state.every:
        out: dict[str, list[Found]] = {}
        for mod in _module_tables():
            for name, f in mod.get(kind, {}).items():
                out.setdefault(name, []).append(f)
        for ep in _entry_points(kind):
            out.setdefault(ep.name, []).append(_entry(kind, ep))
        _state.every[kind] = {n: _one(kind, n, fs) for n, fs in sorted(out.items())}
    taken = sorted(set(_state.every[kind]) & set(builtin))
    if taken:
        f = _state.every[kind][taken[0]]
        raise PluginError(f"plugin {f.source}: {_SINGULAR[kind]} {taken[0]!r} is a builtin's "
                          "name; choose another")
    return dict(_state.every[kind])


def names(kind: str) -> list[str]:
    return list(available(kind))


def unknown(kind: str, name: str, builtin) -> str:
    """The text of an unknown-name error: the name and every known one."""
    known = list(builtin) + [n for n in names(kind) if n not in builtin]
    return (f"unknown {_SINGULAR[kind]} {name!r} (known: {', '.join(known)})" if known else
            f"unknown {_SINGULAR[kind]} {name!r} (no plugin registers any; docs/extending.md)")


def make_term(name: str, params: dict):
    """A new instance of the term `name` with its parameters (keywords of the registered
    class or function); PluginError for an unknown term, TermParamError for a parameter it
    does not take, or whatever its constructor raises on a bad value (ValueError)."""
    f = get("terms", name)
    if f is None:
        raise PluginError(unknown("terms", name, ()))
    try:
        sig = inspect.signature(f.obj)
    except (TypeError, ValueError):
        sig = None
    if sig is not None:
        takes = [p.name for p in sig.parameters.values()
                 if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)]
        open_ = any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values())
        for k in params:
            if not open_ and k not in takes:
                raise TermParamError(f"{k}: not a parameter of term {name!r} "
                                f"(it takes: {', '.join(takes) or 'none'})")
    term = f.obj(**params)
    for method in ("heading", "speed"):
        if not callable(getattr(term, method, None)):
            raise PluginError(f"plugin {f.source}: term {name!r} made an object with no "
                              f"{method}() method (see swarm.plugins.Term)")
    return term


# --- loading ---------------------------------------------------------------------------------


def _one(kind: str, name: str, found: list[Found]) -> Found | None:
    uniq: list[Found] = []
    for f in found:
        if not any(f.obj is g.obj for g in uniq):  # one object through two ways in: one
            uniq.append(f)
    if len(uniq) > 1:
        raise PluginError(f"two plugins give the {_SINGULAR[kind]} {name!r}: "
                          f"{uniq[0].source} and {uniq[1].source}; uninstall or leave out one")
    return uniq[0] if uniq else None


def _entry_points(kind: str) -> list:
    # imported here: importlib.metadata brings email, zipfile, csv, tempfile and more (some
    # 1.7 MB of a process), which a run of builtins, every robot process, never needs
    from importlib import metadata

    return sorted(metadata.entry_points(group=GROUP[kind]),
                  key=lambda ep: (ep.name, ep.value, _dist(ep)))


def _dist(ep) -> str:
    d = getattr(ep, "dist", None)
    return f"{d.name} {d.version}" if d is not None else "?"


def _entry(kind: str, ep) -> Found:
    source = f"{_dist(ep)} (entry point {ep.group}:{ep.name} = {ep.value})"
    try:
        obj = ep.load()
    except Exception as e:  # noqa: BLE001 - whatever a plugin raises, one line naming it
        raise PluginError(f"plugin {source}: cannot load ({describe_error(e)})") from None
    return _checked(kind, ep.name, obj, source)


def _module_tables() -> list[dict[str, dict[str, Found]]]:
    out = []
    for mod in plugin_modules():
        if mod not in _state.modules:
            _state.modules[mod] = _load_module(mod)
        out.append(_state.modules[mod])
    return out


def _load_module(mod: str) -> dict[str, dict[str, Found]]:
    source = f"{mod!r} (--plugin, {ENV})"
    try:
        m = importlib.import_module(mod)
    except Exception as e:  # noqa: BLE001 - whatever a plugin raises, one line naming it
        raise PluginError(f"plugin {source}: cannot import ({describe_error(e)})") from None
    table = getattr(m, "SWARM_EXTENSIONS", None)
    if not isinstance(table, dict) or not table:
        raise PluginError(f"plugin {source}: has no SWARM_EXTENSIONS table "
                          f"({{kind: {{name: object}}}}, kinds {', '.join(KINDS)})")
    out: dict[str, dict[str, Found]] = {}
    for kind, entries in table.items():
        if kind not in KINDS:
            raise PluginError(f"plugin {source}: SWARM_EXTENSIONS[{kind!r}]: unknown kind "
                              f"(known: {', '.join(KINDS)})")
        if not isinstance(entries, dict):
            raise PluginError(f"plugin {source}: SWARM_EXTENSIONS[{kind!r}]: expected a "
                              "table of name -> object")
        out[kind] = {name: _checked(kind, name, obj, source) for name, obj in entries.items()}
    return out


def _checked(kind: str, name: Any, obj: Any, source: str) -> Found:
    what = _SINGULAR[kind]
    if not isinstance(name, str) or not _NAME[kind].match(name):
        rule = "letters, digits and _ (no -: the size follows it, NAME-N)" \
            if kind == "formations" else "letters, digits, _, . and -"
        raise PluginError(f"plugin {source}: {what} name {name!r}: {rule}")
    if kind == "platforms":
        body = getattr(obj, "body", None)
        if not (all(hasattr(body, a) for a in _BODY) and callable(getattr(obj, "params", None))):
            raise PluginError(f"plugin {source}: platform {name!r} is not a swarm.plugins."
                              "Platform (a Body and a params(dt) function)")
    elif not callable(obj):
        raise PluginError(f"plugin {source}: {what} {name!r} is not callable")
    return Found(name, obj, source)


def describe_error(e: BaseException) -> str:
    """An exception on one line: its type and message."""
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text}" if text else type(e).__name__
