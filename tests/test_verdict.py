"""The report's verdict on synthetic truth whose answer is known by construction: a real
MCAP file (the recorder's own writer) read back by `swarm report`'s analysis.

Each run: a team whose lead drives along +x at 0.5 m/s, its followers placed on their slots
plus an offset that the case chooses tick by tick. Formed means every follower within 10 %
of its row distance of its slot and the formation error (36) under 10 % of the median row
distance, held 1 s; the verdict asks that it hold to the end of the last S."""

from __future__ import annotations

import math

import pytest

from swarm import formation as fm
from swarm import messages as m
from swarm.supervisor.recorder import Recorder
from tools import report

T0 = 1_800_000_000_000_000_000  # ns, log time of sim time 0
DT = 0.02
SPEED = 0.5


def record(path, shapes, offset, ticks: int, poses_of=None):
    """A recording: `shapes` [(from t, Formation)], each follower on its slot of the shape in
    force, moved by offset(t, rid) = (dx, dy); or `poses_of(t, f)` gives the poses outright."""
    rec = Recorder(path, {"scenario": "verdict"})

    def put(key, msg, t, extra=0):
        rec.write(key, msg.to_wire(), T0 + int(round(t * 1e9)) + extra)

    ids = sorted({i for _, f in shapes for i in f.rows})
    put("swarm/world/info", m.WorldInfo(0.0, "paper-sim", 0.3, "radio", "lockstep", DT,
                                        tuple(ids), ()), 0)
    pending = list(shapes)
    version = 0
    f = None
    for k in range(ticks):
        t = k * DT
        while pending and pending[0][0] <= t + 1e-9:
            _, f = pending.pop(0)
            version += 1
            team = {"lead": f.lead, "target": (100.0, 0.0), "name": f.name,
                    "rows": f.to_wire_rows()}
            put("swarm/formation", m.FormationMsg(version, (team,)), t)
        if poses_of is not None:
            poses = poses_of(t, f)
        else:
            slots = fm.world_slots(f, (SPEED * t, 0.0, 0.0))
            poses = {}
            for i, (sx, sy) in slots.items():
                dx, dy = (0.0, 0.0) if i == f.lead else offset(t, i)
                poses[i] = (sx + dx, sy + dy, 0.0, SPEED)
        put("swarm/world/truth", m.Truth(k, t, poses, ()), t, 1)
    end = ticks * DT
    put("swarm/event", m.Event(end, "world_stats", None, {"ticks": ticks}), end)
    rec.close()
    return report.analyse(path)


def shape(name: str, n: int | None = None) -> fm.Formation:
    return fm.resolve(name, list(range(1, n + 1)) if n else None)


def test_forms_and_holds(tmp_path):
    """Every follower 1 m off, closing at 0.2 m/s: in place (under 0.15 m) from 4.26 s on."""
    rep = record(tmp_path / "a.mcap", [(0.0, shape("wedge", 5))],
                 lambda t, i: (0.0, max(0.0, 1.0 - 0.2 * t)), 1000)
    seg = rep["teams"][0]["segments"][0]
    assert seg["formed_at"] == pytest.approx(4.26, abs=0.021)
    assert seg["held"] and seg["held_from"] == pytest.approx(4.26, abs=0.021)
    v = report.verdict(rep)
    assert v["formed"] and v["time_to_formation"] == pytest.approx(4.26, abs=0.021)


def test_forms_then_breaks(tmp_path):
    """In place from the start; robot 3 knocked 1 m away from 12 s to the end: formed at 0,
    not held, and the run is not formed."""
    rep = record(tmp_path / "b.mcap", [(0.0, shape("wedge", 5))],
                 lambda t, i: (0.0, 1.0 if i == 3 and t >= 12.0 else 0.0), 1000)
    seg = rep["teams"][0]["segments"][0]
    assert seg["formed_at"] == pytest.approx(0.0)
    assert not seg["held"] and seg["held_from"] is None
    assert not report.verdict(rep)["formed"]


def test_breaks_and_forms_again_holds_from_the_second_time(tmp_path):
    rep = record(tmp_path / "c.mcap", [(0.0, shape("wedge", 5))],
                 lambda t, i: (0.0, 1.0 if i == 2 and 8.0 <= t < 11.0 else 0.0), 1000)
    seg = rep["teams"][0]["segments"][0]
    assert seg["formed_at"] == pytest.approx(0.0)
    assert seg["held_from"] == pytest.approx(11.0, abs=0.021)


