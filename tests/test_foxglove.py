"""`swarm foxglove`: what it makes of the swarm's samples, then an independent Foxglove
WebSocket client (the `websockets` library and the protocol's spec, nothing of ours) on a
realtime swarm, on a recording, and on `swarm up --foxglove`; and its errors.

The protocol is Foxglove WebSocket v1. The foxglove-sdk server names it `foxglove.sdk.v1`
(the same messages; Foxglove renamed it, and the SDK accepts no other name), so the client
offers both names, as Foxglove's app does, and takes either.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import socket
import struct
import time
from pathlib import Path

import pytest
import websockets

from swarm import messages as m
from swarm import viz
from swarm.view import foxglove_feed as ff
from tests.helpers import find_free_port, swarm, up, wait_for
from tests.helpers.figures import keep

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01  # binary opcode: u8 opcode, u32 subscription id, u64 timestamp, payload
SCENES_PER_SIM_S = 10  # docs/foxglove.md, Channels: /viz/scene "10/s of simulated time"


# --- an independent client -------------------------------------------------------------------

async def _session(url: str, topics: list[str], seconds: float, from_frame: bool) -> dict:
    """Connect, subscribe to `topics` as they are advertised, collect frames for `seconds`
    from the first frame (`from_frame`: a swarm may still be starting) or from serverInfo."""
    out = {"info": None, "channels": {}, "frames": {t: [] for t in topics}, "subprotocol": None,
           "window": None}
    subs: dict[int, str] = {}
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None,
                                  open_timeout=10) as ws:
        out["subprotocol"] = ws.subprotocol
        end = None
        while end is None or time.monotonic() < end:
            try:
                msg = await asyncio.wait_for(ws.recv(), 0.5)
            except TimeoutError:
                msg = None
            if end is None and out["info"] is not None and (
                    not from_frame or any(out["frames"].values())):
                out["window"] = time.monotonic()
                end = out["window"] + seconds
            if msg is None:
                continue
            if isinstance(msg, str):
                d = json.loads(msg)
                if d["op"] == "serverInfo":
                    out["info"] = d
                elif d["op"] == "advertise":
                    for c in d["channels"]:
                        out["channels"][c["topic"]] = c
                        if c["topic"] in topics and c["topic"] not in subs.values():
                            sid = len(subs) + 1
                            subs[sid] = c["topic"]
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                                {"id": sid, "channelId": c["id"]}]}))
            else:
                op, sid, stamp = struct.unpack_from("<BIQ", msg)
                if op == MESSAGE_DATA and sid in subs:
                    out["frames"][subs[sid]].append((time.monotonic(), stamp, bytes(msg[13:])))
    return out


def session(port: int, topics: list[str], seconds: float, from_frame: bool = True) -> dict:
    url = f"ws://127.0.0.1:{port}"
    return asyncio.run(asyncio.wait_for(_session(url, topics, seconds, from_frame), seconds + 40))


def wait_listening(port: int, child, timeout: float = 30.0) -> None:
    def listening() -> bool:
        if child.proc.poll() is not None:
            pytest.fail(f"swarm foxglove exited {child.proc.returncode}: {child.err[-5:]}")
        with socket.socket() as s:
            return s.connect_ex(("127.0.0.1", port)) == 0

    wait_for(listening, timeout, f"a listener on port {port}", child)


def cpu_s(pid: int) -> float:
    """CPU seconds (user and system) the process has had so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def timed_session(port: int, topics: list[str], seconds: float, child) -> tuple[dict, float]:
    """session(), and the share of a core the server `child` took meanwhile (%)."""
    c0, t0 = cpu_s(child.pid), time.monotonic()
    got = session(port, topics, seconds)
    return got, 100 * (cpu_s(child.pid) - c0) / (time.monotonic() - t0)


