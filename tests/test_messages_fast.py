"""The msgspec Structs of swarm/messages.py change nothing on the wire and refuse at least what
the hand-written checkers they replaced refused (tests/helpers/messages_reference.py keeps those):
the same bytes out for any message, the same message in for any payload both accept, and
where only the old checkers accept, a refusal that is a deliberate tightening."""

from __future__ import annotations

import dataclasses
import math

import msgpack
import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm import messages as m
from swarm import shapes
from tests.helpers import messages_reference as ref
from tests.helpers.messages import GOOD, samples

FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)
FINITE = st.floats(allow_nan=False, allow_infinity=False, width=64)
INTS = st.integers(-2**63, 2**64 - 1)
SHORT = st.text(max_size=8)
SCALARS = st.one_of(FLOATS, st.integers(-2**40, 2**40), st.booleans(), st.none(),
                    st.text(max_size=5), st.lists(FINITE, max_size=3))


def fields_of(msg) -> dict:
    """A message's attributes, by name (a Struct's or a dataclass's alike)."""
    names = getattr(msg, "__struct_fields__", None) or [f.name for f in dataclasses.fields(msg)]
    return {n: getattr(msg, n) for n in names}


def same(new, old) -> bool:
    """The decoded messages are equal, containers' types included (tuples stay tuples)."""
    def norm(x):
        if isinstance(x, dict):
            return ("dict", tuple((k, norm(v)) for k, v in x.items()))
        if isinstance(x, list | tuple):
            return (type(x).__name__, tuple(norm(e) for e in x))
        return (type(x).__name__, x)
    a, b = fields_of(new), fields_of(old)
    if type(new).__name__ == "FormationMsg":
        assert a.pop("epoch") is None  # the new fields, absent from the reference
    if type(new).__name__ == "Sensors":
        assert a.pop("enc") is None
    return type(new).__name__ == type(old).__name__ and norm(a) == norm(b)


@pytest.mark.parametrize("i", range(len(samples(m))), ids=lambda i: type(samples(m)[i]).__name__)
def test_each_type_encodes_to_the_old_bytes_and_decodes_as_before(i):
    new, old = samples(m)[i], samples(ref)[i]
    wire = new.to_wire()
    assert wire == old.to_wire() == m.pack(new.to_dict()) == ref.pack(old.to_dict())
    back, old_back = type(new).from_wire(wire), type(old).from_wire(wire)
    assert same(back, old_back), (back, old_back)
    assert back == type(new).from_dict(m.unpack(wire))
    assert type(new).from_wire(back.to_wire()) == back  # (ints given for floats come back floats)


# --- random messages: the same bytes from both encoders, the same message from both decoders --

pair = st.tuples(FINITE, FINITE)
floats = st.lists(FINITE, max_size=12).map(tuple)
text = st.text(max_size=20)
ids = st.integers(0, 10**9 - 1)


def messages(mod):
    team = st.fixed_dictionaries({
        "lead": ids, "target": st.none() | pair,
        "rows": st.dictionaries(ids, st.tuples(ids, FINITE, FINITE), max_size=6), "name": st.none() | text})
    shape = st.one_of(
        st.fixed_dictionaries({"kind": st.just("circle"), "center": pair, "radius": FINITE,
                               "velocity": pair}),
        st.fixed_dictionaries({"kind": st.just("rect"), "center": pair, "size": pair, "angle": FINITE,
                               "velocity": pair}),
        st.fixed_dictionaries({"kind": st.just("polygon"), "points": st.lists(pair, max_size=5).map(tuple),
                               "velocity": pair}))
    scalar = st.one_of(st.none(), st.booleans(), INTS, FINITE, text)
    return st.one_of(
        st.builds(mod.Sensors, INTS, FINITE, FINITE, floats, pair,
                  st.lists(st.tuples(INTS, FINITE, FINITE), max_size=4).map(tuple),
                  st.none() | INTS, st.booleans()),
        st.builds(mod.Cmd, INTS, FINITE, FINITE),
        st.builds(mod.Pose, INTS, FINITE, FINITE, FINITE, FINITE, FINITE),
        st.builds(mod.State, INTS, FINITE, FINITE, FINITE, FINITE, text, INTS, st.booleans(), FINITE,
                  FINITE, floats, floats, st.none() | FINITE, st.none() | FINITE),
        st.builds(mod.Truth, INTS, FINITE, st.dictionaries(ids, st.tuples(*[FINITE] * 4), max_size=8),
                  st.lists(pair, max_size=4).map(tuple)),
        st.builds(mod.WorldInfo, FINITE, text, FINITE, text, text, FINITE,
                  st.lists(INTS, max_size=6).map(tuple), st.lists(shape, max_size=3).map(tuple),
                  st.none() | text),
        st.builds(mod.FormationMsg, INTS, st.lists(team, max_size=3).map(tuple)),
        st.builds(mod.Event, FINITE, text, st.none() | INTS,
                  st.dictionaries(text.filter(lambda k: k not in ("v", "t", "kind", "robot")), scalar,
                                  max_size=4)),
        st.builds(mod.Control, text),
    )