def test_blips_shorter_than_a_second_break_nothing(tmp_path):
    """In place from the start; robot 4 out for 0.3 s every 5 s: held from 0; out for 1.2 s
    at 14 s: a break, held from its end."""
    blip = record(tmp_path / "b1.mcap", [(0.0, shape("wedge", 5))],
                  lambda t, i: (0.0, 1.0 if i == 4 and t % 5.0 > 4.7 else 0.0), 1000)
    assert blip["teams"][0]["segments"][0]["held_from"] == pytest.approx(0.0)
    brk = record(tmp_path / "b2.mcap", [(0.0, shape("wedge", 5))],
                 lambda t, i: (0.0, 1.0 if i == 4 and 14.0 <= t < 15.2 else 0.0), 1000)
    assert brk["teams"][0]["segments"][0]["held_from"] == pytest.approx(15.2, abs=0.021)


def test_formed_in_the_last_second_is_not_held(tmp_path):
    """Formed 0.5 s before the end: too late to say it holds (HOLD is 1 s)."""
    rep = record(tmp_path / "d.mcap", [(0.0, shape("wedge", 5))],
                 lambda t, i: (0.0, 1.0 if t < 19.5 else 0.0), 1000)
    assert rep["teams"][0]["segments"][0]["formed_at"] is None
    assert not report.verdict(rep)["formed"]


def test_never_forms(tmp_path):
    """Every follower 0.5 m off all along: never formed, no time to formation."""
    rep = record(tmp_path / "e.mcap", [(0.0, shape("wedge", 5))], lambda t, i: (0.5, 0.0), 500)
    seg = rep["teams"][0]["segments"][0]
    assert seg["formed_at"] is None and not seg["held"]
    v = report.verdict(rep)
    assert not v["formed"] and v["time_to_formation"] is None and v["held_from"] is None


def bent_column(n: int, bend: float):
    """A column whose every follower sits exactly on its row's slot behind its own leader,
    each turned `bend` further than its leader: every link perfect, the chain a curve."""
    f = shape("column", n)

    def poses_of(t, _f):
        poses = {f.lead: (SPEED * t, 0.0, 0.0, SPEED)}
        for i in sorted(f.rows):
            r = f.rows[i]
            if r.leader == 0:
                continue
            lx, ly, lphi, _ = poses[r.leader]
            x, y = fm.row_slot(r, (lx, ly, lphi))
            poses[i] = (x, y, lphi + bend, SPEED)
        return poses
    return f, poses_of


def test_a_bent_chain_is_not_formed(tmp_path):
    """Column of 6, each follower turned 10 deg from its leader: every link within 10 % (0
    error), so the per-link rule alone calls it formed; the lead-frame shape does not."""
    f, poses_of = bent_column(6, math.radians(10.0))
    rep = record(tmp_path / "f.mcap", [(0.0, f)], None, 500, poses_of)
    seg = rep["teams"][0]["segments"][0]
    assert seg["time_to_formation_link_rule"] == pytest.approx(0.0)
    assert seg["formed_at"] is None and not report.verdict(rep)["formed"]


def test_a_straight_chain_is_formed(tmp_path):
    f, poses_of = bent_column(6, 0.0)
    rep = record(tmp_path / "g.mcap", [(0.0, f)], None, 500, poses_of)
    assert report.verdict(rep)["formed"]


def test_a_run_with_a_switch_is_judged_on_its_last_shape(tmp_path):
    """Wedge in place from 2 s; at 10 s S switches to a line of the same robots, whose slots
    the followers reach at 14 s and keep: two pieces; the run is formed, held from 14 s; its
    time to formation is the first piece's."""
    wedge, line = shape("wedge", 5), shape("line", 5)

    def offset(t, i):
        if t < 10.0:
            return (0.0, 1.0 if t < 2.0 else 0.0)
        return (0.0, 1.0 if t < 14.0 else 0.0)
    rep = record(tmp_path / "h.mcap", [(0.0, wedge), (10.0, line)], offset, 1000)
    segs = rep["teams"][0]["segments"]
    assert [s["formation"] for s in segs] == [wedge.name, line.name]
    assert segs[0]["formed_at"] == pytest.approx(2.0, abs=0.021) and segs[0]["held"]
    assert segs[1]["formed_at"] == pytest.approx(14.0, abs=0.021)
    v = report.verdict(rep)
    assert v["formed"] and v["held_from"] == pytest.approx(14.0, abs=0.021)
    assert v["time_to_formation"] == pytest.approx(2.0, abs=0.021)


def test_a_switch_whose_last_shape_never_forms_fails(tmp_path):
    wedge, line = shape("wedge", 5), shape("line", 5)
    rep = record(tmp_path / "i.mcap", [(0.0, wedge), (10.0, line)],
                 lambda t, i: (0.0, 1.0 if t >= 10.0 else 0.0), 1000)
    segs = rep["teams"][0]["segments"]
    assert segs[0]["held"] and not segs[1]["held"]
    assert not report.verdict(rep)["formed"]
