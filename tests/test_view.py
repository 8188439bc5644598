"""swarm view: the frames it computes, its HTTP server, the recording player, and the page in
headless Chromium on a live swarm (robots move, a kill from the page re-plans, the banner
when the swarm stops) and with 100 robots (frames per second).

The browser tests need node, Debian's chromium and tests/browser/node_modules (installed
here on first use from package-lock.json); they skip, saying which is missing, without them.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from swarm import formation as fm
from swarm import messages as m
from swarm.bodies import BODIES
from swarm.supervisor.recorder import Recorder
from swarm.view import model as vm
from swarm.view.replay import Replay
from tests.helpers import ROOT, find_free_port, swarm, up
from tests.helpers.figures import keep
from tests.helpers.npm import npm_ready

BROWSER_DIR = ROOT / "tests" / "browser"
# screenshots go to docs/figures only when asked (SWARM_UPDATE_FIGURES=1), so that a test run
# leaves the tree clean
DOC_FIGURES = ROOT / "docs" / "figures"


def figures(tmp_path: Path) -> Path:
    """Where a test's screenshots go: docs/figures when asked, else the test's own folder."""
    return DOC_FIGURES if os.environ.get("SWARM_UPDATE_FIGURES") else tmp_path
CHROMIUM = os.environ.get("CHROMIUM", "/usr/bin/chromium")


# --- a recording made to order ----------------------------------------------------------------

def write_recording(path: Path, n: int = 6, seconds: float = 10.0, dt: float = 0.02,
                    kill: tuple[int, float] | None = None, every: int = 1) -> fm.Formation:
    """A wedge of n robots driving along x, slightly off their slots, with IR readings and
    states (every `every` ticks), two obstacles (one moving), S v1, and with `kill` =
    (robot, t) a loss and S v2. Payloads are packed by hand (to_wire is slow for 100 robots)
    and read back by the strict decoders."""
    f = fm.generate("wedge", n)
    body = BODIES["paper-sim"]
    obstacles = ({"kind": "circle", "center": [8.0, -3.0], "radius": 0.4, "velocity": [0.0, 0.3]},
                 {"kind": "rect", "center": [4.0, 4.0], "size": [1.0, 0.5], "angle": 0.3,
                  "velocity": [0.0, 0.0]})
    rec = Recorder(path, derive_viz=False)
    ns = 1_000_000_000
    def raw(key, d, t):
        rec.write(key, m.pack(d), log_time_ns=ns + int(t * 1e9))

    def put(key, msg, t):
        raw(key, msg.to_dict(), t)

    put("swarm/world/info", m.WorldInfo(0.0, "paper-sim", 0.3, "radio", "lockstep", dt,
                                        tuple(f.rows), obstacles), 0.0)
    put("swarm/formation", m.FormationMsg(1, ({"lead": f.lead, "target": (30.0, 0.0),
                                               "rows": f.to_wire_rows(), "name": f.name},)), 0.0)
    put("swarm/event", m.Event(0.0, "formation", None, {"version": 1, "why": "start", "leads": "1"}), 0.0)
    cur = f
    for k in range(int(round(seconds / dt)) + 1):
        t = k * dt
        if kill and abs(t - kill[1]) < dt / 2:
            put("swarm/event", m.Event(t, "robot_lost", kill[0], {"how": "liveliness"}), t)
            rows = {i: r for i, r in f.rows.items() if i != kill[0]}
            rows = {i: fm.Row(f.rows[kill[0]].leader, r.dpsi, r.l) if r.leader == kill[0] else r
                    for i, r in rows.items()}
            cur = fm.Formation(rows, "wedge")
            put("swarm/formation", m.FormationMsg(2, ({"lead": cur.lead, "target": (30.0, 0.0),
                                                       "rows": cur.to_wire_rows(), "name": "wedge"},)), t)
        lead = (0.3 * t, 0.4 * math.sin(0.2 * t), 0.08 * math.cos(0.2 * t))
        slots = fm.world_slots(f, lead)
        robots = {}
        for i, (sx, sy) in slots.items():
            wob = 0.0 if i == f.lead else 0.1 * math.sin(0.7 * t + i)
            robots[i] = (sx + wob, sy - wob, lead[2] + 0.2 * wob, 0.3)
        raw("swarm/world/truth", {"v": 1, "tick": k, "t": t, "obstacles": [[8.0, -3.0 + 0.3 * t], [4.0, 4.0]],
                                  "robots": {str(i): list(p) for i, p in robots.items()}}, t)
        if k % every:
            continue
        for i in f.rows:
            ir = [body.range_max if (s + k // 10 + i) % 4 else 0.3 for s in range(9)]
            raw(f"swarm/robot/{i}/sensors", {"v": 1, "tick": k, "t": t, "dt": dt, "ir": ir,
                                             "odom": [0.006, 0.0]}, t)
            row = cur.rows.get(i)
            raw(f"swarm/robot/{i}/state", {
                "v": 1, "tick": k, "t": t, "phi": robots[i][2], "speed": 0.3, "omega": 0.0,
                "mode": row.kind() if row else "idle", "leader": row.leader if row else 0,
                "obstacle": False, "u_obs": 0.0, "v_des": 0.3, "attractors": [0.0], "repellers": []}, t)
    rec.close()
    return f


class FakeHub:
    def __init__(self):
        self.sent: list[tuple[str, dict]] = []

    def publish(self, kind, data, latest=False):
        json.dumps(data)  # everything sent must be JSON
        self.sent.append((kind, data))

    def last(self, kind):
        return next(d for k, d in reversed(self.sent) if k == kind)


# --- frames -------------------------------------------------------------------------------------

def test_frame_has_poses_slots_rays_and_error():
    f = fm.preset("hexagon")
    lead = (1.0, 2.0, 0.5)
    slots = fm.world_slots(f, lead)
    robots = {i: (x + 0.1, y, 0.5, 0.2) for i, (x, y) in slots.items()}
    robots[1] = (*lead, 0.2)
    tr = m.Truth(7, 0.14, robots, ((3.0, 4.0),))
    ir = {2: (0.6,) * 8 + (0.12345,)}
    fr = vm.frame(tr, vm.teams_of(m.FormationMsg(1, ({"lead": 1, "target": None,
                                                      "rows": f.to_wire_rows()},))), ir)
    assert fr["tick"] == 7 and fr["r"][:4] == [1, 1.0, 2.0, 0.5] and len(fr["r"]) == 24
    assert fr["ir"][0] is None and fr["ir"][1][-1] == 0.123  # millimetres
    assert fr["ob"] == [3.0, 4.0]
    got = {fr["sl"][k]: (fr["sl"][k + 1], fr["sl"][k + 2]) for k in range(0, len(fr["sl"]), 3)}
    assert set(got) == {2, 3, 4, 5, 6}  # every follower's ghost, not the lead's
    for i, (x, y) in got.items():
        assert math.hypot(x - slots[i][0], y - slots[i][1]) < 1e-3
    assert fr["e"] == [pytest.approx(0.1, abs=1e-4)]  # each follower 0.1 m off its slot
    json.dumps(fr)


def test_trails_errors_and_log_throttle():
    trails, errors, log = vm.Trails(), vm.ErrorHistory(), vm.Log()
    due = [trails.feed(m.Truth(k, k * 0.02, {1: (k * 0.01, 0.0, 0.0, 0.0)})) for k in range(100)]
    assert sum(d is not None for d in due) == 8  # 2 s of sim time, a point every 0.25 s
    assert len(trails.snapshot()["1"]) == 16
    assert trails.feed(m.Truth(0, 0.0, {1: (0.0, 0.0, 0.0, 0.0)})) is not None  # new run: reset
    assert trails.snapshot()["1"] == [0.0, 0.0]
    for k in range(50):
        errors.feed(k * 0.02, [0.5])
    assert len(errors.snapshot()["t"]) == 10
    lines = [log.feed(m.Event(k * 0.02, "collision", 3)) for k in range(200)]
    assert sum(x is not None for x in lines) == 1  # one line for 4 s of contact
    assert log.feed(m.Event(4.0, "collision", 4)) is not None  # another robot
    assert log.feed(m.Event(7.0, "collision", 3)) is not None  # a new contact, 3 s later
    assert log.feed(m.Event(1.0, "robot_lost", 3, {"how": "liveliness"}))["text"] == "R3 lost (liveliness)"
    assert log.feed(m.Event(1.0, "world_stats", None, {"ticks": 5})) is None


def test_world_message_gives_sensor_geometry_and_polygon_centres():
    info = m.WorldInfo(0.0, "paper-sim", 0.3, "radio", "lockstep", 0.02, (1, 2),
                       ({"kind": "polygon", "points": [[0, 0], [2, 0], [2, 2], [0, 2]]},))
    w = vm.world_msg(info)
    assert w["range"] == 0.6 and len(w["sensors"]) == 9
    assert w["obstacles"][0]["center"] == [1.0, 1.0]  # where Truth.obstacles puts it


# --- the recording player -------------------------------------------------------------------------

def test_replay_loads_plays_seeks_and_keeps_s_in_force(tmp_path):
    path = tmp_path / "run.mcap"
    write_recording(path, n=6, seconds=6.0, kill=(4, 3.0))
    rp = Replay(path)
    rp.hub = hub = FakeHub()
    rp.rec.load()
    rec = rp.rec
    assert rec.done and rec.error is None and len(rec.t) == 301 and rec.bad == 0
    assert set(rec.ir) == set(range(1, 7)) and rec.nir[1] == 9
    i3 = rec.index_at(3.0)
    # S v2 was recorded after the truth of t = 2.98, before that of t = 3.0: it governs 3.0 on
    assert rec.forms[rec.formation_at(i3 - 1)][1].version == 1
    assert rec.forms[rec.formation_at(i3)][1].version == 2
    assert rp.play({"op": "pause"})[0] == 200
    code, clock = rp.play({"op": "seek", "t": 4.0})
    assert code == 200 and clock["t"] == 4.0 and clock["playing"] is False
    snap = hub.last("snapshot")
    assert any("R4 lost" in line["text"] for line in snap["log"])
    assert len(snap["trails"]["1"]) == 2 * 17  # a point every 0.25 s from 0 to 4 s
    assert snap["errors"]["t"][-1] == pytest.approx(4.0, abs=0.11)
    fr = hub.last("frame")
    assert abs(fr["t"] - 4.0) < 0.03 and len(fr["r"]) == 24 and 4 not in fr["sl"][::3]
    st = hub.last("status")
    by_id = {r[0]: r for r in st["robots"]}
    assert by_id[4][3] == 0 and by_id[5][3] is None and st["replay"]["playing"] is False
    assert hub.last("formation")["version"] == 2
    assert rp.play({"op": "seek", "t": 1.0})[0] == 200
    assert hub.last("formation")["version"] == 1  # back before the loss: S v1 again
    assert rp.play({"op": "speed", "speed": 1000})[0] == 400
    assert rp.play({"op": "bogus"})[0] == 400
    assert rp.control({"op": "kill", "id": 1})[0] == 409


# --- the server as a process ------------------------------------------------------------------------

def http(url: str, body: dict | None = None, headers: dict | None = None, timeout: float = 5.0):
    data = None if body is None else json.dumps(body).encode()
    h = {"Content-Type": "application/json"} if body is not None else {}
    req = urllib.request.Request(url, data=data, headers={**h, **(headers or {})})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, r.headers.get("Content-Type", ""), r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.headers.get("Content-Type", ""), e.read()


def start_view(spawn, *args) -> tuple[object, str]:
    child = spawn(swarm("view", "--no-browser", *args))
    line = child.expect("view at ", timeout=20)
    return child, line.split()[2]


@pytest.mark.timing
def test_server_serves_page_events_and_guards_commands(spawn, tmp_path, free_port):
    path = tmp_path / "run.mcap"
    write_recording(path, n=4, seconds=4.0)
    child, url = start_view(spawn, str(path), "--port", str(free_port))
    assert url == f"http://127.0.0.1:{free_port}/"
    for name, ctype in (("", "text/html"), ("app.js", "text/javascript"), ("style.css", "text/css")):
        code, got, body = http(url + name)
        assert code == 200 and got.startswith(ctype) and len(body) > 500
    page = http(url)[2].decode()
    assert "http://" not in page and "https://" not in page  # nothing fetched from elsewhere
    assert "http" not in http(url + "app.js")[2].decode().replace("api/", "")
    code, _, body = http(url + "api/hello")
    hello = json.loads(body)
    assert code == 200 and hello["mode"] == "replay" and hello["palette"][0] == "#1f77b4"
    # the event stream: a hello first, then frames
    with urllib.request.urlopen(url + "events", timeout=10) as r:
        assert r.headers["Content-Type"] == "text/event-stream"
        kinds, deadline = [], time.monotonic() + 10
        while "frame" not in kinds and time.monotonic() < deadline:
            line = r.readline().decode()
            if line.startswith("event: "):
                kinds.append(line[7:].strip())
    assert kinds[0] == "hello" and "frame" in kinds
    code, _, body = http(url + "api/play", {"op": "seek", "t": 2.0})
    assert code == 200 and json.loads(body)["t"] == pytest.approx(2.0, abs=0.03)
    assert http(url + "api/control", {"op": "kill", "id": 1})[0] == 409  # a recording: no swarm
    # another site's page cannot drive the swarm through the browser
    assert http(url + "api/play", {"op": "pause"}, {"Origin": "http://evil.example"})[0] == 403
    assert http(url + "api/play", {"op": "pause"}, {"Host": f"evil.example:{free_port}"})[0] == 403
    req = urllib.request.Request(url + "api/play", data=b"op=pause",
                                 headers={"Content-Type": "application/x-www-form-urlencoded"})
    with pytest.raises(urllib.error.HTTPError) as e:
        urllib.request.urlopen(req, timeout=5)
    assert e.value.code == 400
    child.proc.send_signal(signal.SIGTERM)
    assert child.wait(timeout=10) == 0


def test_bad_input_exits_2(spawn, tmp_path, free_port):
    c = spawn(swarm("view", str(tmp_path / "missing.mcap"), "--no-browser"))
    assert c.wait(timeout=20) == 2 and "no such file" in "\n".join(c.err)
    path = tmp_path / "run.mcap"
    write_recording(path, n=2, seconds=1.0)
    first, _ = start_view(spawn, str(path), "--port", str(free_port))
    c = spawn(swarm("view", str(path), "--port", str(free_port), "--no-browser"))
    assert c.wait(timeout=20) == 2 and "--port" in "\n".join(c.err) and "in use" in "\n".join(c.err)


@pytest.mark.timing
def test_live_view_without_router_says_so_and_exits_cleanly(spawn, free_port):
    child, url = start_view(spawn, "--connect", f"tcp/127.0.0.1:{free_port}", "--port", "0")
    deadline = time.monotonic() + 15
    note = None
    with urllib.request.urlopen(url + "events", timeout=10) as r:
        while note is None and time.monotonic() < deadline:
            line = r.readline().decode()
            if line.startswith("data: ") and '"note"' in line:
                note = json.loads(line[6:])["note"]
    assert note and "retrying" in note
    assert http(url + "api/control", {"op": "kill", "id": 1})[0] == 503
    child.proc.send_signal(signal.SIGTERM)
    assert child.wait(timeout=15) == 0


@pytest.mark.timing
@pytest.mark.e2e
def test_swarm_up_view_starts_and_stops_the_view(spawn, free_port):
    view_port = find_free_port()
    child = up(spawn, free_port, "--n", "3", "--formation", "triangle", "--clock", "realtime",
               "--duration", "60", "--view", "--view-port", str(view_port))
    url = f"http://127.0.0.1:{view_port}/"
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not any("view at " + url in e for e in child.err):
        time.sleep(0.2)
    assert any("view at " + url in e for e in child.err), child.err[-5:]
    hello = json.loads(http(url + "api/hello")[2])
    assert hello["mode"] == "live" and hello["source"] == f"tcp/127.0.0.1:{free_port}"
    child.proc.send_signal(signal.SIGTERM)
    assert child.wait(timeout=30) == 0
    with pytest.raises(OSError):
        urllib.request.urlopen(url, timeout=2)  # the view went with the run


# --- the page in headless Chromium --------------------------------------------------------------------

def browser_unavailable() -> str | None:
    if not Path(CHROMIUM).exists():
        return f"no chromium at {CHROMIUM} (apt-get install -y chromium)"
    return npm_ready(BROWSER_DIR, "playwright-core")


@pytest.fixture
def browser_tmp():
    """A folder for the page checker's Chromium profile and Playwright's files (its TMPDIR),
    removed after the test, also when a failure killed the checker before it could clean up.
    Short, not under tmp_path: Chromium's socket path there passes the 108-byte limit. Ask
    for it before `spawn`, so that it outlives the checker."""
    d = tempfile.mkdtemp(prefix="swarm-view-")
    yield Path(d)
    shutil.rmtree(d, ignore_errors=True)


def browser(spawn, tmp: Path, *args: str):
    """The page checker in headless Chromium, with `tmp` (browser_tmp) as its TMPDIR."""
    if (why := browser_unavailable()) is not None:
        pytest.skip(f"browser tests need node and chromium: {why}")
    return spawn(["node", str(BROWSER_DIR / "view_check.mjs"), *args],
                 env={"CHROMIUM": CHROMIUM, "TMPDIR": str(tmp)})


def steps(child, until: str, timeout: float) -> dict:
    """The browser script's JSON line for step `until` (failing on its error line)."""
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        line = child.expect("{", timeout=left)
        d = json.loads(line)
        print("browser:", line)
        if "error" in d:
            pytest.fail(f"in the browser: {d['error']} (stderr: {child.err[-5:]})")
        if d.get("step") == until:
            return d
    pytest.fail(f"no step {until!r} from the browser within {timeout} s")


