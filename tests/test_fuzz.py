"""Bad input everywhere: random bytes, wrong types, wrong schema versions, NaN and
infinities, huge arrays. Decoding only ever raises DecodeError; a running swarm shrugs off
100 000 such samples on every key it listens on, and (lockstep) runs exactly as without them."""

from __future__ import annotations

import math
import subprocess
import sys
import time

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.cycle import STATE_EVERY
from swarm import messages as m
from swarm.decoding import Decoder
from tests.test_e2e import swarm_pids, up
from tools.recording import error_series, load, samples

TYPES = [m.Sensors, m.Cmd, m.Pose, m.State, m.Truth, m.WorldInfo, m.FormationMsg, m.Event,
         m.Control]
GOOD = {
    m.Sensors: m.Sensors(3, 0.06, 0.02, (0.6,) * 9, (0.01, 0.0)).to_dict(),
    m.Cmd: m.Cmd(3, 0.3, 0.1).to_dict(),
    m.Pose: m.Pose(3, 0.06, 1.0, 2.0, 0.1, 0.3).to_dict(),
    m.FormationMsg: m.FormationMsg(2, ({"lead": 1, "target": (5.0, 0.0),
                                        "rows": {1: (0, 0.0, 1.5), 2: (1, 0.7, 1.5)},
                                        "name": "x"},)).to_dict(),
    m.Truth: m.Truth(3, 0.06, {1: (0.0, 0.0, 0.0, 0.0)}).to_dict(),
    m.Control: m.Control("stop").to_dict(),
}

scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True),
                    st.text(max_size=20), st.binary(max_size=20))
values = st.recursive(scalars, lambda c: st.lists(c, max_size=5) | st.dictionaries(
    st.text(max_size=8), c, max_size=5), max_leaves=20)


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=200))
def test_random_bytes_only_raise_decode_error(payload):
    for cls in TYPES:
        try:
            cls.from_wire(payload)
        except m.DecodeError:
            pass


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(list(GOOD)), st.data())
def test_mutated_messages_only_raise_decode_error(cls, data):
    d = dict(GOOD[cls])
    key = data.draw(st.sampled_from(sorted(d)))
    d[key] = data.draw(values)
    try:
        msg = cls.from_dict(d)
    except m.DecodeError:
        return
    for f in msg.__struct_fields__:  # whatever passed is well typed
        x = getattr(msg, f)
        if isinstance(x, float):
            assert math.isfinite(x)


@pytest.mark.parametrize("bad", [
    {"v": 2, "tick": 1, "speed": 0.1, "omega": 0.0},
    {"v": 1, "tick": 1, "speed": float("nan"), "omega": 0.0},
    {"v": 1, "tick": 1, "speed": float("inf"), "omega": 0.0},
    {"v": 1, "tick": "1", "speed": 0.1, "omega": 0.0},
    {"v": 1, "tick": True, "speed": 0.1, "omega": 0.0},
    {"v": 1, "tick": 1, "speed": 0.1},
    {"v": 1, "tick": 1, "speed": 0.1, "omega": 0.0, "extra": 1},
    [1, 2, 3],
])
def test_bad_cmds_are_rejected_and_counted(bad):
    dec = Decoder("test")
    assert dec.decode(m.Cmd, "swarm/robot/1/cmd", msgpack.packb(bad)) is None
    assert dec.bad["swarm/robot/1/cmd"] == 1


def test_bad_samples_are_logged_once_per_key_and_second(caplog, monkeypatch):
    import swarm.decoding as decoding

    now = [100.0]
    monkeypatch.setattr(decoding.time, "monotonic", lambda: now[0])
    dec = Decoder("robot 1")
    with caplog.at_level("WARNING", logger="swarm.decoding"):
        for k in range(1000):  # 1000 bad samples on two keys within 0.5 s
            now[0] = 100.0 + k * 0.0005
            dec.decode(m.Cmd, "swarm/robot/1/cmd", b"\xc1")
            dec.decode(m.Pose, "swarm/robot/2/pose", b"\x00")
        now[0] = 101.2  # a second later the next bad one is logged again, with the count
        dec.decode(m.Cmd, "swarm/robot/1/cmd", b"\xc1")
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 3, lines
    assert sum("robot/1/cmd" in x for x in lines) == 2 and "(1001 so far)" in lines[-1]
    assert dec.bad == {"swarm/robot/1/cmd": 1001, "swarm/robot/2/pose": 1000}
    assert dec.total_bad == 2001


def test_huge_arrays_are_rejected():
    d = dict(GOOD[m.Sensors])
    d["ir"] = [0.5] * 100_000
    with pytest.raises(m.DecodeError):
        m.Sensors.from_wire(msgpack.packb(d))
    with pytest.raises(m.DecodeError):
        m.Sensors.from_wire(b"\xdd" + b"\xff" * 4 + b"\x00" * 10)  # array32 claiming 4 G items


