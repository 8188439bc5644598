"""Tools over recordings: reader, report, plot, recover, replay, Foxglove channels.

Most tests use a synthetic recording written with the real Recorder, whose numbers are known
by construction (below); the others run real processes over real Zenoh. Nothing asserts
speed: timings are printed.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from swarm.bus import Bus
from swarm.cli import main as cli
from swarm.recording import ReadEnd, is_complete, key_matches, load, samples, team_series
from tests.helpers import wait_for
from tests.helpers.npm import node_check
from tests.helpers.recordings import (
    DT,
    GAP,
    KILL_AT,
    T0,
    TICKS,
    error_at,
    first_held,
    formed_by_hand,
    synthetic,
    truth_on_disk,
)
from tools.recover import recover
from tools.report import formed_at


@pytest.fixture(scope="module")
def synth(tmp_path_factory) -> Path:
    return synthetic(tmp_path_factory.mktemp("synth") / "synthetic.mcap")


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "swarm.cli", *args], capture_output=True, text=True,
                          timeout=60)


# --- reading -----------------------------------------------------------------------------------


def test_key_expressions():
    assert key_matches("swarm/robot/*/cmd", "swarm/robot/12/cmd")
    assert not key_matches("swarm/robot/*", "swarm/robot/12/cmd")
    assert key_matches("swarm/**", "swarm/robot/12/cmd") and key_matches("swarm/**", "swarm")
    assert key_matches("**/cmd", "swarm/robot/1/cmd") and not key_matches("**/cmd", "swarm/robot/1/pose")
    assert key_matches("swarm/robot/1$*/cmd", "swarm/robot/12/cmd")
    assert not key_matches("swarm/robot/1$*/cmd", "swarm/robot/2/cmd")


def test_bad_files_are_one_line_input_errors(tmp_path, capsys):
    junk = tmp_path / "junk.mcap"
    junk.write_text("not an mcap file\n")
    for cmd in (["report"], ["plot", "--out", str(tmp_path)], ["replay", "--connect", "tcp/127.0.0.1:9"],
                ["recover", "-o", str(tmp_path / "o.mcap")]):
        for f, why in ((tmp_path / "missing.mcap", "no such file"), (junk, "not an MCAP file")):
            assert cli([cmd[0], str(f), *cmd[1:]]) == 2
            err = capsys.readouterr().err
            assert why in err and err.count("\n") == 1, err


def test_bad_flags_are_input_errors(synth, tmp_path, capsys):
    assert cli(["replay", str(synth), "--rate", "0"]) == 2
    assert "--rate" in capsys.readouterr().err
    assert cli(["plot", str(synth), "--out", str(tmp_path), "--robot", "9"]) == 2
    assert "--robot: robot 9 has no state samples" in capsys.readouterr().err


def test_recorder_round_trip_with_foxglove_channels(synth):
    run = load(synth)
    assert run.end.complete and run.bad == 0
    assert [t.tick for t in run.truth] == list(range(TICKS))
    assert run.counts["swarm/robot/1/cmd"] == TICKS - len(GAP)
    assert "/viz/scene" not in run.counts  # the analysis reads bus samples only
    viz = [s for s in samples(synth, keys=["/viz/**"])]
    scenes = [json.loads(s.data) for s in viz if s.key == "/viz/scene"]
    metrics = [json.loads(s.data) for s in viz if s.key == "/viz/metrics"]
    assert {s.encoding for s in viz} == {"json"}
    assert len(metrics) == TICKS and len(scenes) == pytest.approx(TICKS * DT / 0.1, abs=1)
    # the metrics carry eq. (36) as the analysis computes it
    series = team_series(run)
    assert [x["formation_error"][0] for x in metrics] == pytest.approx(list(series.error))
    last = scenes[-1]
    ids = {e["id"] for e in last["entities"]}
    assert {"robot/1", "robot/2", "robot/3", "links", "obstacles", "targets", "slots"} <= ids
    with_trails = [sc for sc in scenes if any(e["id"] == "trails" for e in sc["entities"])]
    assert len(with_trails) == pytest.approx(len(scenes) / 5, abs=1)  # sent as they grow, at 2 Hz
    assert all(not sc["deletions"] for sc in scenes)  # no robot left the world
    r3 = next(e for e in last["entities"] if e["id"] == "robot/3")
    assert {"key": "alive", "value": "False"} in r3["metadata"]  # drawn grey: it was lost
    obstacle = next(e for e in last["entities"] if e["id"] == "obstacles")["cubes"][0]
    assert obstacle["pose"]["position"]["x"] == 11.0 and obstacle["size"]["x"] == 2.0


def test_truncated_file_reads_to_its_last_complete_chunk(tmp_path):
    whole = synthetic(tmp_path / "whole.mcap", chunk_size=8 * 1024)
    data = whole.read_bytes()
    all_keys = [(s.key, s.log_time) for s in samples(whole)]
    for frac in (0.2, 0.5, 0.9, 0.999):
        cut = tmp_path / f"cut{frac}.mcap"
        cut.write_bytes(data[: int(len(data) * frac)])
        end = ReadEnd()
        got = [(s.key, s.log_time) for s in samples(cut, end=end)]
        assert got == all_keys[: len(got)] and len(got) > 0  # a prefix, in order
        assert not end.complete and end.error
        assert not is_complete(cut)
        out = recover(cut, tmp_path / f"rec{frac}.mcap")
        assert out.messages == len(got) and not out.complete
        assert is_complete(tmp_path / f"rec{frac}.mcap")
        assert [(s.key, s.log_time) for s in samples(tmp_path / f"rec{frac}.mcap")] == got
    assert recover(whole, tmp_path / "again.mcap").complete


# --- report --------------------------------------------------------------------------------


def first_good(t0: float) -> float:
    """The first tick at or after t0 with error_at(t) < 10 % of 1.5 m, by hand."""
    k = math.ceil(t0 / DT - 1e-9)
    while error_at(k * DT) >= 0.15:
        k += 1
    return k * DT


def test_report_numbers_are_the_constructed_ones(synth, capsys):
    assert cli(["report", str(synth), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    (team,) = r["teams"]
    s1, s2 = team["segments"]
    assert (s1["version"], s1["robots"], s2["version"], s2["robots"]) == (1, [1, 2, 3], 2, [1, 2])
    assert s1["spacing"] == pytest.approx(1.5) and s1["threshold"] == pytest.approx(0.15)
    good = first_good(0.0)  # 8.5 s (1 - 0.1 * 8.5 rounds to just under 0.15)
    assert s1["formed_at"] == pytest.approx(good) and s1["time_to_formation"] == pytest.approx(good)
    assert s1["max_error"] == pytest.approx(error_at(good))
    after = [error_at(k * DT) for k in range(TICKS) if good - 1e-9 <= k * DT < KILL_AT + DT / 2]
    assert s1["mean_error"] == pytest.approx(sum(after) / len(after), rel=1e-3)
    # robot 2 is thrown off for 1 s after the kill: good again when it is back
    # (S v2 was recorded after the truth of the kill tick: it governs from the next tick on)
    assert s2["t_start"] == pytest.approx(KILL_AT + DT) and s2["formed_at"] == pytest.approx(KILL_AT + 1)
    # clearances, surface to surface with 0.3 m bodies: robots 1.5 m apart at best; robot 2
    # passes 3 - 1.5 sin(pi/4) below the obstacle's lower edge (y = 3)
    assert r["clearance"]["robot_robot"]["min"] == pytest.approx(1.5 - 0.3, abs=1e-6)
    assert r["clearance"]["robot_obstacle"]["min"] == pytest.approx(3 - 1.5 * math.sin(math.pi / 4) - 0.15,
                                                                    abs=1e-6)
    assert r["clearance"]["robot_obstacle"]["robot"] == 2
    assert r["collisions"] == {"events": [], "overlaps": []}
    (f,) = r["failures"]  # the shutdown's robot_lost events are not failures
    assert (f["robot"], f["source"], f["team"]) == (3, "kill event", 1)
    assert f["failed_at"] == pytest.approx(KILL_AT) and f["detection_s"] == pytest.approx(0.0)
    assert f["detection_wall_ms"] == pytest.approx(40.0, abs=0.1)
    assert f["recovered_at"] == pytest.approx(KILL_AT + 1) and f["recovery_s"] == pytest.approx(1.0)
    keys = r["messages"]["keys"]
    assert keys["swarm/robot/1/cmd"]["missing"] == 3 and keys["swarm/robot/1/cmd"]["gaps"] == [[100, 102]]
    assert keys["swarm/robot/3/cmd"] == {"count": 750, "first": 0, "last": 749, "missing": 0,
                                         "duplicates": 0, "gaps": []}
    assert keys["swarm/world/truth"]["missing"] == 0
    assert "/viz/scene" not in keys


def test_report_table(synth, capsys):
    assert cli(["report", str(synth)]) == 0
    out = capsys.readouterr().out
    print(out)
    assert f"{first_good(0.0):.2f} s" in out and "robot 3 (team 1) failed at 15.00 s (kill event)" in out
    assert "swarm/robot/1/cmd" in out and "100-102" in out


# --- plot ----------------------------------------------------------------------------------


def test_plot_writes_the_three_figures(synth, tmp_path, capsys):
    assert cli(["plot", str(synth), "--out", str(tmp_path / "figs"), "--every", "4"]) == 0
    printed = capsys.readouterr().out.split()
    names = sorted(Path(p).name for p in printed)
    assert names == ["attractors_R2.png", "errors.png", "trajectories.png"]  # R2: the last with states
    for p in printed:
        assert Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and Path(p).stat().st_size > 10_000


def test_formed_at_on_hand_made_series():
    """formed_at: the first tick time in [start, stop) from which the team is good for 1 s
    (held exactly 1 s counts), on series whose answer is known by construction."""
    t = [round(0.02 * k, 2) for k in range(501)]  # 0 .. 10 s at 20 ms

    def good(*spans):  # good on [a, b) for each span
        return [any(a <= x < b for a, b in spans) for x in t]

    # good for 0.5 s, broken, then good from 2.0 s on: 2.0
    assert formed_at(t, good((1.0, 1.5), (2.0, 99)), 0.0, 99) == 2.0
    # good from 3.0 to 4.0 exactly (ticks 3.00 .. 4.00 all good): held 1 s, formed at 3.0;
    # one tick short of it (3.00 .. 3.98) is not
    assert formed_at(t, good((3.0, 4.01)), 0.0, 99) == 3.0
    assert formed_at(t, good((3.0, 3.99)), 0.0, 99) is None
    # one bad tick restarts the hold
    assert formed_at(t, good((1.0, 5.0), (5.02, 99)), 0.0, 99) == 1.0
    assert formed_at(t, good((1.0, 1.6), (1.62, 99)), 0.0, 99) == 1.62
    # the window: what came before `start` does not count, the hold must end before `stop`
    assert formed_at(t, good((0.0, 99)), 4.0, 99) == 4.0
    assert formed_at(t, good((0.0, 99)), 0.0, 0.9) is None
    assert formed_at(t, good((6.0, 99)), 0.0, 6.9) is None
    assert formed_at(t, good((6.0, 99)), 0.0, 7.02) == 6.0
    assert formed_at(t, good(), 0.0, 99) is None


def test_hexagon_run_plot_and_report_agree(spawn, tmp_path):
    """A real six-robot hexagon: the figures, and a report whose time to formation is where
    every follower comes within 10 % of its own row's distance and stays, as computed by
    hand from the recording's truth and S (tests/helpers/recordings.formed_by_hand: the rule
    written again, not the report's code). The run is the in-process engine's: the tools
    are under test here, and its recording is a lockstep swarm's (tests/test_inproc.py)."""
    path = tmp_path / "hex.mcap"
    child = spawn([sys.executable, "-m", "swarm.cli", "up", "--n", "6", "--formation", "hexagon",
                   "--clock", "lockstep", "--duration", "24", "--seed", "1", "--quiet",
                   "--engine", "inproc", "--record", str(path)])
    assert child.wait(timeout=100) == 0, child.err[-10:]
    figs = run_cli("plot", str(path), "--out", str(tmp_path / "figs"))
    assert figs.returncode == 0, figs.stderr
    assert sorted(Path(p).name for p in figs.stdout.split()) == ["attractors_R6.png", "errors.png",
                                                                  "trajectories.png"]
    rep = run_cli("report", str(path), "--json")
    assert rep.returncode == 0, rep.stderr
    segs = json.loads(rep.stdout)["teams"][0]["segments"]
    print(run_cli("report", str(path)).stdout)
    run = load(path)
    assert len({f.version for _, f in run.formations}) == 1 and len(segs) == 1, \
        "one S in this run: the hand computation takes the S of each tick as one"
    (seg,) = segs
    by_hand = formed_by_hand(run)
    want = first_held(by_hand)
    assert want is not None, "the hexagon did not form in 24 s (by hand)"
    assert seg["formed_at"] == pytest.approx(want, abs=1e-6)
    assert seg["time_to_formation"] == pytest.approx(want - seg["t_start"], abs=1e-6)
    # the errors once formed: the mean of the followers' distances from their slots (36),
    # placed by the lead robot's pose (the report's series; checked in
    # test_report_numbers_are_the_constructed_ones on the synthetic recording)
    s = team_series(run)
    once = s.error[s.t >= want - 1e-9]
    assert seg["mean_error"] == pytest.approx(once.mean())
    assert seg["max_error"] == pytest.approx(once.max())


