"""Wire types of the swarm: one msgspec Struct per message, which is at once its Python type,
its strict msgpack decoder, its encoder and the JSON Schema of its MCAP channel.

Every payload is a msgpack map with the schema version under `v` (the Struct's tag, so it is
packed first and a decoder takes no other value). Decoding is strict: a payload that does not
match its schema raises `DecodeError` naming the field (the receiver counts and drops it; it
never crashes a process). Unknown fields are refused, sizes are bounded so that a hostile
sample cannot cost memory, and floats must be finite: the bounds +-DBL_MAX on every float are
what msgspec checks for free, and NaN fails every comparison.

Fields are annotated as they are on the wire. Two kinds of field are handed to Python in a
friendlier form: maps keyed by robot id (Truth.robots, a team's rows) have int keys in Python
and decimal strings on the wire, and WorldInfo.obstacles and FormationMsg.teams are dicts (as
the code that reads them has always had them), checked against their Structs on the way in.
"""

from __future__ import annotations

import functools
import sys
from typing import Annotated, Any, ClassVar

import msgpack
import msgspec
from msgspec import Meta, Struct
from msgspec.structs import force_setattr

from swarm.shapes import ShapeError, check_obstacle

SCHEMA_VERSION = 1
MAX_PAYLOAD = 1 << 20  # bytes; no message of ours comes near this
MAX_ARRAY = 4096  # IR rays, robots, obstacles, attractors: all far below
MAX_STR = 256  # names, modes, kinds; a formation file's path may be longer (MAX_PATH)
MAX_PATH = 4096


class DecodeError(ValueError):
    """A payload that does not match its schema."""


# --- field types ---------------------------------------------------------------------------

_BIG = sys.float_info.max
Finite = Annotated[float, Meta(ge=-_BIG, le=_BIG)]
Str = Annotated[str, Meta(max_length=MAX_STR)]
Pair = tuple[Finite, Finite]
Floats = Annotated[tuple[Finite, ...], Meta(max_length=MAX_ARRAY)]
# the digits are checked where the keys become ints (_id_keys): a pattern would be re-run per
# key and cost a Truth of 6 robots more than the rest of its decoding
RobotKey = Annotated[str, Meta(min_length=1, max_length=9, extra_json_schema={
    "pattern": "^[0-9]{1,9}$", "description": "a robot id, as a decimal string"})]
Row = tuple[int, Finite, Finite]  # (leader, dpsi, l); leader 0 for the lead robot
Scalar = None | bool | int | Finite | Str
ScalarMap = Annotated[dict[Str, Scalar], Meta(max_length=MAX_ARRAY)]


# --- packing -------------------------------------------------------------------------------


def _item(x: Any) -> Any:
    """What the encoder cannot pack itself: numpy scalars become Python ones (np.float64 is a
    float already; np.float32, np.int64, np.bool_ are not); anything else is an error."""
    if hasattr(x, "item") and callable(x.item):
        return x.item()
    raise TypeError(f"cannot serialize {type(x).__name__}")


_ENC = msgspec.msgpack.Encoder(enc_hook=_item)


def pack(obj: Any) -> bytes:
    """A plain map (control requests and replies), packed as msgpack."""
    return msgpack.packb(obj, use_bin_type=True, default=_item)


def unpack(payload: bytes) -> Any:
    """A plain map, bounded as the Structs are: for replies and a quick look at a payload."""
    if len(payload) > MAX_PAYLOAD:
        raise DecodeError("payload too large")
    try:
        return msgpack.unpackb(
            payload,
            raw=False,
            strict_map_key=False,
            max_array_len=MAX_ARRAY,
            max_map_len=MAX_ARRAY,
            max_str_len=MAX_PATH,
            max_bin_len=0,
            max_ext_len=0,
        )
    except Exception as e:  # msgpack raises several unrelated types
        raise DecodeError(f"not msgpack: {e.__class__.__name__}") from None


def _plain(x: Any) -> Any:
    if isinstance(x, tuple | list):
        return [_plain(e) for e in x]
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if hasattr(x, "item") and callable(x.item):  # numpy scalars
        return x.item()
    return x


_FINITE = (f"Expected `float` >= {-_BIG!r}", f"Expected `float` <= {_BIG!r}")