FUZZER = r'''
import sys, time, msgpack, numpy as np
from swarm.bus import Bus
ep, n, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
rng = np.random.default_rng(seed)
keys = [f"swarm/robot/{i}/{k}" for i in range(1, 7) for k in ("sensors", "cmd", "pose", "control", "state")]
keys += ["swarm/formation", "swarm/event", "swarm/world/truth", "swarm/world/info"]
nan, inf = float("nan"), float("inf")
def payload(k):
    kind = k % 6
    if kind == 0:
        return rng.bytes(int(rng.integers(0, 64)))
    if kind == 1:
        return msgpack.packb({"v": int(rng.integers(2, 9)), "tick": 1, "speed": 0.1, "omega": 0.0})
    if kind == 2:
        return msgpack.packb({"v": 1, "tick": 1, "t": nan, "x": inf, "y": -inf, "phi": nan,
                              "speed": 1e308 * 10, "omega": nan})
    if kind == 3:
        return msgpack.packb({"v": 1, "tick": "x", "version": [1], "teams": {"a": 1}, "order": 5})
    if kind == 4:
        return msgpack.packb({"v": 1, "tick": 1, "ir": [0.1] * 5000, "robots": list(range(5000))})
    return msgpack.packb([None, True, {"v": 1}])
sent = 0
with Bus(ep) as bus:
    pubs = [bus.publisher(k) for k in keys]
    t0 = time.monotonic()
    while sent < n:
        for p in pubs:
            p.put(payload(sent))
            sent += 1
        time.sleep(0.008)  # about 3 000 a second, so that the flood lasts the run
    for k in range(200):
        try:
            bus.query("swarm/q/control", payload(k), timeout=0.5)
        except Exception:
            pass
print(f"sent {sent} bad samples in {time.monotonic() - t0:.1f} s", flush=True)
'''


@pytest.mark.e2e
def test_swarm_survives_100k_bad_samples_and_runs_as_without(spawn, free_port, tmp_path):
    def run(port, rec, fuzz: bool):
        child = up(spawn, port, "--n", "6", "--formation", "hexagon", "--clock", "lockstep",
                   "--duration", "60", "--seed", "5", "--record", str(rec))
        fz = None
        if fuzz:
            ep = f"tcp/127.0.0.1:{port}"
            deadline = time.monotonic() + 30
            while not swarm_pids(f"world --connect {ep}") and time.monotonic() < deadline:
                time.sleep(0.1)
            fz = subprocess.run([sys.executable, "-c", FUZZER, ep, "100000", "1"],
                                capture_output=True, text=True, timeout=300)
            assert fz.returncode == 0, fz.stderr[-500:]
            print(fz.stdout.strip())
        assert child.wait(timeout=300) == 0, child.err[-10:]
        logs.append(child.err)
        return fz

    logs: list[list[str]] = []

    clean, fuzzed = tmp_path / "clean.mcap", tmp_path / "fuzzed.mcap"
    run(free_port, clean, False)
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port2 = s.getsockname()[1]
    run(port2, fuzzed, True)
    def truths(path):  # the recorder keeps the fuzzer's samples too: only the world's count
        out = []
        for s in samples(path, ["swarm/world/truth"]):
            try:
                m.Truth.from_wire(s.data)
                out.append(s.data)
            except m.DecodeError:
                pass
        return out

    a, b = truths(clean), truths(fuzzed)
    # every process lived to the end: the world ran every tick, every robot answered
    # every tick, and the world counted the bad commands it dropped
    assert len(b) == len(a) == 3000
    run_f = load(fuzzed)
    for rid in range(1, 7):  # a state at least every STATE_EVERY ticks, from first to last
        ticks = sorted({s.tick for s in run_f.states[rid]})
        assert ticks[0] == 0 and ticks[-1] >= 3000 - STATE_EVERY, rid
        assert max(b - a for a, b in zip(ticks, ticks[1:], strict=False)) <= STATE_EVERY, rid
    stats = next(e for e in run_f.events if e.kind == "world_stats")
    print(f"world dropped {stats.info.get('bad_samples')} bad samples")
    assert stats.info.get("bad_samples", 0) > 0
    ta, ea = map(np.array, error_series(load(clean, with_states=False)))
    tb, eb = map(np.array, error_series(run_f))
    print(f"final error clean {ea[-1]:.4f} m, fuzzed {eb[-1]:.4f} m")
    why = ([(e.kind, e.robot, round(e.t, 2)) for e in run_f.events if e.kind != "formation"],
           [x for x in logs[-1] if "dropped bad sample" not in x][-8:])
    assert abs(eb[-1] - ea[-1]) <= 0.1 * ea[-1] + 1e-9, why
    first = next((k for k, (x, y) in enumerate(zip(a, b, strict=False)) if x != y), None)
    if first is not None:
        print(f"first differing tick {first}; events {why[0]}; stderr {why[1]}")
    assert a == b, (f"first differing tick {first}", why)  # lockstep: bad samples change nothing
