"""The fast wire paths of swarm/messages.py change nothing: to_wire gives the bytes
pack(to_dict()) gives, and the fast decoders accept only what the strict ones accept, with
the same result."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm import messages as m

FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)
FINITE = st.floats(allow_nan=False, allow_infinity=False, width=64)
SCALARS = st.one_of(FLOATS, st.integers(-2**40, 2**40), st.booleans(), st.none(),
                    st.text(max_size=5), st.lists(FINITE, max_size=3))


def samples() -> list[m.Message]:
    f64 = np.float64
    return [
        m.Sensors(3, 0.06, 0.02, (0.6,) * 9, (0.01, -0.002)),
        m.Sensors(3, 0.06, 0.02, tuple(np.full(9, 0.5).tolist()), (f64(0.01), f64(0.0)),
                  (1.5, -0.3), 2, True),
        m.Cmd(7, f64(0.3), -0.1), m.Cmd(7, 0.3, np.float32(0.25)),
        m.Pose(1, 0.02, 1.0, 2.0, -3.0, f64(0.3)),
        m.State(5, 0.1, 0.2, f64(0.3), 0.01, "oblique", 1, np.bool_(False), f64(0.0), 0.3,
                (f64(0.1), 2.0), (), None, np.float64(1.4)),
        m.Truth(4, 0.08, {1: (0.0, 1.0, 2.0, 0.3), 12: (f64(1.0), 2.0, 3.0, 0.0)}, ((1.0, 2.0),)),
        m.Truth(0, 0.0, {}, ()),
        m.FormationMsg(2, ({"lead": 1, "target": (3.0, 4.0), "rows": {2: (1, 0.5, 1.5)},
                            "name": "x"},)),
        m.Event(1.0, "robot_up", 3, {"how": "liveliness", "n": np.int64(2)}),
        m.WorldInfo(0.0, "paper-sim", 0.3, "radio", "lockstep", 0.02, (1, 2),
                    ({"kind": "circle", "center": (1.0, 2.0), "radius": 0.5},)),
        m.Control("stop"),
    ]


@pytest.mark.parametrize("msg", samples(), ids=lambda x: type(x).__name__)
def test_to_wire_is_byte_identical_to_the_generic_path(msg):
    assert msg.to_wire() == m.pack(msg.to_dict())
    assert type(msg).from_wire(msg.to_wire()) == type(msg).from_dict(m.unpack(msg.to_wire()))


def _both(cls, d):
    """(fast path result or exception type, strict result or exception type)."""
    def run(f):
        try:
            return f()
        except Exception as e:  # noqa: BLE001
            return type(e)
    payload = msgpack.packb(d, use_bin_type=True)
    return run(lambda: cls.from_wire(payload)), run(lambda: cls.from_dict(m.unpack(payload)))


GOOD = {
    m.Sensors: {"v": 1, "tick": 1, "t": 0.02, "dt": 0.02, "ir": [0.6, 0.5], "odom": [0.1, 0.0],
                "vision": [1.0, 0.2], "fver": 3, "halt": False},
    m.Cmd: {"v": 1, "tick": 1, "speed": 0.1, "omega": 0.0},
    m.Pose: {"v": 1, "tick": 1, "t": 0.02, "x": 1.0, "y": 2.0, "phi": 0.5, "speed": 0.3},
    m.Truth: {"v": 1, "tick": 1, "t": 0.02, "robots": {"1": [0.0, 1.0, 2.0, 0.3]},
              "obstacles": [[1.0, 2.0]]},
}


@settings(max_examples=300, deadline=None)
@given(cls=st.sampled_from(list(GOOD)), data=st.data())
def test_fast_decoders_agree_with_the_strict_ones(cls, data):
    d = dict(GOOD[cls])
    for _ in range(data.draw(st.integers(0, 3))):  # mutate: replace, drop or add fields
        what = data.draw(st.sampled_from(["replace", "drop", "add", "nested"]))
        key = data.draw(st.sampled_from(sorted(d)))
        if what == "replace":
            d[key] = data.draw(SCALARS)
        elif what == "drop":
            d.pop(key, None)
        elif what == "add":
            d[data.draw(st.sampled_from(["extra", "vision", "fver", "halt", "obstacles"]))] = \
                data.draw(SCALARS)
        elif isinstance(d.get(key), list):
            d[key] = [data.draw(SCALARS) for _ in range(data.draw(st.integers(0, 5)))]
        elif isinstance(d.get(key), dict):
            d[key] = {data.draw(st.sampled_from(["1", "x", "07", "1234567890"])):
                      [data.draw(FLOATS) for _ in range(data.draw(st.integers(3, 5)))]}
    fast, strict = _both(cls, d)
    assert fast == strict or (isinstance(fast, m.Message) and _same(fast, strict)), (d, fast, strict)


def _same(a, b) -> bool:  # equal, treating nan as nan
    return type(a) is type(b) and all(
        x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
        for x, y in zip(a.__dict__.values(), b.__dict__.values(), strict=True))


def test_fast_decoders_reject_what_the_strict_ones_reject():
    for cls, d in GOOD.items():
        for key in d:
            if key == "v":
                continue
            for bad in (float("nan"), float("inf"), "x", True, None, [1e308, 1e308]):
                fast, strict = _both(cls, {**d, key: bad})
                assert fast == strict, (cls.__name__, key, bad, fast, strict)