# --- replay --------------------------------------------------------------------------------


class Collector:
    def __init__(self, endpoint: str, key: str = "**"):
        self.got: list[tuple[str, bytes, bytes | None, float]] = []
        self.lock = threading.Lock()
        self.bus = Bus(endpoint)
        self.bus.subscribe(key, self.on)

    def on(self, key, payload, attachment):
        with self.lock:
            self.got.append((key, bytes(payload), attachment and bytes(attachment), time.monotonic()))


@pytest.mark.timing
def test_replay_at_rate_10_delivers_exactly_the_recorded_samples(synth, router, spawn):
    keys = ["swarm/robot/*/cmd", "swarm/event", "swarm/formation"]
    want = [(s.key, s.data) for s in samples(synth, keys=keys)]
    span = (max(s.log_time for s in samples(synth, keys=keys)) - min(
        s.log_time for s in samples(synth, keys=keys))) / 1e9
    sub = Collector(router)
    try:
        time.sleep(0.5)  # let the subscription reach the router
        args = [sys.executable, "-m", "swarm.cli", "replay", str(synth), "--rate", "10", "--connect", router]
        for k in keys:
            args += ["--topics", k]
        child = spawn(args)
        assert child.wait(timeout=60) == 0, child.err[-5:]
        wait_for(lambda: len(sub.got) >= len(want), 10, f"{len(want)} samples", every=0.02)
        got = list(sub.got)
    finally:
        sub.bus.close()
    print(f"recorded span {span:.2f} s; replayed at rate 10 in {got[-1][3] - got[0][3]:.2f} s "
          f"({len(got)} samples); replay said: {child.out[-1]}")
    assert [(k, p) for k, p, _a, _t in got] == want  # exactly those samples, in order
    assert {a for _k, _p, a, _t in got} == {b"replay"}
    assert f"sent {len(want)} samples" in child.out[-1]