@settings(max_examples=400, deadline=None)
@given(messages(m))
def test_random_messages_encode_and_decode_as_before(new):
    old = _rebuild(new)
    wire = new.to_wire()
    assert wire == old.to_wire() == m.pack(new.to_dict()), new
    if isinstance(new, m.WorldInfo) and _bad_geometry(new.obstacles):
        with pytest.raises(m.DecodeError, match=r"WorldInfo.obstacles\[\d+\]"):
            m.WorldInfo.from_wire(wire)
        return
    assert same(type(new).from_wire(wire), type(old).from_wire(wire))


def _bad_geometry(obstacles) -> bool:
    """An obstacle the scenario loader's geometry rules refuse (a crossing polygon, a radius of
    0): refused on the wire now too, taken before."""
    for o in obstacles if isinstance(obstacles, list | tuple) else ():
        try:
            shapes.check_obstacle(o)
        except shapes.ShapeError:
            return True
        except Exception:
            return False
    return False


def _rebuild(new):
    """The reference module's message with the same arguments."""
    kw = fields_of(new)
    if kw.pop("epoch", None) is not None or kw.pop("enc", None) is not None:
        raise AssertionError("no epoch nor enc in the reference")
    return getattr(ref, type(new).__name__)(**kw)


# --- bad payloads: refused at least where the old checkers refused, with the field named ------

SHAPE_FIELDS = {"circle": {"kind", "center", "radius", "velocity"},
                "rect": {"kind", "center", "size", "angle", "velocity"},
                "polygon": {"kind", "points", "velocity"}}


def _tightened(cls, d) -> bool:
    """Refused now, taken before, on purpose: a schema version that only equals 1 (true, 1.0),
    or an obstacle with a field its kind does not have (the old checker dropped it)."""
    if not isinstance(d, dict):
        return False
    if type(d.get("v")) is not int:
        return True
    obstacles = d.get("obstacles") if cls is m.WorldInfo else None
    return isinstance(obstacles, list) and (any(
        isinstance(o, dict) and set(o) - SHAPE_FIELDS.get(o.get("kind"), set(o)) for o in obstacles)
        or _bad_geometry(obstacles))


def _both(cls, d):
    def run(f):
        try:
            return f()
        except Exception as e:  # noqa: BLE001
            return e
    payload = msgpack.packb(d, use_bin_type=True)
    return run(lambda: cls.from_wire(payload)), run(lambda: getattr(ref, cls.__name__).from_wire(payload))


def _mutate(data, d):
    for _ in range(data.draw(st.integers(1, 3))):  # replace, drop or add fields, or nested ones
        if not d:
            break
        what = data.draw(st.sampled_from(["replace", "drop", "add", "nested", "deep"]))
        key = data.draw(st.sampled_from(sorted(d)))
        if what == "replace":
            d[key] = data.draw(SCALARS)
        elif what == "drop":
            d.pop(key, None)
        elif what == "add":
            extra = ["extra", "blobs", "fver", "halt", "obstacles", "epoch", "info"]
            d[data.draw(st.sampled_from(extra))] = data.draw(SCALARS)
        elif isinstance(d.get(key), list) and what == "nested":
            d[key] = [data.draw(SCALARS) for _ in range(data.draw(st.integers(0, 5)))]
        elif isinstance(d.get(key), list) and d[key] and isinstance(d[key][0], dict):  # a team, a shape
            inner = dict(d[key][0])
            inner[data.draw(st.sampled_from(sorted(inner) + ["extra"]))] = data.draw(SCALARS)
            d[key] = [inner, *d[key][1:]]
        elif isinstance(d.get(key), dict):
            d[key] = {data.draw(st.sampled_from(["1", "x", "07", "1234567890", "", "-1"])):
                      [data.draw(FLOATS) for _ in range(data.draw(st.integers(3, 5)))]}
    return d


