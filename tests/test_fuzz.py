"""Bad input everywhere: random bytes, wrong types, wrong schema versions, NaN and
infinities, huge arrays. Decoding only ever raises DecodeError; a running swarm shrugs off
30 000 such samples on every key it listens on (every junk kind and every well-formed but wrong
message on each key many times over), and (lockstep) runs exactly as without them."""

from __future__ import annotations

import math
import subprocess
import sys
import time

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.cycle import STATE_EVERY
from swarm import messages as m
from swarm.decoding import Decoder
from swarm.recording import load
from tests.helpers import find_free_port, swarm_pids, up, wait_for
from tests.helpers.figures import keep
from tools.s_integrity import analyse, world_truth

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
rate = float(sys.argv[4]) if len(sys.argv) > 4 else 3000.0  # samples a second
rng = np.random.default_rng(seed)
fams = ("sensors", "cmd", "pose", "control", "state")
keys = [f"swarm/robot/{i}/{k}" for i in range(1, 7) for k in fams]
keys += ["swarm/formation", "swarm/event", "swarm/world/truth", "swarm/world/info"]
nan, inf = float("nan"), float("inf")
BIG = 10**12
def team(rows, lead=1):
    return {"lead": lead, "target": [30.0, 0.0], "rows": rows, "name": "junk"}
COLUMN = {str(i): [i - 1, 0.0, 1.5] for i in range(1, 7)}
COLUMN["1"] = [0, 0.0, 0.2]
# samples that decode as the key's message but that no process of the swarm may act on
VALID_BUT_WRONG = {
    "formation": [
        # the one that bricked a swarm: no lead robot, robot 1 following itself at -1 m
        {"v": 1, "version": 1000000000, "teams": [{"lead": 5, "rows": {"1": [1, 0, -1]}}]},
        {"v": 1, "version": 10**9, "teams": [team(COLUMN)]},  # well formed, no issuer
        {"v": 1, "version": 2**53 - 1, "epoch": 12345, "teams": [team(COLUMN)]},  # foreign epoch
        {"v": 1, "version": 10**9, "epoch": 2**62 + 7, "teams": [team(COLUMN)]},
        {"v": 1, "version": 10**9, "teams": [team({"7": [0, 0, 0.2], "8": [7, 0, 1.5]}, 7)]},
        {"v": 1, "version": 10**9, "teams": [team({"1": [0, 0, 0.2], "2": [3, 0, 1.5],
                                                   "3": [2, 0, 1.5]})]},  # a cycle
        {"v": 1, "version": 10**9, "teams": [team({"1": [0, 0, 0.2], "2": [1, 0, -1.5]})]},
        {"v": 1, "version": 10**9, "teams": [team({"1": [0, 0, 0.2], "2": [1, 0, 1.5]}),
                                            team({"2": [0, 0, 0.2]}, 2)]},  # two teams
        {"v": 1, "version": 2**64 - 1, "epoch": 1, "teams": []},  # version out of range
    ],
    "sensors": [
        {"v": 1, "tick": 5, "t": 0.1, "dt": 0.02, "ir": [0.1] * 5, "odom": [0.0, 0.0]},
        {"v": 1, "tick": BIG, "t": 1e9, "dt": 0.02, "ir": [0.6] * 9, "odom": [0.0, 0.0]},
        {"v": 1, "tick": -3, "t": 0.1, "dt": 0.02, "ir": [0.6] * 9, "odom": [0.0, 0.0]},
        {"v": 1, "tick": BIG, "t": 0.1, "dt": 0.02, "ir": [0.6] * 9, "odom": [50.0, 3.0]},
        {"v": 1, "tick": BIG, "t": 0.1, "dt": 5.0, "ir": [0.6] * 9, "odom": [0.0, 0.0]},
        {"v": 1, "tick": BIG, "t": 0.1, "dt": 0.02, "ir": [9.0] * 9, "odom": [0.0, 0.0]},
    ],
    "cmd": [{"v": 1, "tick": BIG, "speed": 1.0, "omega": 5.0},
            {"v": 1, "tick": -1, "speed": 1.0, "omega": 5.0}],
    "pose": [{"v": 1, "tick": BIG, "t": 1e9, "x": 1e6, "y": -1e6, "phi": 0.0, "speed": 9.0},
             {"v": 1, "tick": -2, "t": 0.0, "x": 1e6, "y": -1e6, "phi": 0.0, "speed": 9.0}],
    "state": [{"v": 1, "tick": BIG, "t": 1e9, "phi": 0.0, "speed": 0.0, "omega": 0.0,
               "mode": "junk", "leader": 99, "obstacle": False, "u_obs": 0.0, "v_des": 0.0,
               "attractors": [], "repellers": []}],
    "control": [{"v": 1, "order": "explode"}, {"v": 1, "order": ""}],
    "event": [{"v": 1, "t": 1e9, "kind": "junk", "robot": 999, "why": "fuzz"}],
    "truth": [{"v": 1, "tick": -1, "t": -0.02, "robots": {"999": [0.0, 0.0, 0.0, 0.0]}},
              {"v": 1, "tick": BIG, "t": 1e9, "robots": {"1": [1e6, 0.0, 0.0, 0.0]}}],
    "info": [{"v": 1, "t": 0.0, "robot": "nonsense", "diameter": 5.0, "sensing": "radio",
              "clock": "lockstep", "dt": 0.02, "robots": [999], "obstacles": []}],
}
WRONG = {k: [msgpack.packb(d) for d in v] for k, v in VALID_BUT_WRONG.items()}
def family(key):
    return key.rsplit("/", 1)[-1]