@pytest.mark.timing
def test_replay_window_and_exclude(synth, router, spawn):
    keep = [s for s in samples(synth, exclude=["swarm/robot/**"])
            if 5.0 <= (s.log_time - T0) / 1e9 <= 7.0 and not s.key.startswith("/viz/")]
    sub = Collector(router)
    try:
        time.sleep(0.5)
        child = spawn([sys.executable, "-m", "swarm.cli", "replay", str(synth), "--rate", "4",
                       "--start-offset", "5", "--duration", "2", "--exclude", "swarm/robot/**",
                       "--connect", router])
        assert child.wait(timeout=60) == 0, child.err[-5:]
        wait_for(lambda: len(sub.got) >= len(keep), 10, f"{len(keep)} samples", every=0.02)
        got = [(k, p) for k, p, _a, _t in sub.got]
    finally:
        sub.bus.close()
    assert got == [(s.key, s.data) for s in keep] and len(got) == 101


@pytest.mark.timing
def test_replay_stops_cleanly_on_ctrl_c(synth, router, spawn):
    sub = Collector(router, "swarm/world/truth")
    try:
        time.sleep(0.5)
        child = spawn([sys.executable, "-m", "swarm.cli", "replay", str(synth), "--rate", "0.5",
                       "--loop", "--connect", router])
        wait_for(lambda: len(sub.got) >= 5, 20, "5 samples", child, every=0.02)
        assert sub.got, child.err[-5:]
        os.kill(child.pid, signal.SIGINT)
        assert child.wait(timeout=20) == 130
    finally:
        sub.bus.close()
    assert "(interrupted)" in child.out[-1]