@pytest.mark.timing
@pytest.mark.e2e
def test_page_shows_live_swarm_and_kill_from_page_replans(browser_tmp, spawn, free_port, tmp_path):
    if (why := browser_unavailable()) is not None:
        pytest.skip(f"browser tests need node and chromium: {why}")
    ep = f"tcp/127.0.0.1:{free_port}"
    run = up(spawn, free_port, "--n", "6", "--formation", "hexagon", "--clock", "realtime",
             "--duration", "60")
    _, url = start_view(spawn, "--connect", ep, "--port", str(find_free_port()))
    shot = figures(tmp_path) / "view.png"
    page = browser(spawn, browser_tmp, "live", url, "--robots", "6", "--seconds", "10",
                   "--shot", str(shot), "--stale")
    got = steps(page, "robots", 60)
    assert got["n"] == 6 and got["rows"] == 6 and got["version"] >= 1
    moving = steps(page, "moving", 30)
    assert moving["ticks"] > 20 and moving["moved_m"] > 0.05, moving
    killed = steps(page, "killed", 30)
    assert killed["killed"] == got["lead"] and killed["lead"] != killed["killed"]
    assert killed["version"][1] > killed["version"][0] and killed["panel"][1] == f"R{killed['lead']}"
    assert any(f"R{killed['killed']} killed" in line for line in killed["log"])
    fps = steps(page, "fps", 40)
    print(f"live, 6 robots: {fps['mean']:.1f} fps (min {fps['min']:.1f}), "
          f"{fps['framesIn']:.1f} frames/s from the server")
    keep("live-6", "tests/test_view.py -k live_swarm", robots=6, clock="realtime",
         fps_mean=round(fps["mean"], 1), fps_min=round(fps["min"], 1), fps_each=fps["each"],
         frames_in_per_s=round(fps["framesIn"], 1))
    steps(page, "screenshot", 20)
    assert shot.stat().st_size > 20_000
    run.proc.send_signal(signal.SIGTERM)  # the swarm stops; the view stays
    assert run.wait(timeout=30) == 0
    stale = steps(page, "stale", 40)
    assert "no data from the swarm for" in stale["banner"]
    assert stale["later"] != stale["banner"]  # the count goes on: the page is not frozen
    done = steps(page, "done", 20)
    assert not [e for e in done["page_errors"] if "favicon" not in e], done["page_errors"]
    assert page.wait(timeout=20) == 0


