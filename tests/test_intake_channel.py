"""The supervisor's recording intake over real Zenoh (swarm/supervisor/intake.py): every
sample of `swarm/**` reaches the writer through one zenoh FIFO channel, drained in batches,
with no Python callback per sample; the four keys of decisions keep their callbacks. None
is lost: what is still queued when the bus closes is written too, and a batch as large as
the FIFO (the only way it can have been full) is counted."""

from __future__ import annotations

import logging
import threading

import pytest

from swarm import messages as m
from swarm import scenario
from swarm.bus import Bus, Channel, Handle
from swarm.recording import samples
from swarm.supervisor import intake as intake_mod
from swarm.supervisor.recorder import Recorder
from swarm.supervisor.supervisor import Supervisor
from swarm.topics import Topics
from tests.helpers import wait_for

pytestmark = [pytest.mark.e2e]


def tick_samples(n: int, ticks: int) -> list[tuple[str, bytes]]:
    out = []
    for k in range(ticks):
        for i in range(1, n + 1):
            out += [(f"swarm/robot/{i}/sensors",
                     m.Sensors(k, 0.02 * k, 0.02, (0.6,) * 9, (0.006, 0.001), None, 1,
                               False).to_wire()),
                    (f"swarm/robot/{i}/pose", m.Pose(k, 0.02 * k, float(i), 0.0, 0.0, 0.3).to_wire()),
                    (f"swarm/robot/{i}/cmd", m.Cmd(k, 0.3, 0.01 * i).to_wire())]
    return out


def recording_supervisor(bus: Bus, path) -> Supervisor:
    rec = Recorder(path, {"test": "intake"}, derive_viz=False)
    return Supervisor(scenario.default(3, "column"), bus, Topics("swarm"), "keep", rec)


def test_channel_drain_after_close_hands_over_what_was_queued(router):
    with Bus(router) as bus:
        keep = bus.channel("q/**", keep="all", size=64, drain_after_close=True)
        plain = bus.channel("q/**", keep="all", size=64)
        for i in range(10):
            bus.put(f"q/{i}", b"%d" % i)
    # the bus is closed: the draining channel still gives every queued sample, then None
    got = []
    while (msg := keep.try_recv()) is not None:
        got.append(msg.payload)
    assert got == [b"%d" % i for i in range(10)]
    assert keep.recv() is None  # closed and empty: no wait
    assert plain.try_recv() is None and plain.recv() is None  # as before: closed is closed


def test_recording_takes_every_sample_from_one_channel_in_batches(router, tmp_path):
    sent = tick_samples(3, 200)
    path = tmp_path / "r.mcap"
    with Bus(router) as bus:
        sup = recording_supervisor(bus, path)
        sup.intake.listen(bus)
        t = sup.t
        # one FIFO channel on swarm/**, and callbacks on the four keys of decisions only
        channels = [h for h in bus._handles if isinstance(h, Channel)]
        callbacks = sorted(h.key for h in bus._handles if type(h) is Handle)
        assert [c.key for c in channels] == [t.everything]
        assert callbacks == sorted([t.truth, t.event, t.formation, t.world_info])
        for key, payload in sent:  # local delivery: each is queued when put returns
            bus.put(key, payload)
    # the writer was never started: all of it is still in zenoh's FIFO, now closed
    sup.finish()
    sup.rec.close()
    it = sup.intake
    assert (it.taken, it.batches, it.largest, it.full) == (len(sent), 1, len(sent), 0)
    got = [(s.key, s.data) for s in samples(path)]
    assert got == sent  # every one, in the order sent, payloads as they came


def test_a_batch_as_large_as_the_fifo_is_counted_as_possibly_full(router, tmp_path,
                                                                  monkeypatch, caplog):
    monkeypatch.setattr(intake_mod, "BACKLOG", 12)
    sent = tick_samples(2, 2)  # 12 samples: the FIFO exactly full
    with Bus(router) as bus:
        sup = recording_supervisor(bus, tmp_path / "r.mcap")
        sup.intake.listen(bus)
        for key, payload in sent:
            bus.put(key, payload)
    with caplog.at_level(logging.WARNING, logger="swarm.supervisor"):
        sup.finish()
    sup.rec.close()
    assert (sup.intake.taken, sup.intake.full) == (12, 1)
    assert "may have been full 1 times" in caplog.text
    assert [(s.key, s.data) for s in samples(tmp_path / "r.mcap")] == sent