def _explain(what: str, e: Exception) -> str:
    """msgspec's message, led by the field it is about: 'Cmd.speed: Expected a finite number'."""
    if isinstance(e, RecursionError):
        return f"{what}: nested too deep"
    text, _, where = str(e).partition(" - at ")
    for bound in _FINITE:
        text = text.replace(bound, "Expected a finite number")
    if not where:
        return f"{what}: {text}"
    return f"{where.replace('`', '').replace('$', what)}: {text}"


def _decode(decoder: msgspec.msgpack.Decoder, payload: Any, what: str) -> Any:
    if len(payload) > MAX_PAYLOAD:
        raise DecodeError(f"{what}: payload too large")
    try:
        return decoder.decode(payload)
    # besides its own: RecursionError skipping a deep value, UnicodeDecodeError (a ValueError)
    # for a bad string before msgspec 0.19
    except (msgspec.DecodeError, ValueError, RecursionError) as e:
        raise DecodeError(_explain(what, e)) from None


# --- base ----------------------------------------------------------------------------------


class _NoVersion(Struct, frozen=True, tag_field="v", tag=0):
    """Decoded alongside each message only so that `v` is required: msgspec takes a missing tag
    for the right one when it decodes a single Struct, and insists on it in a union."""


class Message(Struct, frozen=True, forbid_unknown_fields=True, tag_field="v", tag=SCHEMA_VERSION):
    """Base of every wire type."""

    _decoders: ClassVar[dict[type, msgspec.msgpack.Decoder]] = {}

    def to_wire(self) -> bytes:
        return _ENC.encode(self)

    def to_dict(self) -> dict:
        """The wire form as plain Python: pack(to_dict()) gives the bytes to_wire gives."""
        d = {"v": SCHEMA_VERSION}
        for name in self.__struct_fields__:
            d[name] = _plain(getattr(self, name))
        return d

    @classmethod
    def _decoder(cls) -> msgspec.msgpack.Decoder:
        dec = Message._decoders.get(cls)
        if dec is None:
            dec = Message._decoders[cls] = msgspec.msgpack.Decoder(cls | _NoVersion)
        return dec

    @classmethod
    def from_wire(cls, payload: bytes):
        msg = _decode(cls._decoder(), payload, cls.__name__)
        if type(msg) is not cls:
            raise DecodeError(f"{cls.__name__}.v: schema version 0, want {SCHEMA_VERSION}")
        return msg._python()

    @classmethod
    def from_dict(cls, d: Any):
        """The message from its wire form as plain Python (to_dict's output), as strictly as
        from_wire: it is packed and decoded."""
        try:
            payload = msgpack.packb(d, use_bin_type=True)
        except Exception as e:  # an object msgpack cannot pack is no wire form either
            raise DecodeError(f"{cls.__name__}: not a plain map ({e.__class__.__name__})") from None
        return cls.from_wire(payload)

    def _python(self):
        """The decoded message in the form the rest of the code uses (see the module's doc)."""
        return self


def _id_keys(d: dict, where: str) -> dict:
    """A map keyed by robot ids in decimal strings, keyed by the ids."""
    out = {}
    for k, v in d.items():
        if not (k.isascii() and k.isdigit()):
            raise DecodeError(f"{where}: a robot id key is a decimal string, got {k!r}")
        out[int(k)] = v
    return out


# --- the messages --------------------------------------------------------------------------


class Sensors(Message):
    """World -> robot: what its sensors read at tick `tick` (time `t`)."""

    tick: int
    t: Finite
    dt: Finite
    ir: Floats  # metres; the platform's range where nothing is seen
    odom: Pair  # (distance travelled, heading change) since the last tick
    # vision mode: the robots its camera sees, each (id tag, distance, bearing in the robot
    # frame); the follower picks its leader's tag out of them
    blobs: Annotated[tuple[tuple[int, Finite, Finite], ...], Meta(max_length=MAX_ARRAY)] = ()
    fver: int | None = None  # lockstep: the version of S in force at this tick
    halt: bool = False  # the robot's motors have failed (`swarm stop`): it cannot move
    # realtime: (distance, heading change) summed since the start, as wheel encoders count:
    # a sample that never comes (a link cut, a router restarted) costs dead reckoning
    # nothing. Not sent when None (lockstep, whose samples all come): the bytes stay as they were
    enc: Pair | None = None

    def to_wire(self) -> bytes:
        if self.enc is None:
            return _ENC.encode(_SensorsWire(self.tick, self.t, self.dt, self.ir, self.odom,
                                            self.blobs, self.fver, self.halt))
        return _ENC.encode(self)

    def to_dict(self) -> dict:
        d = super().to_dict()
        if self.enc is None:
            del d["enc"]
        return d