def check_served(got: dict, robots: set[int], what: str, min_sim_s: float) -> dict:
    """serverInfo, /viz/scene advertised with its schema, 10 scenes a second of simulated
    time (the docs' rate, written here, not read from viz), one naming the robots; the truth
    (msgpack on the bus) as JSON. Returns the rates the client saw."""
    assert got["subprotocol"] in SUBPROTOCOLS
    assert got["info"]["op"] == "serverInfo" and got["info"]["name"] == "swarm"
    scene = got["channels"][viz.SCENE]
    assert scene["encoding"] == "json" and scene["schemaName"] == "foxglove.SceneUpdate"
    assert scene["schemaEncoding"] == "jsonschema"
    assert json.loads(scene["schema"])["title"] == "foxglove.SceneUpdate"
    truth_ch = got["channels"]["swarm/world/truth"]
    assert truth_ch["encoding"] == "json" and truth_ch["schemaName"] == "Truth"
    assert json.loads(truth_ch["schema"])["properties"]["robots"]
    frames = [f for f in got["frames"][viz.SCENE] if f[0] >= got["window"]]
    span = time.monotonic() - got["window"]
    truths = [f for f in got["frames"]["swarm/world/truth"] if f[0] >= got["window"]]
    assert truths, "no truth sample"
    # Counted against simulated time, not the wall clock (a loaded machine makes a realtime
    # world late and a replay slow): the scenes that came between the first and the last
    # truth of the window, against the simulated time those truths span. The feed draws a
    # scene at the first truth 1/10 s of sim time after the last scene's: one more or less
    # at either end of the window. A looped recording starting again goes back in sim time
    # (not counted) and draws a scene at once (one more allowed for each)
    sim = [json.loads(f[2])["t"] for f in truths]
    steps = [b - a for a, b in zip(sim, sim[1:], strict=False)]
    sim_span, again = sum(d for d in steps if d > 0), sum(d < 0 for d in steps)
    between = [f for f in frames if truths[0][0] <= f[0] <= truths[-1][0]]
    due = sim_span * SCENES_PER_SIM_S
    print(f"\n{what}: {len(frames)} scenes in {span:.1f} s, {len(between)} over {sim_span:.1f} s "
          f"of sim time ({due:.0f} due), {len(truths)} truth samples ({len(truths) / span:.1f}/s)")
    assert sim_span >= min_sim_s, f"the window spans only {sim_span:.2f} s of sim time"
    assert due - 2 <= len(between) <= due + 2 + again, (len(between), due, again)
    ids = {e["id"] for e in json.loads(frames[-1][2])["entities"]}
    assert {f"robot/{r}" for r in robots} <= ids, ids
    tr = json.loads(truths[-1][2])
    assert {int(k) for k in tr["robots"]} == robots and isinstance(tr["tick"], int)
    m.Truth.from_dict(tr)  # JSON in the wire form, which the schema describes
    rates = {t: round(len([f for f in fs if f[0] >= got["window"]]) / span, 1)
             for t, fs in got["frames"].items()}
    return {"window_s": round(span, 1), "sim_s": round(sim_span, 1),
            "scenes_per_sim_s": round(len(between) / sim_span, 2), "per_s": rates}


def stop(child) -> None:
    child.proc.send_signal(signal.SIGTERM)
    assert child.wait(timeout=15) == 0, child.err[-5:]


# --- the feed (no processes) -----------------------------------------------------------------

def _truth(tick: int, t: float, n: int = 3) -> bytes:
    return m.Truth(tick, t, {i: (float(i), 0.0, 0.0, 0.3) for i in range(1, n + 1)}).to_wire()


FORMATION = m.FormationMsg(1, ({"lead": 1, "target": None, "name": "line",
                                "rows": {1: (0, 0.0, 0.0), 2: (1, 1.5707963, 1.0),
                                         3: (1, -1.5707963, 1.0)}},)).to_wire()