# --- crash safety ----------------------------------------------------------------------------


def supervisor_of(pid: int) -> int | None:
    for task in Path(f"/proc/{pid}/task").iterdir():
        for child in (task / "children").read_text().split():
            cmd = Path(f"/proc/{child}/cmdline").read_bytes().replace(b"\0", b" ").split()
            if b"supervisor" in cmd:
                return int(child)
    return None


@pytest.mark.timing
def test_supervisor_sigkilled_mid_run(spawn, free_port, tmp_path):
    path = tmp_path / "killed.mcap"
    up = spawn([sys.executable, "-m", "swarm.cli", "up", "--n", "3", "--formation", "triangle",
                "--clock", "realtime", "--duration", "60", "--quiet",
                "--listen", f"tcp/127.0.0.1:{free_port}", "--record", str(path)])
    deadline = time.monotonic() + 40
    while time.monotonic() < deadline and truth_on_disk(path) < 200:
        time.sleep(0.5)  # four seconds of truth on disk, the recorder flushing as it goes
    sup = supervisor_of(up.pid)
    assert sup is not None, up.err[-5:]
    time.sleep(0.7)  # kill somewhere between two flushes
    os.kill(sup, signal.SIGKILL)
    killed_at = time.time_ns()
    deadline = time.monotonic() + 20  # the run goes on without it: robots keep their S
    while time.monotonic() < deadline and not any("supervisor died" in x for x in up.err):
        time.sleep(0.2)
    assert up.proc.poll() is None, up.err[-5:]
    up.proc.send_signal(signal.SIGTERM)
    assert up.wait(timeout=30) == 1  # a run that lost its supervisor did not go well
    assert any("the robots keep their last S" in x for x in up.err), up.err[-5:]
    assert not is_complete(path)
    last = max(s.log_time for s in samples(path))
    missing = (killed_at - last) / 1e9
    print(f"recording ends {missing:.3f} s before the SIGKILL")
    assert missing < 1.5  # the recorder closes a chunk at least every second
    rep = run_cli("report", str(path))
    assert rep.returncode == 0 and "cut off" in rep.stdout, rep.stderr
    rec = run_cli("recover", str(path), "-o", str(tmp_path / "recovered.mcap"))
    assert rec.returncode == 0, rec.stderr
    kept = sum(1 for _ in samples(path))
    assert f"kept {kept} messages" in rec.stdout
    (verdict,) = node_check(tmp_path / "recovered.mcap")
    assert verdict["ok"], verdict.get("error")
    assert verdict["messages"] == verdict["summary_messages"] == kept