@settings(max_examples=600, deadline=None)
@given(cls=st.sampled_from(list(GOOD)), data=st.data())
def test_mutated_payloads_are_refused_at_least_as_before(cls, data):
    d = _mutate(data, dict(GOOD[cls]))
    new, old = _both(cls, d)
    assert not isinstance(new, Exception) or isinstance(new, m.DecodeError), (d, new)
    if cls is m.FormationMsg and "epoch" in d and not isinstance(new, Exception):
        # the one new field: taken where the rest is what the old checkers took
        assert new.epoch == d["epoch"]
        new = msgspec.structs.replace(new, epoch=None)
        old = _both(cls, {k: v for k, v in d.items() if k != "epoch"})[1]
    if not isinstance(new, Exception):
        assert not isinstance(old, Exception), (d, new, old)  # nothing the old checkers refused
        assert same(new, old), (d, new, old)
    elif not isinstance(old, Exception):
        assert _tightened(cls, d), (d, new, old)


@pytest.mark.parametrize("cls", list(GOOD), ids=lambda c: c.__name__)
def test_nan_and_infinities_are_refused_in_every_float_field(cls):
    d = GOOD[cls]
    for key, x in d.items():
        if isinstance(x, float):
            for bad in (math.nan, math.inf, -math.inf):
                with pytest.raises(m.DecodeError, match=f"{cls.__name__}.{key}: Expected a finite number"):
                    cls.from_wire(msgpack.packb({**d, key: bad}))
        elif isinstance(x, list) and x and isinstance(x[0], float):
            with pytest.raises(m.DecodeError, match=rf"{cls.__name__}\.{key}\[0\]: Expected a finite"):
                cls.from_wire(msgpack.packb({**d, key: [math.nan, *x[1:]]}))


def test_nested_floats_are_finite_too():
    tr = GOOD[m.Truth]
    with pytest.raises(m.DecodeError, match="finite"):
        m.Truth.from_wire(msgpack.packb({**tr, "robots": {"1": [0.0, math.inf, 0.0, 0.0]}}))
    with pytest.raises(m.DecodeError, match=r"FormationMsg.teams\[0\].rows\[...\]\[1\]: Expected a finite"):
        m.FormationMsg.from_dict({"v": 1, "version": 1,
                                  "teams": [{"lead": 1, "rows": {"2": [1, math.nan, 1]}}]})
    with pytest.raises(m.DecodeError, match=r"WorldInfo.obstacles\[0\].radius: Expected a finite"):
        m.WorldInfo.from_dict({**GOOD[m.WorldInfo], "obstacles": [
            {"kind": "circle", "center": [0, 0], "radius": math.inf}]})
    with pytest.raises(m.DecodeError, match=r"Event.x: Expected a finite"):
        m.Event.from_dict({"v": 1, "t": 0.0, "kind": "k", "x": math.nan})