class _SensorsWire(Message):
    """Sensors without `enc`, for the wire: the fields in the same order, so the same bytes."""

    tick: int
    t: Finite
    dt: Finite
    ir: Floats
    odom: Pair
    blobs: Annotated[tuple[tuple[int, Finite, Finite], ...], Meta(max_length=MAX_ARRAY)] = ()
    fver: int | None = None
    halt: bool = False


class Cmd(Message):
    """Robot -> world: path velocity and turning rate for tick `tick`."""

    tick: int
    speed: Finite  # m/s
    omega: Finite  # rad/s


class Pose(Message):
    """Robot -> its followers: its own pose estimate (the radio broadcast)."""

    tick: int
    t: Finite
    x: Finite
    y: Finite
    phi: Finite
    speed: Finite


class State(Message):
    """Robot -> recorder: its behaviour variables at tick `tick`."""

    tick: int
    t: Finite
    phi: Finite  # heading (own estimate; in vision mode a private integration)
    speed: Finite
    omega: Finite
    mode: Str  # "lead", "column", "oblique", "line", "wander", "stopped", "idle"
    leader: int  # 0 for the lead robot
    obstacle: bool  # gamma_obs: heading inside a repulsion range, eq. (24) in force
    u_obs: Finite  # obstacle potential (25) at the current heading
    v_des: Finite  # the attractor of the path velocity in force
    attractors: Floats  # stable fixed points of the heading dynamics (rad)
    repellers: Floats
    psi: Finite | None = None  # direction of its leader (or target)
    l: Finite | None = None  # distance to its leader (or target)


class Truth(Message):
    """World -> recorder: true state at tick `tick`: robots {id: (x, y, phi, v)}, obstacle centres."""

    tick: int
    t: Finite
    robots: Annotated[dict[RobotKey, tuple[Finite, Finite, Finite, Finite]], Meta(max_length=MAX_ARRAY)]
    obstacles: Annotated[tuple[Pair, ...], Meta(max_length=MAX_ARRAY)] = ()

    def to_wire(self) -> bytes:
        return _ENC.encode(msgspec.structs.replace(
            self, robots={str(k): v for k, v in self.robots.items()}))

    def _python(self):
        force_setattr(self, "robots", _id_keys(self.robots, "Truth.robots"))
        return self


# an obstacle of WorldInfo, by its "kind" (world/obstacles.py checks the geometry further)
class _Shape(Struct, frozen=True, forbid_unknown_fields=True, tag_field="kind"):
    pass


class Circle(_Shape, tag="circle"):
    """A disc."""

    center: Pair
    radius: Finite
    velocity: Pair = (0.0, 0.0)


class Rect(_Shape, tag="rect"):
    """A rectangle of `size` (width, height) turned by `angle` about its centre."""

    center: Pair
    size: Pair
    angle: Finite = 0.0
    velocity: Pair = (0.0, 0.0)


class Polygon(_Shape, tag="polygon"):
    """A simple polygon, its vertices in order."""

    points: Annotated[tuple[Pair, ...], Meta(max_length=MAX_ARRAY)]
    velocity: Pair = (0.0, 0.0)


def _shape_dict(s: _Shape) -> dict:
    d = {"kind": s.__struct_config__.tag}
    for name in s.__struct_fields__:
        d[name] = getattr(s, name)
    return d


class WorldInfo(Message):
    """World -> all, on start and on change: the static description of the arena."""

    t: Finite
    robot: Str  # platform name ("paper-sim", "khepera", "gusmao")
    diameter: Finite
    sensing: Str  # "radio" or "vision"
    clock: Str
    dt: Finite
    robots: Annotated[tuple[int, ...], Meta(max_length=MAX_ARRAY)]
    # dicts in Python: {"kind", "center", "size"|"radius"|"points", "angle" (rect), "velocity"}
    obstacles: Annotated[tuple[Circle | Rect | Polygon, ...], Meta(max_length=MAX_ARRAY)]
    # sha256 (hex) of the key the world's closing report will carry (swarm/run_seal.py)
    seal: Str | None = None

    def _python(self):
        obstacles = tuple(_shape_dict(s) for s in self.obstacles)
        for i, d in enumerate(obstacles, 1):  # the scenario loader's geometry rules, numbered as there
            try:
                check_obstacle(d, f"WorldInfo.obstacles[{i}]")
            except ShapeError as e:
                raise DecodeError(str(e)) from None
        force_setattr(self, "obstacles", obstacles)
        return self