def test_the_writer_records_while_the_bus_is_open_and_after_it_closes(router, tmp_path):
    """The writer thread running: it takes samples as they come, and those still queued
    when the bus closes; each written once, in order."""
    sent = tick_samples(4, 300)
    path = tmp_path / "r.mcap"
    with Bus(router) as bus:
        sup = recording_supervisor(bus, path)
        sup.intake.start()
        sup.intake.listen(bus)
        for key, payload in sent:
            bus.put(key, payload)
    sup.finish()
    sup.rec.close()
    assert not sup.intake.writer.is_alive()
    assert sup.intake.taken == len(sent) and sup.intake.full == 0
    assert [(s.key, s.data) for s in samples(path)] == sent


def test_recording_the_pose_source_hears_the_broadcasts_from_the_writer(router, tmp_path):
    """A running recording supervisor (radio: the `reported` pose source) declares no
    subscriber of its own on the robots' broadcasts: the writer hands each pose it takes to
    the source."""
    with Bus(router) as bus:
        sup = recording_supervisor(bus, tmp_path / "r.mcap")
        t = sup.t
        assert sup.known.name == "reported"
        runner = threading.Thread(target=sup.run, daemon=True)
        runner.start()
        try:
            wait_for(lambda: sup.intake.on_pose is not None, 10, "the supervisor to listen")
            callbacks = {h.key for h in bus._handles if type(h) is Handle}
            assert t.all_pose not in callbacks
            for rid in (1, 2, 3):
                bus.put(t.pose(rid), m.Pose(0, 0.0, float(rid), 0.0, 0.0, 0.3).to_wire())
            wait_for(lambda: set(sup.known.newest) == {1, 2, 3}, 10, "the broadcasts")
            assert {rid: p.x for rid, p in sup.known.newest.items()} == {1: 1.0, 2: 2.0, 3: 3.0}
        finally:
            sup.stopping.set()
            runner.join(10)
    sup.finish()
    sup.rec.close()
    assert not runner.is_alive()
    poses = [s.key for s in samples(tmp_path / "r.mcap") if s.key.endswith("/pose")]
    assert poses == [t.pose(1), t.pose(2), t.pose(3)]


def test_write_batch_writes_what_write_writes(tmp_path):
    """The same samples one by one and as batches: the same channels, schemas, messages
    (times, payloads, sequence numbers) and derived /viz channels."""
    from mcap.reader import make_reader

    t = Topics("swarm")
    truth = [(t.truth, m.Truth(k, 0.02 * k, {1: (0.0, 0.1 * k, 0.0, 0.3)}, ()).to_wire())
             for k in range(40)]
    mix = [x for k in range(40) for x in [truth[k], *tick_samples(1, 1)]]
    stamped = [(1_000_000 + i, key, payload) for i, (key, payload) in enumerate(mix)]
    one, many = tmp_path / "one.mcap", tmp_path / "many.mcap"
    rec = Recorder(one, {"test": "batch"})
    for now, key, payload in stamped:
        rec.write(key, payload, log_time_ns=now)
    rec.close()
    rec = Recorder(many, {"test": "batch"})
    for i in range(0, len(stamped), 7):
        rec.write_batch(stamped[i:i + 7])
    rec.close()

    def content(path):
        with open(path, "rb") as f:
            return [(s.name, s.data, c.topic, c.message_encoding, msg.log_time, msg.sequence,
                     msg.data) for s, c, msg in make_reader(f).iter_messages(log_time_order=False)]

    a, b = content(one), content(many)
    assert a == b
    assert {x[2] for x in a} >= {t.truth, "/viz/scene"}  # the scene is derived in both


def test_a_paced_recording_supervisor_records_every_sample():
    """tools/bench_recorder.py's paced run (a real `swarm supervisor --record` fed a swarm's
    tick mix at a steady rate), tiny: nothing sent is missing from the file."""
    from tools.bench_recorder import paced

    res = paced(n=3, rate=50.0, seconds=1.0)
    assert res["sent"] == 50 * (4 * 3 + 1)
    assert res["recorded"] == res["sent"] and res["dropped"] == 0, res