@pytest.mark.parametrize("d, where", [
    ({"v": 2, "tick": 1, "speed": 0.1, "omega": 0.0}, "Cmd.v"),
    ({"v": 0, "tick": 1, "speed": 0.1, "omega": 0.0}, "Cmd.v"),
    ({"tick": 1, "speed": 0.1, "omega": 0.0}, "missing required field `v`"),
    ({"v": True, "tick": 1, "speed": 0.1, "omega": 0.0}, "Cmd.v"),
    ({"v": 1, "tick": 1.0, "speed": 0.1, "omega": 0.0}, "Cmd.tick"),
    ({"v": 1, "tick": True, "speed": 0.1, "omega": 0.0}, "Cmd.tick"),
    ({"v": 1, "tick": 1, "speed": "0.1", "omega": 0.0}, "Cmd.speed"),
    ({"v": 1, "tick": 1, "speed": 0.1, "omega": 0.0, "extra": 1}, "unknown field `extra`"),
    ({"v": 1, "tick": 1, "speed": 0.1}, "missing required field `omega`"),
])
def test_errors_name_the_field(d, where):
    with pytest.raises(m.DecodeError, match=where.replace("[", r"\[").replace("$", r"\$")):
        m.Cmd.from_wire(msgpack.packb(d))


def test_robot_id_keys_are_decimal_strings():
    tr = GOOD[m.Truth]
    assert m.Truth.from_dict({**tr, "robots": {"07": [0.0] * 4, "123456789": [1.0] * 4}}).robots == {
        7: (0.0,) * 4, 123456789: (1.0,) * 4}
    for bad in ("x", "-1", "+1", " 1", "1.0", "\u0661", "\u00b2", "", "1234567890", "9" * 5000):
        with pytest.raises(m.DecodeError, match="Truth.robots"):
            m.Truth.from_dict({**tr, "robots": {bad: [0.0] * 4}})
    with pytest.raises(m.DecodeError):
        m.Truth.from_wire(msgpack.packb({**tr, "robots": {1: [0.0] * 4}}))  # an int key
    f = GOOD[m.FormationMsg]
    with pytest.raises(m.DecodeError, match=r"FormationMsg.teams\[0\].rows"):
        m.FormationMsg.from_dict({**f, "teams": [{"lead": 1, "rows": {"\u0661": [0, 0.0, 0.0]}}]})


def test_sizes_are_bounded():
    for key, n in (("ir", m.MAX_ARRAY + 1), ("ir", 100_000)):
        with pytest.raises(m.DecodeError, match=f"Sensors.{key}: Expected `array` of length <= 4096"):
            m.Sensors.from_wire(msgpack.packb({**GOOD[m.Sensors], key: [0.5] * n}))
    with pytest.raises(m.DecodeError, match="State.mode: Expected `str` of length <= 256"):
        m.State.from_wire(msgpack.packb({**GOOD[m.State], "mode": "x" * 257}))
    with pytest.raises(m.DecodeError, match="too large"):
        m.Cmd.from_wire(b"\x00" * (m.MAX_PAYLOAD + 1))
    with pytest.raises(m.DecodeError):  # an array32 claiming 4 G items
        m.Sensors.from_wire(b"\xdd" + b"\xff" * 4 + b"\x00" * 10)
    # a deep value where the decoder skips (an unknown version's field) or scans for the tag
    for payload in (b"\x82\xa1v\x00\xa1y" + b"\x91" * 500_000 + b"\x01",
                    b"\x82\xa1y" + b"\x91" * 500_000 + b"\x01\xa1v\x01"):
        for cls in (*GOOD, m.Event):
            with pytest.raises(m.DecodeError):
                cls.from_wire(payload)
        with pytest.raises(m.DecodeError):
            m.decode_request(payload)


any_msgpack = st.recursive(
    st.one_of(st.none(), st.booleans(), INTS, FLOATS, st.text(max_size=10), st.binary(max_size=10)),
    lambda c: st.lists(c, max_size=5) | st.dictionaries(st.text(max_size=8) | INTS, c, max_size=5),
    max_leaves=25)


@settings(max_examples=400, deadline=None)
@given(any_msgpack, st.booleans())
def test_random_msgpack_only_raises_decode_error(x, as_message):
    if as_message and isinstance(x, dict):  # make it look like a message, to get past the tag
        x = {"v": 1, **x}
    _decode_everything(msgpack.packb(x, use_bin_type=True))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_only_raise_decode_error(payload):
    _decode_everything(payload)


def _decode_everything(payload: bytes) -> None:
    """Every decoder of the wire on `payload`: a DecodeError is fine, anything else fails."""
    for decode in [cls.from_wire for cls in GOOD] + [m.decode_request]:
        try:
            decode(payload)
        except m.DecodeError:
            pass