def payload(key, k):
    if k % 2:  # every other sample decodes, and is wrong
        choices = WRONG[family(key)]
        return choices[(k // 2) % len(choices)]
    kind = (k // 2) % 6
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
    pubs = [(k, bus.publisher(k)) for k in keys]
    t0 = time.monotonic()
    while sent < n:
        for j, (key, p) in enumerate(pubs):
            p.put(payload(key, sent // len(pubs) + j))
            sent += 1
        time.sleep(max(0.0, t0 + sent / rate - time.monotonic()))
    for k in range(200):
        try:
            bus.query("swarm/q/control", payload("swarm/event", 2 * k), timeout=0.5)
        except Exception:
            pass
print(f"sent {sent} bad samples in {time.monotonic() - t0:.1f} s", flush=True)
'''


# 30 000 samples at 3000 a second: about 10 s of junk, about as long as the 30 s lockstep run
# takes here, and some 880 samples on each of the 34 keys, where 36 on a key take it through
# every junk kind (6) and every well-formed but wrong message of its family (at most 9)
FLOOD_SAMPLES = 30_000
FLOOD_DURATION_S = 30
FLOOD_TICKS = 1500  # FLOOD_DURATION_S at the default dt of 0.02 s


@pytest.mark.e2e
# a flood as fast as the machine takes: beside another flood or a realtime run, a link can
# miss its 1 s lease (docs/reliability.md), so it runs in the group that never runs two
@pytest.mark.timing
def test_swarm_survives_30k_bad_samples_and_runs_as_without(spawn, free_port, tmp_path):
    def run(port, rec, fuzz: bool):
        child = up(spawn, port, "--n", "6", "--formation", "hexagon", "--clock", "lockstep",
                   "--duration", str(FLOOD_DURATION_S), "--seed", "5", "--record", str(rec))
        fz = None
        if fuzz:
            ep = f"tcp/127.0.0.1:{port}"
            wait_for(lambda: swarm_pids(f"world --connect {ep}"), 30, "the world process", child)
            fz = subprocess.run([sys.executable, "-c", FUZZER, ep, str(FLOOD_SAMPLES), "1"],
                                capture_output=True, text=True, timeout=300)
            assert fz.returncode == 0, fz.stderr[-500:]
            print(fz.stdout.strip())
            fuzzer_said.append(fz.stdout.strip().splitlines()[-1])
        assert child.wait(timeout=300) == 0, child.err[-10:]
        logs.append(child.err)
        return fz

    logs: list[list[str]] = []
    fuzzer_said: list[str] = []

    clean, fuzzed = tmp_path / "clean.mcap", tmp_path / "fuzzed.mcap"
    run(free_port, clean, False)
    run(find_free_port(), fuzzed, True)
    def truths(path):  # the recorder keeps the fuzzer's samples too: only the world's count
        return [raw for _, _, raw in world_truth(path, raw=True)]

    a, b = truths(clean), truths(fuzzed)
    # every process lived to the end: the world ran every tick, every robot answered
    # every tick, and the world counted the bad commands it dropped
    assert len(b) == len(a) == FLOOD_TICKS
    run_f = load(fuzzed)
    for rid in range(1, 7):  # a state at least every STATE_EVERY ticks, from first to last
        ticks = sorted({s.tick for s in run_f.states[rid] if 0 <= s.tick < FLOOD_TICKS})  # not junk
        assert ticks[0] == 0 and ticks[-1] >= FLOOD_TICKS - STATE_EVERY, rid
        assert max(b - a for a, b in zip(ticks, ticks[1:], strict=False)) <= STATE_EVERY, rid
    stats = next(e for e in run_f.events if e.kind == "world_stats")
    print(f"world dropped {stats.info.get('bad_samples')} bad samples")
    assert stats.info.get("bad_samples", 0) > 0
    # errors against the supervisor's own S (the recording holds the junk S too)
    ra, rb = analyse(clean), analyse(fuzzed)
    print(f"error over the last 10 s: clean {ra['error_last_s']:.4f} m, fuzzed "
          f"{rb['error_last_s']:.4f} m; {rb['foreign_formation_events']} foreign S overridden")
    why = ([(e.kind, e.robot, round(e.t, 2)) for e in run_f.events
            if e.kind not in ("formation", "foreign_formation", "junk")],
           [x for x in logs[-1] if "dropped bad sample" not in x][-8:])
    assert abs(rb["error_last_s"] - ra["error_last_s"]) <= 0.1 * ra["error_last_s"] + 1e-9, why
    assert rb["foreign_formation_events"] > 0
    first = next((k for k, (x, y) in enumerate(zip(a, b, strict=False)) if x != y), None)
    if first is not None:
        print(f"first differing tick {first}; events {why[0]}; stderr {why[1]}")
    assert a == b, (f"first differing tick {first}", why)  # lockstep: bad samples change nothing
    keep("fuzz-lockstep", "tests/test_fuzz.py::test_swarm_survives_30k_bad_samples_and_runs_as_without",
         fuzzer=fuzzer_said[-1], samples=FLOOD_SAMPLES, run_s=FLOOD_DURATION_S,
         world_bad_samples=stats.info.get("bad_samples"),
         foreign_formation_events=rb["foreign_formation_events"],
         error_last_10s_m={"clean": round(ra["error_last_s"], 4), "fuzzed": round(rb["error_last_s"], 4)},
         truth_identical=a == b)


@pytest.mark.e2e
@pytest.mark.timing
def test_realtime_swarm_shrugs_off_junk_that_decodes(spawn, free_port, tmp_path):
    """Realtime, where robots take the newest S they hold (not the version the world
    names): 10 s of junk at 1000 samples a second on every key, half of it well formed but
    wrong (an S with no lead robot, S with huge versions, no epoch or a foreign one,
    far-future ticks, impossible odometry). Every process lives to the end, the hexagon
    forms, and the drops are counted: by the world (its closing stats), by each robot (its
    closing line), and the supervisor records each valid foreign S it overrode."""
    rec = tmp_path / "rt.mcap"
    ep = f"tcp/127.0.0.1:{free_port}"
    child = up(spawn, free_port, "--n", "6", "--formation", "hexagon", "--clock", "realtime",
               "--duration", "22", "--seed", "4", "--record", str(rec))
    wait_for(lambda: swarm_pids(f"world --connect {ep}"), 30, "the world process", child)
    time.sleep(2.0)  # the run is under way: the junk meets robots that hold an S
    # 10 s of junk, from about 3 s to 13 s of the 22 s run (the hexagon forms at about 8 s)
    fz = subprocess.run([sys.executable, "-c", FUZZER, ep, "10000", "2", "1000"],
                        capture_output=True, text=True, timeout=120)
    assert fz.returncode == 0, fz.stderr[-500:]
    print(fz.stdout.strip())
    assert child.wait(timeout=120) == 0, child.err[-10:]
    r = analyse(rec)
    run = load(rec, with_states=False)
    lost = [(e.kind, e.robot) for e, _ in run.live_events() if e.kind in ("robot_lost", "world_lost")]
    drops = [x for x in child.err if "dropped" in x and "bad samples:" in x]
    print(f"{r['truth_ticks']} truth ticks; error over the last 10 s {r['error_last_s']:.3f} m; "
          f"world dropped "
          f"{r['world_bad_samples']}; {r['foreign_formation_events']} foreign S overridden; "
          f"states off the supervisor's S {r['states_off_supervisor_s']}")
    print("\n".join(drops))
    assert not lost, lost  # no process died
    keep("fuzz-realtime", "tests/test_fuzz.py::test_realtime_swarm_shrugs_off_junk_that_decodes",
         fuzzer=fz.stdout.strip().splitlines()[-1], run_s=22, truth_ticks=r["truth_ticks"],
         error_last_10s_m=round(r["error_last_s"], 3), world_bad_samples=r["world_bad_samples"],
         foreign_formation_events=r["foreign_formation_events"],
         states_off_supervisor_s=r["states_off_supervisor_s"])
    assert r["truth_ticks"] >= 1025  # of 1100: realtime may drop one under congestion
    assert r["error_last_s"] < 0.15, (r, child.err[-10:])
    assert r["world_bad_samples"] > 0
    assert r["foreign_formation_events"] > 0 and r["override_ms"]["not_overridden"] == 0
    for rid in range(1, 7):  # each robot lived to its closing line, and counted the junk
        line = next((x for x in drops if f"robot {rid}: dropped" in x), "")
        assert "swarm/formation:" in line and f"swarm/robot/{rid}/sensors:" in line, drops
        assert "swarm/formation (not the live supervisor's)" in line, line
