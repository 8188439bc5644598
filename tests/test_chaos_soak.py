"""A two-minute `swarm chaos` run with every kind of fault, one every 10 s, as a user runs it
(the real launcher, router, world, supervisor and robot processes on Zenoh): every fault is
detected and the formation holds again after each; the supervisor killed is started again and
takes over, its recording going on in a next segment; the recording, its segments recovered
into one file and read back by the `mcap` library, lacks only the stretches the report names
and explains; no process (nor network namespace) is left behind. Timings are the report's
business (docs/reliability.md), not asserted here."""

from __future__ import annotations

import json
import math
import subprocess

import pytest
from mcap.reader import make_reader

from swarm import messages as m
from swarm.recording import load, samples
from tests.helpers import find_free_port, swarm, swarm_pids
from tools import chaos_plan as plan

pytestmark = [pytest.mark.e2e, pytest.mark.timing]


@pytest.mark.timeout(420)
def test_two_minutes_of_every_fault(spawn, tmp_path):
    port = find_free_port()
    out = tmp_path / "chaos"
    run = spawn(swarm("chaos", "--n", "6", "--assign", "auto", "--duration", "120", "--every", "10s",
                      "--seed", "3",
                      "--listen", f"tcp/127.0.0.1:{port}", "--quiet", "--out", str(out)))
    code = run.wait(timeout=360)
    rep = json.loads((out / "chaos.json").read_text())
    said = "\n".join(run.err[-30:])
    skipped = set(rep["skipped_kinds"])
    assert skipped <= {"link-cut"}, rep["skipped_kinds"]  # only for want of root
    kinds = [f["kind"] for f in rep["faults"]]
    assert set(kinds) == set(plan.KINDS) - skipped, kinds
    for f in rep["faults"]:
        assert "skipped" not in f, f
        assert f["detected_at"] is not None, (f, said)
        assert f["recovered_at"] is not None, (f, said)
    assert rep["supervisor_restarts"] == 1
    assert rep["leftover_processes"] == [] and not swarm_pids(str(port))
    assert rep["recording"]["unexplained"] == [], rep["recording"]
    assert code == 0, said

    # the segments as one file, read by the mcap library alone: every truth tick the
    # report counts, and the ticks it names as lost are the only ones absent
    segs = sorted(out.glob("run*.mcap"))
    assert [p.name for p in segs] == ["run.mcap", "run.seg2.mcap"]
    whole = tmp_path / "whole.mcap"
    r = subprocess.run(swarm("recover", str(out / "run.mcap"), "-o", str(whole)),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "2 segments" in r.stdout, r.stdout + r.stderr
    ticks = set()
    with open(whole, "rb") as f:
        for _, _, msg in make_reader(f).iter_messages(topics=["swarm/world/truth"]):
            try:
                ticks.add(m.Truth.from_wire(msg.data).tick)
            except m.DecodeError:  # the junk published on the truth key is recorded too
                pass
    ticks = sorted(ticks)
    rec = rep["recording"]
    assert len(ticks) == rec["truth_recorded"]
    assert ticks[-1] - ticks[0] + 1 - len(ticks) == rec["missing"]
    # the supervisor taken over: the same epoch, the next version, the very same S
    run_ = load(out / "run.mcap")
    took = [e for e in run_.events if e.kind == "formation" and e.info.get("why") == "taken over"]
    assert len(took) == 1, [e.info for e in run_.events if e.kind == "formation"]
    by = {(f.epoch, f.version): f for _, f in run_.formations}
    new = by[(took[0].info["epoch"], took[0].info["version"])]
    before = max((f for f in by.values() if f.version < new.version), key=lambda f: f.version)
    assert new.epoch == before.epoch and new.version == before.version + 1
    assert new.teams == before.teams  # no jump in S

    # every robot's own pose (its broadcast, dead reckoning) is where the world has it at
    # the end: the samples lost to the link cut and the router restart cost it nothing
    truth = {tr.tick: tr.robots for tr in run_.truth[-200:]}
    poses: dict[int, m.Pose] = {}
    for smp in samples(whole, ["swarm/robot/*/pose"]):
        try:
            p = m.Pose.from_wire(smp.data)
        except m.DecodeError:  # junk on the pose keys
            continue
        rid = int(smp.key.split("/")[2])
        if p.tick in truth and rid in truth[p.tick] and (rid not in poses or p.tick > poses[rid].tick):
            poses[rid] = p
    assert set(poses) == set(run_.truth[-1].robots), poses
    for rid, p in poses.items():
        x, y = truth[p.tick][rid][:2]
        assert math.hypot(p.x - x, p.y - y) < 0.05, (rid, p, truth[p.tick][rid])
    assert (out / "chaos.md").read_text().startswith("# Chaos run")
    assert (out / "chaos.png").stat().st_size > 10_000