# --- the rest of the new surface ------------------------------------------------------------


def test_epoch_is_optional_and_left_off_the_wire_when_none():
    teams = samples(m)[8].teams
    plain = m.FormationMsg(2, teams)
    assert plain.to_wire() == m.FormationMsg(2, teams, None).to_wire() == samples(ref)[8].to_wire()
    assert m.FormationMsg.from_wire(plain.to_wire()).epoch is None
    with_epoch = m.FormationMsg(2, teams, epoch=17)
    d = m.unpack(with_epoch.to_wire())
    assert list(d) == ["v", "version", "teams", "epoch"] and d["epoch"] == 17
    back = m.FormationMsg.from_wire(with_epoch.to_wire())
    assert back.epoch == 17 and back.teams == plain.teams
    assert back.row_of(2) == (back.teams[0], (1, 0.5, 1.5)) and back.row_of(9) is None
    with pytest.raises(m.DecodeError, match="FormationMsg.epoch"):
        m.FormationMsg.from_dict({**with_epoch.to_dict(), "epoch": True})


def test_encoder_counts_are_optional_and_left_off_the_wire_when_none():
    """Sensors.enc (the realtime world's encoder counts): lockstep samples keep their bytes."""
    old = samples(m)[0]
    assert old.enc is None and old.to_wire() == samples(ref)[0].to_wire()
    counted = m.Sensors(*[getattr(old, f) for f in old.__struct_fields__[:-1]], enc=(12.5, -0.75))
    d = m.unpack(counted.to_wire())
    assert list(d)[-1] == "enc" and d["enc"] == [12.5, -0.75]
    assert m.Sensors.from_wire(counted.to_wire()) == counted
    assert m.pack(counted.to_dict()) == counted.to_wire()
    with pytest.raises(m.DecodeError, match="Sensors.enc"):
        m.Sensors.from_dict({**counted.to_dict(), "enc": [1.0, float("nan")]})


def test_decoded_teams_and_obstacles_are_dicts_as_before():
    f = m.FormationMsg.from_wire(samples(m)[9].to_wire())
    assert f.teams[1] == {"lead": 1, "target": None, "rows": {1: (0, 0.0, 0.0)}, "name": None}
    assert f.teams[0]["rows"][5] == (4, 1.0, 2.0) and f.teams[0].get("name") is None
    w = m.WorldInfo.from_wire(samples(m)[13].to_wire())
    assert w.obstacles == (
        {"kind": "rect", "center": (6.0, 0.5), "size": (0.4, 0.2), "angle": 0.3, "velocity": (0.1, 0.0)},
        {"kind": "polygon", "points": ((0.0, 0.0), (2.0, 0.0), (2.0, 2.0)), "velocity": (0.0, 0.0)})
    with pytest.raises(m.DecodeError, match=r"obstacles\[0\]: Object contains unknown field `colour`"):
        m.WorldInfo.from_dict({**GOOD[m.WorldInfo], "obstacles": [
            {"kind": "circle", "center": [0, 0], "radius": 1, "colour": "red"}]})
    with pytest.raises(m.DecodeError, match=r"obstacles\[0\].kind: Invalid value 'hexagon'"):
        m.WorldInfo.from_dict({**GOOD[m.WorldInfo], "obstacles": [{"kind": "hexagon"}]})


def test_event_details_are_flattened_and_bounded():
    ev = m.Event(1.5, "lost", 2, {"how": "liveliness", "back": False, "n": 3, "x": 0.5, "z": None})
    d = m.unpack(ev.to_wire())
    assert list(d) == ["v", "t", "kind", "robot", "how", "back", "n", "x", "z"]
    assert m.Event.from_wire(ev.to_wire()) == ev
    for detail, where in (([1], "Event.a"), ({"b": 1}, "Event.a"), ("x" * 300, "Event.a")):
        with pytest.raises(m.DecodeError, match=where):
            m.Event.from_dict({"v": 1, "t": 0.0, "kind": "k", "a": detail})
    with pytest.raises(m.DecodeError, match="Event.robot"):
        m.Event.from_dict({"v": 1, "t": 0.0, "kind": "k", "robot": 1.5})
    with pytest.raises(m.DecodeError, match="Event.v"):
        m.Event.from_dict({"v": 2, "t": 0.0, "kind": "k"})
    with pytest.raises(m.DecodeError, match="missing required field `v`"):
        m.Event.from_dict({"t": 0.0, "kind": "k"})
    with pytest.raises(m.DecodeError, match="Object missing required field `kind`"):
        m.Event.from_dict({"v": 1, "t": 0.0})
    with pytest.raises(m.DecodeError, match="length <= 4096"):
        m.Event.from_dict({"v": 1, "t": 0.0, "kind": "k", **{f"k{i}": i for i in range(5000)}})