@pytest.mark.timing
@pytest.mark.e2e
def test_page_keeps_20_fps_with_100_robots(browser_tmp, spawn, tmp_path):
    if (why := browser_unavailable()) is not None:
        pytest.skip(f"browser tests need node and chromium: {why}")
    path = tmp_path / "wedge100.mcap"
    t0 = time.monotonic()
    write_recording(path, n=100, seconds=24.0, kill=(7, 6.0), every=5)
    print(f"a 100-robot recording of 24 s written in {time.monotonic() - t0:.1f} s")
    _, url = start_view(spawn, str(path), "--port", str(find_free_port()))
    page = browser(spawn, browser_tmp, "fps", url, "--robots", "100", "--seconds", "10",
                   "--shot", str(figures(tmp_path) / "view-100.png"))
    got = steps(page, "fps", 100)
    print(f"100 robots in headless Chromium: {got['median']:.1f} fps (median of 10 one-second "
          f"counts {got['each']}; mean {got['mean']:.1f}, worst {got['min']:.1f}; draw "
          f"{got['drawMs']:.1f} ms at worst; {got['framesIn']:.1f} frames/s from the server)")
    assert got["robots"] == 100
    keep("recording-100", "tests/test_view.py -k 100_robots", robots=100,
         fps_median=round(got["median"], 1), fps_each=got["each"], fps_mean=round(got["mean"], 1),
         fps_min=round(got["min"], 1), draw_ms_worst=round(got["drawMs"], 1),
         frames_in_per_s=round(got["framesIn"], 1))
    # The median second: on a shared 2-core machine another job can stall every process for a
    # second (the server's frames stop too), which says nothing about the page.
    assert got["median"] >= 20, got
    assert page.wait(timeout=30) == 0


def test_live_view_takes_only_the_worlds_truth():
    """Junk that decodes as truth on a plain bus (far-future or past ticks) is not drawn and
    does not reset the tick rate; a new run on the same router is, from its second tick."""
    from swarm.view.live import Live

    live = Live("tcp/127.0.0.1:1")  # not started: its callbacks alone

    def truth(tick):
        return m.Truth(tick, tick * 0.02, {1: (float(tick), 0.0, 0.0, 0.3)}).to_wire()

    for k in range(5):
        live.on_truth("swarm/world/truth", truth(k), None)
    for junk in (truth(10**12), truth(-1), truth(2), b"\xc1"):
        live.on_truth("swarm/world/truth", junk, None)
    assert live.bad == 4 and live.truth_raw == truth(4)
    assert [k for _, k in live.ticks] == [0, 1, 2, 3, 4]
    live.on_truth("swarm/world/truth", truth(0), None)  # a new run: confirmed by its next
    live.on_truth("swarm/world/truth", truth(1), None)
    assert live.truth_raw == truth(1) and [k for _, k in live.ticks] == [1]