def test_feed_makes_the_recording_channels_and_drops_bad_samples():
    feed = ff.Feed()
    [(topic, data)] = feed.feed("swarm/formation", FORMATION, 1)
    assert topic == "swarm/formation"
    assert json.loads(data) == json.loads(json.dumps(m.unpack(FORMATION)))  # the wire form
    out = dict(feed.feed("swarm/world/truth", _truth(0, 0.0), 2))
    assert set(out) == {viz.SCENE, viz.METRICS, "swarm/world/truth"}
    assert json.loads(out["swarm/world/truth"])["robots"]["2"] == [2.0, 0.0, 0.0, 0.3]
    assert json.loads(out[viz.METRICS])["version"] == 1
    # nobody subscribed to the truth: no JSON of it, the views all the same
    out = dict(feed.feed("swarm/world/truth", _truth(1, 0.02), 3, wanted=lambda topic: False))
    assert viz.METRICS in out and "swarm/world/truth" not in out
    # bad payloads: counted, dropped, never raised
    assert feed.feed("swarm/world/truth", b"\xc1junk", 4) == [] and feed.bad == 1
    assert feed.feed("swarm/robot/2/state", m.pack({"v": 1, "tick": "x"}), 5) == []
    assert feed.bad == 2
    # the busy per-robot streams only on demand; keys that are not the swarm's never
    sensors = m.Sensors(1, 0.02, 0.02, (1.0,), (0.0, 0.0)).to_wire()
    assert ff.Feed().feed("swarm/robot/1/sensors", sensors, 6) == []
    assert ff.Feed(everything=True).feed("swarm/robot/1/sensors", sensors, 6)
    assert ff.Feed().feed("elsewhere/thing", FORMATION, 7) == []
    assert ff.schema("swarm/robot/4/state")[0] == "State"


def test_feed_draws_only_the_worlds_truth():
    """Junk that decodes as truth (far-future, past or repeated ticks) is not drawn, and does
    not start a new run."""
    feed = ff.Feed()
    for k in range(10):
        assert feed.feed("swarm/world/truth", _truth(k, k * 0.02), 2)
    for junk in (_truth(10**12, 1e9), _truth(-1, -0.02), _truth(3, 0.06)):
        assert feed.feed("swarm/world/truth", junk, 3) == []
    assert feed.restarts == 0 and feed.bad == 3 and feed.last_truth.tick == 9
    assert feed.feed("swarm/world/truth", _truth(10, 0.2), 4)


def test_feed_starts_a_new_run_afresh_with_its_s():
    feed = ff.Feed()
    feed.feed("swarm/formation", FORMATION, 1)
    for k in range(50):
        feed.feed("swarm/world/truth", _truth(k, k * 0.02), 2)
    # a new run on the same router: its S has a lower version than the old run's last
    old = m.FormationMsg(5, m.FormationMsg.from_wire(FORMATION).teams).to_wire()
    feed.feed("swarm/formation", old, 3)
    # its first tick is taken once the next follows it (junk with one tick never is)
    assert feed.feed("swarm/world/truth", _truth(0, 0.0, n=2), 4) == [] and feed.restarts == 0
    out = dict(feed.feed("swarm/world/truth", _truth(1, 0.02, n=2), 4))
    assert feed.restarts == 1 and viz.SCENE in out  # a scene at once: its clock started again
    assert json.loads(out[viz.METRICS])["version"] == 5
    assert {e["id"] for e in json.loads(out[viz.SCENE])["entities"]} >= {"robot/1", "robot/2"}
    again = json.loads(feed.scene_again(5))
    assert any(e["id"] == "trails" for e in again["entities"])


# --- real processes --------------------------------------------------------------------------

@pytest.mark.e2e
@pytest.mark.timing
def test_serves_a_realtime_swarm(spawn, free_port):
    run = up(spawn, free_port, "--n", "4", "--formation", "wedge", "--clock", "realtime",
             "--duration", "90", "--seed", "2")
    port = find_free_port()
    fox = spawn(swarm("foxglove", "--port", port, "--connect", f"tcp/127.0.0.1:{free_port}"))
    line = fox.expect("foxglove at", timeout=30)
    assert f"ws://127.0.0.1:{port}" in line and "live swarm" in line
    wait_listening(port, fox)
    got, cpu = timed_session(port, [viz.SCENE, viz.METRICS, "swarm/world/truth",
                                    "swarm/formation"], 8.0, fox)
    # at least half the 8 s window in sim time: generous, as a loaded machine runs a realtime
    # world late (the count itself is against sim time)
    rates = check_served(got, {1, 2, 3, 4}, "realtime swarm", min_sim_s=4.0)
    keep("realtime", "tests/test_foxglove.py::test_serves_a_realtime_swarm", robots=4,
         source="swarm up --n 4 --formation wedge --clock realtime", cpu_percent=round(cpu, 1),
         **rates)
    assert got["frames"][viz.METRICS], "no metrics"
    assert got["frames"]["swarm/formation"], "S is sent again to a client that comes later"
    assert {"swarm/robot/1/state", "swarm/event", "swarm/world/info"} <= set(got["channels"])
    stop(fox)
    assert any("client(s)" in e and f"ws://127.0.0.1:{port}" in e for e in fox.err), fox.err[-3:]
    run.proc.send_signal(signal.SIGINT)
    assert run.wait(timeout=30) == 0