# --- control requests -----------------------------------------------------------------------


def test_requests_encode_as_the_cli_sent_them():
    assert m.Kill(3).to_wire() == msgpack.packb({"op": "kill", "id": 3})
    assert m.Kill(3, remove=True).to_wire() == msgpack.packb({"op": "kill", "id": 3, "remove": True})
    assert m.Stop(2).to_wire() == msgpack.packb({"op": "stop", "id": 2})
    assert m.Resume(2).to_wire() == msgpack.packb({"op": "resume", "id": 2})
    assert m.Status().to_wire() == msgpack.packb({"op": "status"})
    assert m.SetFormation("hexagon", 1).to_wire() == msgpack.packb(
        {"op": "formation", "spec": "hexagon", "team": 1})
    rows = [[0, 0.0, 0.0], [1, 0.5, 1.5]]
    assert m.SetFormation(rows, 2).to_wire() == msgpack.packb({"op": "formation", "spec": rows, "team": 2})
    for req in (m.Kill(3), m.Kill(3, remove=True), m.Stop(2), m.Status(), m.SetFormation("line-4", 2),
                m.RunEvent(0)):
        assert m.decode_request(req.to_wire()) == req
    assert m.decode_request(msgpack.packb({"op": "event", "index": 4})) == m.RunEvent(4)  # the world's
    assert m.decode_request(msgpack.packb({"op": "formation", "spec": rows})) == m.SetFormation(
        ((0, 0.0, 0.0), (1, 0.5, 1.5)), 1)


@pytest.mark.parametrize("op", ["kill", "stop", "resume"])
@pytest.mark.parametrize("bad", [2.9, 3.0, True, False, "3", None, [3], {"id": 3}])
def test_robot_ids_are_strict_integers(op, bad):
    with pytest.raises(m.DecodeError, match=r"request.id: Expected `int`|request.id: Expected `int` <="):
        m.decode_request(msgpack.packb({"op": op, "id": bad}))


@pytest.mark.parametrize("req, where", [
    ({"op": "kill"}, "request: Object missing required field `id`"),
    ({"op": "kill", "id": 1, "remove": 1}, "request.remove: Expected `bool`"),
    ({"op": "kill", "id": 1, "force": True}, "request: Object contains unknown field `force`"),
    ({"op": "bogus"}, "request.op: Invalid value 'bogus'"),
    ({"id": 1}, "request: Object missing required field `op`"),
    ({"op": "formation", "spec": "hexagon", "team": "1"}, "request.team: Expected `int`"),
    ({"op": "formation", "spec": "hexagon", "team": 1.0}, "request.team: Expected `int`"),
    ({"op": "formation", "spec": ""}, "request.spec"),
    ({"op": "formation", "spec": [[0, 0.0, math.nan]]}, r"request.spec\[0\]\[2\]: Expected a finite"),
    ({"op": "formation", "spec": [[True, 0.0, 1.0]]}, r"request.spec\[0\]\[0\]: Expected `int`"),
    ({"op": "formation", "spec": 3}, "request.spec: Expected `str | array`"),
    ({"op": "event", "index": -1}, "request.index: Expected `int` >= 0"),
    ({"op": "event", "index": 1.0}, "request.index: Expected `int`"),
    ([1, 2], "request: Expected `object`, got `array`"),
])
def test_bad_requests_name_the_field(req, where):
    with pytest.raises(m.DecodeError, match=where.replace("`|", "`|")):
        m.decode_request(msgpack.packb(req))
