"""A run recorded in segments (a supervisor restarted records into FILE.seg2.mcap, ...):
`swarm report` and every reader load them as one run, and `swarm recover FILE` writes one
complete file of all of them that the `mcap` library reads back whole."""

from __future__ import annotations

import subprocess

from mcap.reader import make_reader

from swarm import messages as m
from swarm.recording import is_complete, load, segment_path, segments
from swarm.supervisor.recorder import Recorder
from tests.helpers import swarm


def _truth(tick: int) -> bytes:
    return m.Truth(tick, tick * 0.02, {1: (tick * 0.01, 0.0, 0.0, 0.4)}).to_wire()


def _record(path, ticks, close=True) -> None:
    rec = Recorder(path, {"scenario": "seg"}, derive_viz=False)
    for k in ticks:
        rec.write("swarm/world/truth", _truth(k), log_time_ns=1_000_000_000 + k * 20_000_000)
    rec.write("swarm/event", m.Event(ticks[-1] * 0.02, "robot_up", 1).to_wire(),
              log_time_ns=1_000_000_000 + ticks[-1] * 20_000_000)
    if close:
        rec.close()
    else:  # as a SIGKILLed supervisor leaves it: chunks flushed, no footer
        rec._stop.set()
        rec._timer.join()
        with rec._lock:
            rec._flush_locked()
            rec.closed = True
        rec._f.close()


def test_segments_read_as_one_run_and_recover_to_one_file(tmp_path):
    first = tmp_path / "run.mcap"
    _record(first, list(range(0, 50)), close=False)  # killed
    _record(segment_path(first, 2), list(range(60, 100)))  # ticks 50-59: nobody recorded
    _record(segment_path(first, 3), list(range(100, 120)))
    assert segment_path(first, 2).name == "run.seg2.mcap"
    assert [p.name for p in segments(first)] == ["run.mcap", "run.seg2.mcap", "run.seg3.mcap"]

    run = load(first)
    assert [tr.tick for tr in run.truth] == [*range(50), *range(60, 120)]
    assert [e.complete for _, e in run.segment_ends] == [False, True, True]
    assert len(run.events) == 3

    rep = subprocess.run(swarm("report", str(first), "--json"), capture_output=True, text=True,
                         timeout=60)
    assert rep.returncode == 0, rep.stderr
    assert '"swarm/world/truth"' in rep.stdout and '"missing": 10' in rep.stdout

    out = tmp_path / "whole.mcap"
    r = subprocess.run(swarm("recover", str(first), "-o", str(out)), capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "kept 113 messages" in r.stdout and "3 segments, 1 cut off" in r.stdout, r.stdout
    assert is_complete(out)
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 113
        assert sorted(c.topic for c in summary.channels.values()) == ["swarm/event",
                                                                       "swarm/world/truth"]
        ticks = [m.Truth.from_wire(msg.data).tick for _, ch, msg in reader.iter_messages()
                 if ch.topic == "swarm/world/truth"]
    assert ticks == [*range(50), *range(60, 120)]
