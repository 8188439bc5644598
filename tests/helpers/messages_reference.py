"""The hand-written wire checkers and encoder that swarm/messages.py had before its msgspec
Structs, kept as they were (less their fast paths, which only ever agreed with them): the
reference the Structs are held to in tests/test_messages_fast.py (same bytes out, the same
messages in, refusing at least what these refused). Not a test module itself.

Every payload is a msgpack map with a schema version under `v`. Decoding is strict: a
payload that does not match its schema raises `DecodeError` (the receiver counts and drops
it; it never crashes a process). Limits on sizes keep a hostile sample from costing memory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

import msgpack

SCHEMA_VERSION = 1
MAX_PAYLOAD = 1 << 20  # bytes; no message of ours comes near this
MAX_ARRAY = 4096  # IR rays, robots, obstacles, attractors: all far below


class DecodeError(ValueError):
    """A payload that does not match its schema."""


# --- field checkers: each takes the raw value and returns the typed value or raises -------


def _int(x: Any) -> int:
    if isinstance(x, bool) or not isinstance(x, int):
        raise DecodeError(f"expected an integer, got {type(x).__name__}")
    return x


def _float(x: Any) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float):
        raise DecodeError(f"expected a number, got {type(x).__name__}")
    x = float(x)
    if not math.isfinite(x):
        raise DecodeError("expected a finite number")
    return x


def _str(x: Any) -> str:
    if not isinstance(x, str) or len(x) > 256:
        raise DecodeError("expected a short string")
    return x


def _bool(x: Any) -> bool:
    if not isinstance(x, bool):
        raise DecodeError("expected a boolean")
    return x


def _floats(x: Any) -> tuple[float, ...]:
    if not isinstance(x, list | tuple) or len(x) > MAX_ARRAY:
        raise DecodeError("expected a list of numbers")
    return tuple(_float(e) for e in x)


def _pair(x: Any) -> tuple[float, float]:
    t = _floats(x)
    if len(t) != 2:
        raise DecodeError("expected two numbers")
    return t  # type: ignore[return-value]


def _blob(x: Any) -> tuple[int, float, float]:
    if not isinstance(x, list | tuple) or len(x) != 3:
        raise DecodeError("expected (tag, distance, bearing)")
    return (_int(x[0]), _float(x[1]), _float(x[2]))


def _optional(check):
    def f(x: Any):
        return None if x is None else check(x)

    return f


def _map_of(key_check, value_check):
    def f(x: Any) -> dict:
        if not isinstance(x, dict) or len(x) > MAX_ARRAY:
            raise DecodeError("expected a map")
        return {key_check(k): value_check(v) for k, v in x.items()}

    return f


def _id_key(k: Any) -> int:
    if not isinstance(k, str) or not k.isdigit() or len(k) > 9:
        raise DecodeError("expected a robot id as a decimal string key")
    return int(k)


def _list_of(check):
    def f(x: Any) -> tuple:
        if not isinstance(x, list | tuple) or len(x) > MAX_ARRAY:
            raise DecodeError("expected a list")
        return tuple(check(e) for e in x)

    return f


def _scalar(x: Any):
    if x is None or isinstance(x, bool | int | str):
        return x if not isinstance(x, str) else _str(x)
    return _float(x)


_ANY_SCALAR_MAP = _map_of(_str, _scalar)


def _floats_sized(n: int):
    def f(x: Any):
        t = _floats(x)
        if len(t) != n:
            raise DecodeError(f"expected {n} numbers")
        return t

    return f


# --- base ----------------------------------------------------------------------------------


def pack(obj: dict) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


def _item(x: Any) -> Any:
    """msgpack's fallback for what it cannot pack itself: numpy scalars become Python ones
    (what `_plain` does), anything else is an error as before."""
    if hasattr(x, "item") and callable(x.item):
        return x.item()
    raise TypeError(f"cannot serialize {type(x).__name__}")




def unpack(payload: bytes) -> Any:
    if len(payload) > MAX_PAYLOAD:
        raise DecodeError("payload too large")
    try:
        return msgpack.unpackb(
            payload,
            raw=False,
            strict_map_key=False,
            max_array_len=MAX_ARRAY,
            max_map_len=MAX_ARRAY,
            max_str_len=4096,
            max_bin_len=0,
            max_ext_len=0,
        )
    except Exception as e:  # msgpack raises several unrelated types
        raise DecodeError(f"not msgpack: {e.__class__.__name__}") from None


class Message:
    """Base of every wire type. Subclasses are frozen dataclasses with a SPEC of checkers."""

    SPEC: ClassVar[dict[str, Any]]
    OPTIONAL: ClassVar[frozenset[str]] = frozenset()
    # fields that hold maps (whose keys go on the wire as strings): to_wire takes them
    # through _plain, or, for KEYED ones (a flat map of scalars or tuples), turns only
    # their keys; every other field is packed as it is, with the same bytes
    MAPS: ClassVar[frozenset[str]] = frozenset()
    KEYED: ClassVar[frozenset[str]] = frozenset()

    def to_dict(self) -> dict:
        d = {"v": SCHEMA_VERSION}
        for f in fields(self):  # type: ignore[arg-type]
            d[f.name] = _plain(getattr(self, f.name))
        return d

    def to_wire(self) -> bytes:
        """The same bytes as pack(to_dict()), for less: tuples and numpy scalars go to
        msgpack as they are (a tuple packs as a list does; `_item` turns the scalars)."""
        cls = type(self)
        names = cls.__dict__.get("_names")
        if names is None:
            names = tuple(f.name for f in fields(cls))  # type: ignore[arg-type]
            cls._names = names
        d = {"v": SCHEMA_VERSION}
        maps, keyed = cls.MAPS, cls.KEYED
        for name in names:
            x = getattr(self, name)
            if name in keyed:
                x = {str(k): v for k, v in x.items()}
            elif name in maps:
                x = _plain(x)
            d[name] = x
        return msgpack.packb(d, use_bin_type=True, default=_item)

    @classmethod
    def from_dict(cls, d: Any):
        if not isinstance(d, dict):
            raise DecodeError(f"{cls.__name__}: expected a map")
        if d.get("v") != SCHEMA_VERSION:
            raise DecodeError(f"{cls.__name__}: schema version {d.get('v')!r}, want {SCHEMA_VERSION}")
        extra = set(d) - set(cls.SPEC) - {"v"}
        if extra:
            raise DecodeError(f"{cls.__name__}: unknown field {sorted(map(str, extra))[0]!r}")
        kw = {}
        for name, check in cls.SPEC.items():
            if name not in d:
                if name in cls.OPTIONAL:
                    continue
                raise DecodeError(f"{cls.__name__}: missing field {name!r}")
            try:
                kw[name] = check(d[name])
            except DecodeError as e:
                raise DecodeError(f"{cls.__name__}.{name}: {e}") from None
        return cls(**kw)

    @classmethod
    def from_wire(cls, payload: bytes):
        return cls.from_dict(unpack(bytes(payload)))



def _plain(x: Any) -> Any:
    if isinstance(x, tuple | list):
        return [_plain(e) for e in x]
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if hasattr(x, "item") and callable(x.item):  # numpy scalars
        return x.item()
    return x


# --- the messages --------------------------------------------------------------------------


@dataclass(frozen=True)
class Sensors(Message):
    """World -> robot: what its sensors read at tick `tick` (time `t`)."""

    tick: int
    t: float
    dt: float
    ir: tuple[float, ...]  # metres; the platform's range where nothing is seen
    odom: tuple[float, float]  # (distance travelled, heading change) since the last tick
    # the camera's blobs (id tag, distance, bearing); this replaced the world's pick of the
    # leader's (distance, bearing), `vision`, on purpose: the follower picks its leader's tag
    blobs: tuple[tuple[int, float, float], ...] = ()
    fver: int | None = None  # lockstep: the version of S in force at this tick
    halt: bool = False  # the robot's motors have failed (`swarm stop`): it cannot move

    SPEC: ClassVar = {
        "tick": _int, "t": _float, "dt": _float, "ir": _floats, "odom": _pair,
        "blobs": _list_of(_blob), "fver": _optional(_int), "halt": _bool,
    }
    OPTIONAL: ClassVar = frozenset({"blobs", "fver", "halt"})



@dataclass(frozen=True)
class Cmd(Message):
    """Robot -> world: path velocity and turning rate for tick `tick`."""

    tick: int
    speed: float  # m/s
    omega: float  # rad/s

    SPEC: ClassVar = {"tick": _int, "speed": _float, "omega": _float}



@dataclass(frozen=True)
class Pose(Message):
    """Robot -> its followers: its own pose estimate (the radio broadcast)."""

    tick: int
    t: float
    x: float
    y: float
    phi: float
    speed: float

    SPEC: ClassVar = {"tick": _int, "t": _float, "x": _float, "y": _float, "phi": _float,
                      "speed": _float}



@dataclass(frozen=True)
class State(Message):
    """Robot -> recorder: its behaviour variables at tick `tick`."""

    tick: int
    t: float
    phi: float  # heading (own estimate; in vision mode a private integration)
    speed: float
    omega: float
    mode: str  # "lead", "column", "oblique", "line", "wander", "stopped", "idle"
    leader: int  # 0 for the lead robot
    obstacle: bool  # gamma_obs: heading inside a repulsion range, eq. (24) in force
    u_obs: float  # obstacle potential (25) at the current heading
    v_des: float  # the attractor of the path velocity in force
    attractors: tuple[float, ...]  # stable fixed points of the heading dynamics (rad)
    repellers: tuple[float, ...]
    psi: float | None = None  # direction of its leader (or target)
    l: float | None = None  # distance to its leader (or target)

    SPEC: ClassVar = {
        "tick": _int, "t": _float, "phi": _float, "speed": _float, "omega": _float,
        "mode": _str, "leader": _int, "obstacle": _bool, "u_obs": _float, "v_des": _float,
        "attractors": _floats, "repellers": _floats, "psi": _optional(_float),
        "l": _optional(_float),
    }
    OPTIONAL: ClassVar = frozenset({"psi", "l"})


@dataclass(frozen=True)
class Truth(Message):
    """World -> recorder: true state at tick `tick`: robots {id: (x, y, phi, v)}, obstacle centres."""

    tick: int
    t: float
    robots: dict[int, tuple[float, float, float, float]]
    obstacles: tuple[tuple[float, float], ...] = ()

    SPEC: ClassVar = {
        "tick": _int, "t": _float, "robots": _map_of(_id_key, _floats_sized(4)),
        "obstacles": _list_of(_pair),
    }
    OPTIONAL: ClassVar = frozenset({"obstacles"})
    KEYED: ClassVar = frozenset({"robots"})



def _obstacle(x: Any) -> dict:
    d = _map_of(_str, lambda v: v)(x)
    kind = _str(d.get("kind"))
    out: dict[str, Any] = {"kind": kind}
    if kind == "circle":
        out["center"], out["radius"] = _pair(d.get("center")), _float(d.get("radius"))
    elif kind == "rect":
        out["center"], out["size"] = _pair(d.get("center")), _pair(d.get("size"))
        out["angle"] = _float(d.get("angle", 0.0))
    elif kind == "polygon":
        out["points"] = _list_of(_pair)(d.get("points"))
    else:
        raise DecodeError(f"unknown obstacle kind {kind!r}")
    out["velocity"] = _pair(d.get("velocity", (0.0, 0.0)))
    return out


@dataclass(frozen=True)
class WorldInfo(Message):
    """World -> all, on start and on change: the static description of the arena."""

    t: float
    robot: str  # platform name ("paper-sim", "khepera", "gusmao")
    diameter: float
    sensing: str  # "radio" or "vision"
    clock: str
    dt: float
    robots: tuple[int, ...]
    obstacles: tuple[dict, ...]  # {"kind", "center", "size"|"radius"|"points", "velocity"}
    seal: str | None = None  # sha256 of the key of the world's closing report

    SPEC: ClassVar = {
        "t": _float, "robot": _str, "diameter": _float, "sensing": _str, "clock": _str,
        "dt": _float, "robots": _list_of(_int), "obstacles": _list_of(_obstacle),
        "seal": _optional(_str),
    }
    OPTIONAL: ClassVar = frozenset({"seal"})
    MAPS: ClassVar = frozenset({"obstacles"})


def _row(x: Any) -> tuple[int, float, float]:
    if not isinstance(x, list | tuple) or len(x) != 3:
        raise DecodeError("a row is [leader, dpsi, l]")
    return (_int(x[0]), _float(x[1]), _float(x[2]))


def _team(x: Any) -> dict:
    d = _map_of(_str, lambda v: v)(x)
    extra = set(d) - {"lead", "target", "rows", "name"}
    if extra:
        raise DecodeError(f"unknown team field {sorted(extra)[0]!r}")
    return {
        "lead": _int(d.get("lead")),
        "target": _optional(_pair)(d.get("target")),
        "rows": _map_of(_id_key, _row)(d.get("rows")),
        "name": _optional(_str)(d.get("name")),
    }


@dataclass(frozen=True)
class FormationMsg(Message):
    """Supervisor -> all: the formation matrix in force, versioned; robots ignore older ones."""

    version: int
    teams: tuple[dict, ...]  # {"lead": id, "target": (x, y)|None, "rows": {id: (L, dpsi, l)}, "name"}

    SPEC: ClassVar = {"version": _int, "teams": _list_of(_team)}
    MAPS: ClassVar = frozenset({"teams"})

    def row_of(self, rid: int) -> tuple[dict, tuple[int, float, float]] | None:
        for team in self.teams:
            if rid in team["rows"]:
                return team, team["rows"][rid]
        return None


@dataclass(frozen=True)
class Event(Message):
    """Any -> recorder: something happened (robot up/lost, S changed, collision, error)."""

    t: float
    kind: str
    robot: int | None = None
    info: dict = field(default_factory=dict)  # scalar details, flattened on the wire

    SPEC: ClassVar = {"t": _float, "kind": _str, "robot": _optional(_int)}
    OPTIONAL: ClassVar = frozenset({"robot"})

    def to_wire(self) -> bytes:
        return pack(self.to_dict())

    def to_dict(self) -> dict:
        d = {"v": SCHEMA_VERSION, "t": self.t, "kind": self.kind, "robot": self.robot}
        d.update({k: _plain(v) for k, v in self.info.items() if k not in d})
        return d

    @classmethod
    def from_dict(cls, d: Any):
        if not isinstance(d, dict):
            raise DecodeError("Event: expected a map")
        if d.get("v") != SCHEMA_VERSION:
            raise DecodeError(f"Event: schema version {d.get('v')!r}, want {SCHEMA_VERSION}")
        for name in ("t", "kind"):
            if name not in d:
                raise DecodeError(f"Event: missing field {name!r}")
        try:
            rest = _ANY_SCALAR_MAP({k: v for k, v in d.items() if k not in ("v", "t", "kind", "robot")})
            return cls(t=_float(d["t"]), kind=_str(d["kind"]),
                       robot=_optional(_int)(d.get("robot")), info=rest)
        except DecodeError as e:
            raise DecodeError(f"Event: {e}") from None


@dataclass(frozen=True)
class Control(Message):
    """Supervisor -> robot: "stop" (halt, stay alive), "resume", "exit" (crash on purpose), or
    "remove" (for the world: take the robot's body out of the arena; sent before "exit")."""

    order: str

    SPEC: ClassVar = {"order": _str}




# The schema of each key family, for the recorder (JSON Schema per channel) and the fuzzers.
def json_schema(cls: type[Message]) -> dict:
    return {
        "title": cls.__name__,
        "type": "object",
        "description": (cls.__doc__ or "").strip().splitlines()[0],
        "properties": {"v": {"const": SCHEMA_VERSION}, **{n: {} for n in cls.SPEC}},
        "required": ["v", *[n for n in cls.SPEC if n not in cls.OPTIONAL]],
    }