@pytest.mark.e2e
def test_plays_a_recording(spawn, free_port, tmp_path):
    rec = tmp_path / "run.mcap"
    run = up(spawn, free_port, "--n", "5", "--formation", "wedge", "--clock", "lockstep",
             "--duration", "12", "--seed", "4", "--record", str(rec))
    assert run.wait(timeout=100) == 0, run.err[-5:]
    port = find_free_port()
    fox = spawn(swarm("foxglove", str(rec), "--port", port, "--loop"))
    assert "recording" in fox.expect("foxglove at", timeout=30)
    wait_listening(port, fox)
    got, cpu = timed_session(port, [viz.SCENE, viz.METRICS, "swarm/world/truth",
                                    "swarm/event"], 6.0, fox)
    rates = check_served(got, {1, 2, 3, 4, 5}, "recording", min_sim_s=3.0)  # of the 6 s, at x1
    keep("recording", "tests/test_foxglove.py::test_plays_a_recording", robots=5,
         source="a lockstep recording of 5 robots, --loop at --rate 1", cpu_percent=round(cpu, 1),
         **rates)
    stop(fox)


@pytest.mark.e2e
def test_swarm_up_foxglove_serves_the_run(spawn, free_port):
    port = find_free_port()
    run = up(spawn, free_port, "--n", "3", "--formation", "triangle", "--clock", "lockstep",
             "--duration", "600", "--foxglove", "--foxglove-port", str(port))
    deadline = time.monotonic() + 40
    while not any("swarm up: foxglove at" in e for e in run.err) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert any(f"swarm up: foxglove at ws://127.0.0.1:{port}" in e for e in run.err), run.err[-5:]
    got = session(port, [viz.SCENE], 3.0)
    assert got["frames"][viz.SCENE], "no scene"
    run.proc.send_signal(signal.SIGINT)
    assert run.wait(timeout=30) == 0


def test_bad_input_is_exit_2_naming_the_flag(spawn, tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        child = spawn(swarm("foxglove", "--port", port, "--connect", "tcp/127.0.0.1:1"))
        assert child.wait(timeout=30) == 2
        assert any("--port" in e and str(port) in e for e in child.err), child.err
    bad = tmp_path / "not.mcap"
    bad.write_text("hello")
    for args, flag in ((["--rate", "0", str(bad)], "--rate"), (["--loop"], "--loop"),
                       ([str(tmp_path / "none.mcap")], "no such file"), ([str(bad)], "not an MCAP"),
                       (["--port", "70000"], "--port")):
        child = spawn(swarm("foxglove", *args))
        assert child.wait(timeout=30) == 2, args
        assert len(child.err) == 1 and flag in child.err[0], (args, child.err)


def test_without_a_router_it_says_so_and_stops_cleanly(spawn):
    port = find_free_port()
    fox = spawn(swarm("foxglove", "--port", port, "--connect", f"tcp/127.0.0.1:{find_free_port()}"))
    fox.expect("foxglove at", timeout=30)
    wait_listening(port, fox)
    got = session(port, [viz.SCENE], 1.0, from_frame=False)  # it serves (nothing yet)
    assert viz.SCENE in got["channels"]
    stop(fox)
    assert any("retrying" in e for e in fox.err), fox.err[-3:]  # the last status line