class Team(Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """One team of a FormationMsg: its lead robot, the lead's target, and its rows of S."""

    lead: int
    target: Pair | None = None
    rows: Annotated[dict[RobotKey, Row], Meta(max_length=MAX_ARRAY)]  # {id: (leader, dpsi, l)}
    name: Str | None = None


class FormationMsg(Message):
    """Supervisor -> all: the formation matrix in force, versioned; robots ignore older ones."""

    version: int
    # dicts in Python: {"lead": id, "target": (x, y)|None, "rows": {id: (L, dpsi, l)}, "name"},
    # packed as they are given (the supervisor's bytes stay as they were)
    teams: Annotated[tuple[Team, ...], Meta(max_length=MAX_ARRAY)]
    epoch: int | None = None  # the start id of the supervisor that issued it; not sent when None

    def to_dict(self) -> dict:
        d = {"v": SCHEMA_VERSION, "version": self.version, "teams": _plain(self.teams)}
        if self.epoch is not None:
            d["epoch"] = self.epoch
        return d

    def to_wire(self) -> bytes:
        return _ENC.encode(self.to_dict())

    def _python(self):
        force_setattr(self, "teams", tuple(
            {"lead": t.lead, "target": t.target, "rows": _id_keys(t.rows, f"FormationMsg.teams[{i}].rows"),
             "name": t.name} for i, t in enumerate(self.teams)))
        return self

    def row_of(self, rid: int) -> tuple[dict, tuple[int, float, float]] | None:
        for team in self.teams:
            if rid in team["rows"]:
                return team, team["rows"][rid]
        return None


RUN_END = "world_stats"  # the Event kind of the world's closing report (its info: the run's stats)


class Event(Message):
    """Any -> recorder: something happened (robot up/lost, S changed, collision, error).
    On the wire `info` is flattened into the map: any other field is a detail (a scalar)."""

    t: Finite
    kind: Str
    robot: int | None = None
    info: ScalarMap = msgspec.field(default_factory=dict)

    _KNOWN: ClassVar[tuple[str, ...]] = ("v", "t", "kind", "robot")

    def ends_run(self) -> bool:
        """The world's closing report: after it, robots are shut down, not failing."""
        return self.kind == RUN_END and self.robot is None

    def to_dict(self) -> dict:
        d = {"v": SCHEMA_VERSION, "t": self.t, "kind": self.kind, "robot": self.robot}
        d.update({k: _plain(v) for k, v in self.info.items() if k not in d})
        return d

    def to_wire(self) -> bytes:
        return _ENC.encode(self.to_dict())

    @classmethod
    def from_wire(cls, payload: bytes):
        # the whole map as bounded scalars, then its known fields against the Struct
        try:
            d = _decode(_EVENT_MAP, payload, "Event")
        except DecodeError as e:
            raise DecodeError(_event_field(payload) or str(e)) from None
        head = {k: d.pop(k) for k in cls._KNOWN if k in d}
        try:
            msg = msgspec.convert(head, cls | _NoVersion)
        except msgspec.ValidationError as e:
            raise DecodeError(_explain("Event", e)) from None
        if type(msg) is not cls:
            raise DecodeError(f"Event.v: schema version 0, want {SCHEMA_VERSION}")
        force_setattr(msg, "info", d)
        return msg


_EVENT_MAP = msgspec.msgpack.Decoder(ScalarMap)
_SCALAR = msgspec.msgpack.Decoder(Scalar)


def _event_field(payload: bytes) -> str | None:
    """Which detail of a bad Event is bad (msgspec names a map's values only as `[...]`)."""
    try:
        d = msgpack.unpackb(payload, raw=False, strict_map_key=False, max_array_len=MAX_ARRAY,
                            max_map_len=MAX_ARRAY, max_str_len=MAX_PATH, max_bin_len=MAX_STR,
                            max_ext_len=0)
    except Exception:  # noqa: BLE001 - not msgpack at all: msgspec's message says so
        return None
    if not isinstance(d, dict):
        return None
    for k, v in d.items():
        if not isinstance(k, str) or len(k) > MAX_STR:
            return f"Event: a detail's name must be a short string, got {str(k)[:40]!r}"
        try:
            _SCALAR.decode(msgpack.packb(v, use_bin_type=True))
        except (msgspec.DecodeError, ValueError, TypeError, RecursionError) as e:
            return _explain(f"Event.{k}", e)
    return None


class Control(Message):
    """Supervisor -> robot: "stop" (halt, stay alive), "resume", "exit" (crash on purpose), or
    "remove" (for the world: take the robot's body out of the arena; sent before "exit")."""

    order: Str


CONTROL_ORDERS = ("stop", "resume", "exit", "remove")  # a Control with any other order is junk


# --- control-plane requests (the CLI, the world and the live view -> the supervisor) ---------
# Plain maps tagged by "op", without a schema version (as they always were). Ids are strict
# integers: true, 2.9 and "3" are refused, naming the field.


class Request(Struct, frozen=True, forbid_unknown_fields=True, tag_field="op"):
    """Base of the supervisor's control requests."""

    def to_wire(self) -> bytes:
        return _ENC.encode(self)


class Kill(Request, tag="kill", omit_defaults=True):
    """Make robot `id` fail as a crashed process does; with `remove` its body leaves the arena."""

    id: int
    remove: bool = False


class Stop(Request, tag="stop"):
    """Halt robot `id` (its motors fail), alive."""

    id: int


class Resume(Request, tag="resume"):
    """Let a stopped robot `id` move again."""

    id: int


class SetFormation(Request, tag="formation"):
    """Put team `team` into a formation: a preset or generator name, a TOML file the
    supervisor can read, or rows [[leader, dpsi, l], ...] for robots 1..n."""

    spec: Annotated[str, Meta(min_length=1, max_length=MAX_PATH)] | Annotated[
        tuple[Row, ...], Meta(min_length=1, max_length=MAX_ARRAY)]
    team: int = 1


class Status(Request, tag="status"):
    """The swarm's status: S version, formation errors, each robot's row and errors."""


class RunEvent(Request, tag="event"):
    """Carry out scenario event `index` (the lockstep world asks when it is due)."""

    index: Annotated[int, Meta(ge=0)]


class StallCheck(Request, tag="stall"):
    """Look for followers held away from their slots on the truth of tick `tick` - 1, and
    match them to slots again (the lockstep world asks at fixed ticks, so runs repeat)."""

    tick: Annotated[int, Meta(ge=0)]


REQUESTS = (Kill, Stop, Resume, SetFormation, Status, RunEvent, StallCheck)
_REQUEST = msgspec.msgpack.Decoder(Kill | Stop | Resume | SetFormation | Status | RunEvent | StallCheck)


def decode_request(payload: bytes) -> Request:
    """A control request, or DecodeError naming the bad field ('request.id: Expected `int`...')."""
    return _decode(_REQUEST, payload, "request")


# --- JSON Schemas, for the recorder (one per channel) and the fuzzers -------------------------


def _inline(node: Any, defs: dict) -> Any:
    """The schema with every $ref replaced by its definition (none of ours is recursive), so
    that each channel's schema stands alone, and without OpenAPI's `discriminator` (not JSON
    Schema: a strict validator refuses it; the tag's `enum` in each branch says the same)."""
    if isinstance(node, dict):
        ref = node.get("$ref")
        if ref is not None:
            return _inline(defs[ref.rsplit("/", 1)[-1]], defs)
        return {k: _inline(v, defs) for k, v in node.items() if k != "discriminator"}
    if isinstance(node, list):
        return [_inline(e, defs) for e in node]
    return node


@functools.cache  # msgspec takes milliseconds to build one; the recorder asks for each new key
def json_schema(cls: type) -> dict:
    """The JSON Schema of a wire type, from its Struct: every field typed and bounded (shared:
    do not change it)."""
    (top,), defs = msgspec.json.schema_components([cls])
    out = {"$schema": "https://json-schema.org/draft/2020-12/schema", **_inline(top, defs)}
    out["description"] = (cls.__doc__ or "").strip().splitlines()[0]
    if cls is Event:  # the details are flattened into the map
        props = out["properties"]
        del props["info"]
        out["additionalProperties"] = _inline(msgspec.json.schema(Scalar), {})
        out["description"] += " Any other field is a detail: a scalar."
    return out


# key suffix -> wire type, for the channel's schema
FAMILIES: list[tuple[str, type[Message]]] = [
    ("/sensors", Sensors), ("/cmd", Cmd), ("/pose", Pose), ("/state", State),
    ("/control", Control), ("world/truth", Truth), ("world/info", WorldInfo),
    ("/formation", FormationMsg), ("/event", Event),
]


def family(key: str) -> type[Message] | None:
    for suffix, cls in FAMILIES:
        if key.endswith(suffix):
            return cls
    return None
